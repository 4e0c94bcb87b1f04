"""``reskill-bench sweep``: task x method x seed trials in parallel on Ray, resumable."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from reskill_bench.checks import int_range

EXAMPLES = """examples:
  reskill-bench sweep smoke.yaml                     # a shipped spec (sweeps/), on a local Ray
  reskill-bench sweep ablations.yaml --dry-run       # the trials and artifacts, and what exists already
  reskill-bench sweep my_spec.yaml --parallel 2 --out results/mine
  ray start --head --port 6379 && reskill-bench sweep cpu.yaml --address 127.0.0.1:6379

Running a sweep again runs only what is missing: complete trials are skipped, interrupted ones resume from
their checkpoints, and trials whose config (or a trained-on artifact's key) changed run afresh (the old run is
moved to superseded/).
On a multi-node cluster, --out and $RESKILL_BENCH_CACHE must be on storage every node sees.
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("sweep", help="run a sweep spec on Ray", epilog=EXAMPLES,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("spec", help="a sweep spec file, or the name of a shipped one (smoke, ablations, ...)")
    p.add_argument("--address", default=os.environ.get("RAY_ADDRESS"),
                   help="an existing Ray cluster (default: $RAY_ADDRESS, else a local Ray for this sweep)")
    p.add_argument("--parallel", type=int_range(1, 10**4), default=None, help="at most K trials at once")
    p.add_argument("--dry-run", action="store_true", help="list trials and artifacts; run nothing")
    p.add_argument("--out", default=None, help="results directory (default results/<name>)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def check_address(address: str, timeout_s: float = 3.0) -> None:
    """A Ray address is ``auto``, ``local``, ``HOST:PORT`` or ``ray://HOST:PORT``; a ``HOST:PORT`` must
    accept a connection (Ray itself would retry for minutes before giving up on a wrong one)."""
    import socket

    from reskill_bench.errors import UserError

    if address in ("auto", "local"):
        return
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535 or any(c.isspace() for c in host):
        raise UserError(f"--address {address!r} is not a Ray address (auto, HOST:PORT or ray://HOST:PORT, "
                        f"port in [1, 65535])")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise UserError(f"--address {address}: no Ray cluster answers there ({exc.strerror or exc}); start "
                        f"one with `ray start --head` or leave --address out for a local Ray") from None


def run(args: argparse.Namespace) -> int:
    from reskill_bench.checks import check_output_dir
    from reskill_bench.store import ArtifactStore, default_root
    from reskill_bench.sweep.driver import describe, run_sweep
    from reskill_bench.sweep.spec import load_spec

    spec, path = load_spec(args.spec)
    out = check_output_dir(args.out if args.out is not None else Path("results") / spec.name, "--out")
    if args.dry_run:
        print(describe(spec, out, ArtifactStore()))
        return 0
    check_output_dir(default_root(), "the cache directory")
    if args.address:
        check_address(args.address)
    result = run_sweep(spec, out, address=args.address, parallel=args.parallel, progress=not args.quiet)
    print(f"sweep {spec.name}: {len(result.completed)} run, {len(result.skipped)} already complete, "
          f"{len(result.failed)} failed, {result.artifacts_built} artifacts built -> {out}")
    for key, msg in result.failed.items():
        print(f"  failed: {key}: {msg}")
    return 0 if result.ok else 1
