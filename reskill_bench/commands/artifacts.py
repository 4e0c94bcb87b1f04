"""``reskill-bench artifacts``: list the store's artifacts, export one to a file, import shipped ones."""

from __future__ import annotations

import argparse
from pathlib import Path

EXAMPLES = """examples:
  reskill-bench artifacts list
  reskill-bench artifacts export skill-model ff7e9096b8d1d4f2 results/cpu-paper/artifacts/skills.tar.gz
  reskill-bench artifacts import results/cpu-paper/artifacts/*.tar.gz

An archive holds one artifact and its manifest, which records each file's size and SHA-256. Import reads
and checks the whole archive before anything lands in the store: the gzip CRC; regular files and folders only
(no links, devices or fifos), all inside one <kind>/<key>/ folder; sizes under the caps (--max-bytes in all,
default 512M, or $RESKILL_BENCH_ARCHIVE_MAX_BYTES; --max-file-bytes per file, default 256M, or
$RESKILL_BENCH_ARCHIVE_MAX_FILE_BYTES); every file against its hash; and that the manifest's parameters hash
to the key it claims, so an imported artifact is exactly what this machine would have built under that key.
A refused archive is one line and exit status 2, and the store is left as it was. A sweep imports the
archives in <out>/artifacts/ itself before it builds anything.
"""


def _size(text: str) -> int:
    from reskill_bench.archive import parse_size

    try:
        return parse_size(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def register(subparsers) -> None:
    p = subparsers.add_parser("artifacts", help="list, export and import built artifacts", epilog=EXAMPLES,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs = p.add_subparsers(dest="artifacts_verb", metavar="ACTION", required=True)
    ls = verbs.add_parser("list", help="the complete artifacts in the store")
    ls.add_argument("--kind", help="only this kind (dataset, skill-model, ...)")
    ex = verbs.add_parser("export", help="write one artifact to a .tar.gz (TensorBoard logs left out)")
    ex.add_argument("kind")
    ex.add_argument("key")
    ex.add_argument("file", type=Path)
    im = verbs.add_parser("import", help="add artifacts from .tar.gz files written by export")
    im.add_argument("files", nargs="+", type=Path)
    im.add_argument("--max-bytes", type=_size, metavar="SIZE",
                    help="refuse an archive that unpacks to more (default 512M or $RESKILL_BENCH_ARCHIVE_MAX_BYTES)")
    im.add_argument("--max-file-bytes", type=_size, metavar="SIZE",
                    help="refuse an archive with a larger file (default 256M or $RESKILL_BENCH_ARCHIVE_MAX_FILE_BYTES)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from reskill_bench.store import ArtifactStore

    store = ArtifactStore()
    if args.artifacts_verb == "list":
        kinds = [args.kind] if args.kind else sorted(p.name for p in store.root.iterdir() if p.is_dir()) \
            if store.root.is_dir() else []
        for kind in kinds:
            for key in store.list(kind):
                print(f"{kind:<14} {key}  {store.path(kind, key)}")
        return 0
    if args.artifacts_verb == "export":
        print(store.export_artifact(args.kind, args.key, args.file))
        return 0
    for f in args.files:
        kind, key, new = store.import_artifact(f, max_bytes=args.max_bytes, max_file_bytes=args.max_file_bytes)
        print(f"{'imported' if new else 'already present'}: {kind} {key} ({f})")
    return 0
