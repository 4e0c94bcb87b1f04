"""``reskill-bench run``: one trial (task x method x seed) into a run directory."""

from __future__ import annotations

import argparse
from pathlib import Path


from reskill_bench.checks import MAX_STEPS, MAX_THREADS, check_output_dir, int_range, nonempty, seed_type
from reskill_bench.errors import UserError
from reskill_bench.settings import parse_settings

EXAMPLES = """examples:
  reskill-bench run --method reskill --task fetch-slippery-push --steps 5000 --artifacts small
  reskill-bench run --method reskill --task fetch-pyramid-stack --set preset=released --seed 3
  reskill-bench run --method reskill-no-residual --task fetch-table-cleanup --steps 200000 --eval-every 20000
  reskill-bench run --method my_pkg.methods:MyMethod --task fetch-slippery-push   # a plugin by path

Restarting a killed run with the same arguments resumes it from its last checkpoint; a completed run is
not run again. One run at a time holds a run directory (its .run.lock): a second run on the same --out
refuses with one line naming the first (docs/runs.md). --artifacts small builds tiny datasets and skill
models so a fresh clone runs the chain in minutes (results from it are for checking the pipeline, not for
tables).
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("run", help="train and evaluate one trial", epilog=EXAMPLES,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--method", required=True, type=nonempty, help="registered method name, or package.module:Class")
    p.add_argument("--task", required=True, type=nonempty, help="task name (see `reskill-bench tasks`)")
    p.add_argument("--seed", type=seed_type, default=0, help="trial seed in [0, 2**32) (default 0)")
    p.add_argument("--steps", type=int_range(1, MAX_STEPS), default=100_000,
                   help="env steps of training (default 100000)")
    p.add_argument("--eval-every", type=int_range(1, MAX_STEPS), default=None,
                   help="env steps between evaluations (default steps/10)")
    p.add_argument("--eval-episodes", type=int_range(1, 10**5), default=20, help="episodes per evaluation (default 20)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="method setting (repeatable)")
    p.add_argument("--artifacts", default="default", help="artifact profile: small, default or paper")
    p.add_argument("--out", default=None, help="run directory (default runs/<task>/<method>/seed-<k>)")
    p.add_argument("--threads", type=int_range(1, MAX_THREADS), default=1, help="torch threads (default 1)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import pydantic

    from reskill_bench.runner import run_trial
    from reskill_bench.trial import TrialConfig, default_cache_dir, resolve_config

    eval_every = args.eval_every if args.eval_every is not None else max(1, args.steps // 10)
    try:
        trial = TrialConfig(task=args.task, method=args.method, seed=args.seed, env_steps=args.steps,
                            eval_every=eval_every, eval_episodes=args.eval_episodes,
                            settings=parse_settings(args.set), artifacts=args.artifacts)
    except pydantic.ValidationError as exc:
        err = exc.errors()[0]
        raise UserError(f"{'.'.join(map(str, err['loc']))}: {err['msg']}") from None
    trial.artifact_settings()
    resolve_config(trial)  # names and settings, before anything is written
    out = check_output_dir(args.out if args.out is not None else (
        Path("runs") / args.task / args.method.replace(":", "_") / f"seed-{args.seed}"), "--out")
    check_output_dir(default_cache_dir(), "the cache directory (checkpoints)")
    summary = run_trial(trial, out, progress=not args.quiet, torch_threads=args.threads)
    if not summary.get("skipped"):
        print(f"{out}: {summary['status']}, final success {summary['final_success_rate']:.2f} "
              f"after {summary['env_steps']} env steps")
    return 0
