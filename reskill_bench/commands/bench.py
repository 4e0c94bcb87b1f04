"""``reskill-bench bench``: throughput benchmarks that print ratios measured side by side."""

from __future__ import annotations

import argparse

import gymnasium as gym

from reskill_bench.tasks import get_task, list_tasks

EXAMPLES = """examples:
  reskill-bench bench env                         # stock FetchPush-v4 vs the harness's push-equivalent
  reskill-bench bench env --task fetch-complex-hook --steps 2000 --rounds 3
  reskill-bench bench env --all                   # every registered task against stock FetchPush-v4
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("bench", help="throughput benchmarks (ratios measured in one run)")
    sub = p.add_subparsers(dest="bench", metavar="WHAT", required=True)
    e = sub.add_parser("env", help="env steps/s against the stock Gymnasium-Robotics env", epilog=EXAMPLES,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    e.add_argument("--task", default="fetch-push-stock",
                   help="harness task to time (default: the stock-equivalent push, same physics as FetchPush-v4)")
    e.add_argument("--all", action="store_true", help="time every registered task")
    e.add_argument("--steps", type=int, default=1000, help="env steps per round (default 1000)")
    e.add_argument("--rounds", type=int, default=5, help="interleaved rounds; medians are reported (default 5)")
    e.add_argument("--seed", type=int, default=0)
    e.set_defaults(func=run_env)


def run_env(args: argparse.Namespace) -> int:
    import gymnasium_robotics

    from reskill_bench.bench.env_speed import compare

    gym.register_envs(gymnasium_robotics)
    tasks = list_tasks() if args.all else [get_task(args.task)]
    ids = {"stock FetchPush-v4": "FetchPush-v4", **{t.name: t.gym_id for t in tasks}}
    print(f"stepping {len(ids)} envs, {args.rounds} interleaved rounds of {args.steps} random-action steps ...")
    results = compare(ids, steps=args.steps, rounds=args.rounds, seed=args.seed)
    base = results[0].steps_per_s
    print(f"{'env':<28} {'steps/s':>9} {'x stock':>8}")
    for r in results:
        print(f"{r.name:<28} {r.steps_per_s:>9.0f} {r.steps_per_s / base:>7.2f}x")
    return 0
