"""``reskill-bench bench``: throughput benchmarks that print ratios measured side by side."""

from __future__ import annotations

import argparse

import gymnasium as gym

from reskill_bench.checks import int_range, seed_type
from reskill_bench.tasks import get_task, list_tasks

EXAMPLES = """examples:
  reskill-bench bench env                         # stock FetchPush-v4 vs the harness's push-equivalent
  reskill-bench bench env --task fetch-complex-hook --steps 2000 --rounds 3
  reskill-bench bench env --task fetch-hook --task fetch-complex-hook --stages   # where the step time goes
  reskill-bench bench env --all                   # every registered task against stock FetchPush-v4
  reskill-bench bench env --suite metaworld       # the Meta-World port against raw Meta-World/MT1 push-v3
  reskill-bench bench env --suite robosuite --steps 200 --rounds 3   # robosuite port and its settings
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("bench", help="throughput benchmarks (ratios measured in one run)")
    sub = p.add_subparsers(dest="bench", metavar="WHAT", required=True)
    e = sub.add_parser("env", help="env steps/s against the stock Gymnasium-Robotics env", epilog=EXAMPLES,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    e.add_argument("--task", action="append", default=None,
                   help="harness task to time (repeatable; default: the stock-equivalent push, same physics as "
                        "FetchPush-v4)")
    e.add_argument("--all", action="store_true", help="time every registered task")
    e.add_argument("--steps", type=int_range(1, 10**8), default=1000, help="env steps per round (default 1000)")
    e.add_argument("--rounds", type=int_range(1, 1000), default=5,
                   help="interleaved rounds; medians are reported (default 5)")
    e.add_argument("--seed", type=seed_type, default=0)
    e.add_argument("--suite", choices=("fetch", "metaworld", "robosuite"), default="fetch",
                   help="reference env and tasks: fetch (stock FetchPush-v4), metaworld (raw Meta-World/MT1 "
                        "push-v3 vs every Meta-World task), robosuite (the port's Lift vs its costlier settings "
                        "and every robosuite task)")
    e.add_argument("--stages", action="store_true",
                   help="also split each Fetch task's MuJoCo step time into collision and constraint solver, "
                        "with its mean contacts and constraint rows (MuJoCo's timers)")
    e.set_defaults(func=run_env)


def run_env(args: argparse.Namespace) -> int:
    # a bad name fails before the imports
    tasks = list_tasks() if args.all else [get_task(name) for name in (args.task or ["fetch-push-stock"])]
    import gymnasium_robotics

    from reskill_bench.bench.env_speed import compare

    gym.register_envs(gymnasium_robotics)
    ids = {"stock FetchPush-v4": "FetchPush-v4", **{t.name: t.gym_id for t in tasks}}
    if args.suite == "metaworld":
        import metaworld  # noqa: F401  (registers Meta-World/MT1)

        ids = {"raw Meta-World/MT1 push-v3": lambda: gym.make("Meta-World/MT1", env_name="push-v3"),
               **{t.name: t.gym_id for t in list_tasks(suite="metaworld")}}
    elif args.suite == "robosuite":
        lift = get_task("robosuite-lift")
        ids = {"robosuite-lift (20 Hz, soft reset)": lift.gym_id,
               "robosuite-lift hard reset": lambda: gym.make(lift.gym_id, hard_reset=True),
               "robosuite-lift 10 Hz": lambda: gym.make(lift.gym_id, control_freq=10),
               **{t.name: t.gym_id for t in list_tasks(suite="robosuite")[1:]}}
    print(f"stepping {len(ids)} envs, {args.rounds} interleaved rounds of {args.steps} random-action steps ...")
    results = compare(ids, steps=args.steps, rounds=args.rounds, seed=args.seed)
    base = results[0].steps_per_s
    print(f"{'env':<36} {'steps/s':>9} {'x first':>8}")
    for r in results:
        print(f"{r.name:<36} {r.steps_per_s:>9.0f} {r.steps_per_s / base:>7.2f}x")
    if args.stages:
        _print_stages([t for t in tasks if t.suite == "fetch"], args)
    return 0


def _print_stages(tasks, args: argparse.Namespace) -> None:
    import numpy as np

    from reskill_bench.bench.env_speed import stage_profile

    print(f"\nMuJoCo step time per env step, {args.steps} random-action steps each (MuJoCo's timers):")
    print(f"{'task':<28} {'mj_step ms':>10} {'collision':>10} {'solver':>8} {'contacts':>9} {'rows':>6}")
    for t in tasks:
        env = t.make()
        env.reset(seed=args.seed)
        p = stage_profile(env, args.steps, np.random.default_rng(args.seed))
        env.close()
        print(f"{t.name:<28} {p['mj_step ms']:>10.3f} {p['collision ms']:>10.3f} {p['constraint solver ms']:>8.3f} "
              f"{p['contacts']:>9.1f} {p['constraint rows']:>6.1f}")
