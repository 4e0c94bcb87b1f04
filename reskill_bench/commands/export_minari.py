"""``reskill-bench export-minari``: a demonstration dataset as a Minari dataset (``minari.load_dataset``)."""

from __future__ import annotations

import argparse

EPILOG = """\
examples:
  reskill-bench export-minari demos.hdf5 --id reskill/fetch-place-multigoal/expert-v0
      write $MINARI_DATASETS_PATH/reskill/fetch-place-multigoal/expert-v0/ (default ~/.minari/datasets/...)
  reskill-bench export-minari "$(reskill-bench collect fetch-hook -n 2000)" --id reskill/fetch-hook/expert-v0 --root d/
  MINARI_DATASETS_PATH=d/ python -c "import minari; print(minari.load_dataset('reskill/fetch-hook/expert-v0'))"

The raw `collect` file has Minari-style episode groups but not the metadata.json Minari needs beside it;
this writes both (the HDF5 copied unchanged, spaces and env_spec from the task). Checked against Minari 0.5.3
(`pip install 'reskill-bench[minari]'`). infos/success and infos/phase hold one row per step (Minari: T+1).
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "export-minari", help="write a demonstration dataset as a Minari dataset directory",
        description="Write DATASET (a `collect` file, or a store artifact directory holding one) as the Minari "
                    "dataset ID: <root>/<ID>/data/{main_data.hdf5, metadata.json}. Minari itself is not needed.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("dataset", metavar="DATASET", help="the demonstration dataset to export")
    p.add_argument("--id", required=True, metavar="ID", dest="dataset_id",
                   help="Minari dataset id, (namespace/)name-v<version>, e.g. reskill/fetch-place-multigoal/expert-v0")
    p.add_argument("--root", default=None, metavar="DIR",
                   help="Minari datasets root (default $MINARI_DATASETS_PATH, else ~/.minari/datasets)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from reskill_bench.data.minari_export import export_to_minari

    # every refusal (bad id, missing/corrupt/foreign dataset, unwritable root, existing target) is a
    # UserError raised before anything is written
    print(export_to_minari(args.dataset, args.dataset_id, root=args.root))
    return 0
