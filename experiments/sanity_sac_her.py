"""Sanity learning check for ``sac-her``: success rate against env steps on a reach or push task.

An experiment, not a CI test (minutes to hours of CPU). The issue's bar: at least 90 % success on the
push-equivalent or a reach task within a stated budget. Tasks:

- ``fetch-reach-stock``: Gymnasium-Robotics ``FetchReach-v4`` unchanged (the harness has no reach task of
  its own; the learner and its wrapper are exactly the ``sac-her`` method's);
- ``fetch-push-stock``: the harness's stock-equivalent FetchPush scene (``reskill_bench/FetchPushStock-v0``).

Evaluation as the trial runner's: ``--eval-episodes`` episodes with fixed seeds, deterministic actions,
success = ``is_success`` at the last step. Prints one line per evaluation and the first env-step count at or
above ``--threshold``; ``--out`` writes the curve as CSV.

    nice -n 10 .venv/bin/python experiments/sanity_sac_her.py --task fetch-reach-stock --steps 20000
    nice -n 10 .venv/bin/python experiments/sanity_sac_her.py --task fetch-push-stock --steps 300000 \
        --set learning_starts=1000 --set batch_size=512
"""

from __future__ import annotations

import argparse
import csv
import json
import time

import gymnasium as gym
import torch

from reskill_bench.settings import parse_settings
from reskill_bench.methods import get_method
from reskill_bench.runner import evaluate, seed_everything


def make_env_fn(task: str):
    if task == "fetch-reach-stock":
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
        return lambda: gym.make("FetchReach-v4")
    from reskill_bench.tasks import get_task

    return get_task(task).make


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="fetch-reach-stock")
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--eval-every", type=int, default=2_000)
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threshold", type=float, default=0.9)
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="sac-her setting (repeatable)")
    p.add_argument("--out", default=None, help="CSV of the curve")
    args = p.parse_args()

    torch.set_num_threads(1)
    seed_everything(args.seed)
    method = get_method("sac-her")
    config = method.make_config(parse_settings(args.set))
    env_fn = make_env_fn(args.task)
    agent = method.build_agent(None, config, args.seed, {}, env_fn)
    eval_env = env_fn()
    rows, reached, t0 = [], None, time.perf_counter()
    while True:
        row = {"env_steps": agent.env_steps, "wall_s": round(time.perf_counter() - t0, 1),
               **evaluate(agent, eval_env, args.eval_episodes)}
        rows.append(row)
        print(json.dumps(row), flush=True)
        if reached is None and row["success_rate"] >= args.threshold:
            reached = row["env_steps"]
        if agent.env_steps >= args.steps:
            break
        agent.learn(min(args.eval_every, args.steps - agent.env_steps))
    if args.out:
        with open(args.out, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    final = rows[-1]["success_rate"]
    print(f"sac-her on {args.task}, seed {args.seed}: final success {final:.2f} after {rows[-1]['env_steps']} "
          f"env steps; first >= {args.threshold:.0%} at "
          f"{reached if reached is not None else 'never'} env steps; config {json.dumps(vars(config))}")


if __name__ == "__main__":
    main()
