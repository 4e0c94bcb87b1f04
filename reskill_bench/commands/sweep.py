"""``reskill-bench sweep``: task x method x seed trials in parallel on Ray, resumable."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

EXAMPLES = """examples:
  reskill-bench sweep smoke.yaml                     # a shipped spec (sweeps/), on a local Ray
  reskill-bench sweep ablations.yaml --dry-run       # the trials and artifacts, and what exists already
  reskill-bench sweep my_spec.yaml --parallel 2 --out results/mine
  ray start --head --port 6379 && reskill-bench sweep cpu.yaml --address 127.0.0.1:6379

Running a sweep again runs only what is missing: complete trials are skipped, interrupted ones resume from
their checkpoints, and trials whose config changed run afresh (the old run is moved to superseded/).
On a multi-node cluster, --out and $RESKILL_BENCH_CACHE must be on storage every node sees.
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("sweep", help="run a sweep spec on Ray", epilog=EXAMPLES,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("spec", help="a sweep spec file, or the name of a shipped one (smoke, ablations, ...)")
    p.add_argument("--address", default=os.environ.get("RAY_ADDRESS"),
                   help="an existing Ray cluster (default: $RAY_ADDRESS, else a local Ray for this sweep)")
    p.add_argument("--parallel", type=int, default=None, help="at most K trials at once")
    p.add_argument("--dry-run", action="store_true", help="list trials and artifacts; run nothing")
    p.add_argument("--out", type=Path, default=None, help="results directory (default results/<name>)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from reskill_bench.errors import UserError
    from reskill_bench.store import ArtifactStore
    from reskill_bench.sweep.driver import describe, run_sweep
    from reskill_bench.sweep.spec import load_spec

    spec, path = load_spec(args.spec)
    if args.parallel is not None and args.parallel < 1:
        raise UserError("--parallel must be >= 1")
    out = args.out or Path("results") / spec.name
    if args.dry_run:
        print(describe(spec, out, ArtifactStore()))
        return 0
    result = run_sweep(spec, out, address=args.address, parallel=args.parallel, progress=not args.quiet)
    print(f"sweep {spec.name}: {len(result.completed)} run, {len(result.skipped)} already complete, "
          f"{len(result.failed)} failed, {result.artifacts_built} artifacts built -> {out}")
    for key, msg in result.failed.items():
        print(f"  failed: {key}: {msg}")
    return 0 if result.ok else 1
