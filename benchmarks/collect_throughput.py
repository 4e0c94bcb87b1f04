"""Collection throughput: 1 vs 2 worker processes, side by side in one run.

    python benchmarks/collect_throughput.py [--task fetch-place-multigoal] [--episodes 1000] [--workers 1 2]

Prints episodes/s for each worker count and their ratio (target on a 2-core machine: >= 1.7x), and the
time a 40,000-episode dataset (the paper's size) would take at the fastest measured rate. The measured
function is ``reskill_bench.data.collect.throughput_benchmark`` (also callable from ``reskill-bench bench``).
"""

from __future__ import annotations

import argparse
import json
import os


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="fetch-place-multigoal")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--repeats", type=int, default=1, help="alternate the worker counts this many times; best run each")
    p.add_argument("--extrapolate", type=int, default=40_000, help="episodes to extrapolate to")
    p.add_argument("--json", action="store_true", help="print the figures as JSON too")
    args = p.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")

    from reskill_bench.data.collect import throughput_benchmark

    res = throughput_benchmark(args.task, args.episodes, tuple(args.workers), seed=args.seed, repeats=args.repeats)
    w = max(res["best"], key=res["best"].get)
    hours = args.extrapolate / res["best"][w] / 3600
    print(f"{args.extrapolate} episodes at {res['best'][w]:.1f} episodes/s ({w} workers): "
          f"{hours * 60:.0f} min ({hours:.2f} h)")
    if args.json:
        print(json.dumps({**res, "extrapolated_hours": hours}, indent=2))


if __name__ == "__main__":
    main()
