"""``reskill-bench collect``: demonstration datasets from a task's scripted controllers."""

from __future__ import annotations

import argparse
import os

from reskill_bench.checks import MAX_EPISODES, MAX_THREADS, float_range, int_range, nonempty, seed_type

EPILOG = """\
examples:
  reskill-bench collect fetch-place-multigoal --episodes 10000 --workers 2
      collect into the artifact store (reused if it is already there) and print the dataset's path
  reskill-bench collect fetch-hook --episodes 2000 --seed 1 --out hook.hdf5
  reskill-bench collect fetch-place-multigoal --episodes 500 --noise 0 --out clean.hdf5

The dataset is an HDF5 file in Minari's per-episode layout (see reskill_bench.data.dataset). The same
TASK, --episodes, --seed and --noise give the same data for any --workers. An interrupted run leaves only
a .partial directory; run the same command again to resume it.
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "collect", help="collect a demonstration dataset from a task's scripted demonstrators",
        description="Collect demonstration episodes from TASK's scripted demonstrators (one chosen at random "
                    "per episode) in parallel worker processes, dropping episodes of 11 steps or fewer.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("task", metavar="TASK", type=nonempty, help="a demonstration task (see `reskill-bench tasks`)")
    p.add_argument("--episodes", "-n", type=int_range(1, MAX_EPISODES), required=True, metavar="N",
                   help="episodes to keep")
    p.add_argument("--workers", "-w", type=int_range(1, MAX_THREADS), default=None, metavar="W",
                   help="worker processes (default: the number of CPU cores)")
    p.add_argument("--seed", "-s", type=seed_type, default=0, metavar="S", help="collection seed (default 0)")
    p.add_argument("--noise", type=float_range(0.0, 1.0), default=None, metavar="A",
                   help="exploration noise amplitude in action units (default 0.5; 0 = noise-free)")
    p.add_argument("--episode-end", choices=("horizon", "success"), default="horizon",
                   help="run every episode to the task horizon, controllers holding the goal (default), or stop "
                        "at the demonstrator's success as the released ReSkill collector does")
    p.add_argument("--noise-period", type=float_range(1.0, 1e6), default=25.0, metavar="STEPS",
                   help="base period of the smooth noise in steps (default 25; 1000 = the released collector's "
                        "near-constant offset per episode)")
    p.add_argument("--out", "-o", default=None, metavar="PATH",
                   help="write the dataset to this file instead of the artifact store")
    p.add_argument("--cache", default=None, metavar="DIR",
                   help="artifact store root (default $RESKILL_BENCH_CACHE, else $XDG_CACHE_HOME/reskill-bench, "
                        "else ~/.cache/reskill-bench)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from reskill_bench.checks import check_output_dir, check_output_file
    from reskill_bench.data.collect import collect_dataset, dataset_params
    from reskill_bench.data.dataset import read_metadata
    from reskill_bench.store import ArtifactStore, default_root

    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    dataset_params(args.task, args.episodes, args.seed, args.noise, args.episode_end, args.noise_period)
    if args.out is not None:
        check_output_file(args.out, "--out")
    else:
        check_output_dir(args.cache if args.cache is not None else default_root(), "--cache")
    store = ArtifactStore(args.cache) if args.out is None else None
    path = collect_dataset(args.task, args.episodes, seed=args.seed, workers=workers, noise=args.noise,
                           store=store, out=args.out, progress=not args.no_progress,
                           episode_end=args.episode_end, noise_period=args.noise_period)
    md = read_metadata(path)
    import sys

    print(f"{md['episodes']} episodes ({md['total_steps']} steps, success {md['success_rate']:.1%}, "
          f"{md['episodes_dropped']} dropped as too short)", file=sys.stderr)
    print(path)
    return 0
