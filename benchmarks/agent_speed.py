"""The ReSkill agent's training loop (PPO updates included) against raw env stepping, side by side.

    python benchmarks/agent_speed.py [--preset paper|released] [--set key=value ...] [--rounds 3] [--task T]

Rounds alternate random-action stepping on a fresh env of the task with ``agent.learn(rollout_steps)`` (so
each round holds one update of both levels), and the ratio of medians is printed, in wall time and in this
process's CPU time (steadier on a shared machine). Target: >= 0.8x. ``--set warmup_steps=0`` measures the
phase with the residual acting and learning; the default config measures the high-level-only warm-up first.
The skill model is the harness's class with random weights: its speed does not depend on training.

It also prints the share of the loop's CPU time spent inside the two PPO updates, and the ratio the loop
would reach if they cost nothing: the paper's residual update (10 epochs of minibatch 64 through two
256 x 256 nets per 4,000 env steps) is mostly matrix arithmetic, so that share is a floor no per-step
optimisation removes.
"""

from __future__ import annotations

import argparse
import os
import time


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="fetch-slippery-push")
    p.add_argument("--preset", default="paper", choices=["paper", "released"])
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--rounds", type=int, default=3)
    args = p.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # before numpy/torch load their thread pools

    import torch

    from reskill_bench.reskill.agent import ReSkillAgent
    from reskill_bench.reskill.config import get_reskill_config
    from reskill_bench.bench.agent_speed import compare_agent_speed
    from reskill_bench.settings import parse_settings
    from reskill_bench.reskill.skill_config import get_config
    from reskill_bench.reskill.model import SkillModel
    from reskill_bench.tasks import get_task

    torch.set_num_threads(1)
    task = get_task(args.task)
    torch.manual_seed(0)
    model = SkillModel(get_config(args.preset), task.skill_state_dim, task.action_dim)
    cfg = get_reskill_config(args.preset, task=task.name, overrides=parse_settings(args.overrides))
    agent = ReSkillAgent(task.make, model, cfg, seed=0)
    update_cpu = [0.0]
    for learner in (agent.hl, agent.res):  # time the updates from outside, on this instance only
        def timed(buffer, last_value=0.0, _update=learner.update):
            c = time.process_time()
            try:
                return _update(buffer, last_value)
            finally:
                update_cpu[0] += time.process_time() - c
        learner.update = timed
    c0 = time.process_time()
    res = compare_agent_speed(agent, task.make, steps=cfg.rollout_steps, rounds=args.rounds)
    total_cpu = time.process_time() - c0
    print(f"{task.name} {args.preset} {args.overrides}: rounds of {cfg.rollout_steps} env steps")
    print(f"  raw env steps/s   {[round(x) for x in res.raw_rounds]}")
    print(f"  learn env steps/s {[round(x) for x in res.learn_rounds]}")
    print(f"  ratio {res.ratio:.2f} (wall), {res.cpu_ratio:.2f} (CPU time); gate weight at the end "
          f"{agent.metrics()['gate_weight']:.3f}")
    learn_cpu = args.rounds * cfg.rollout_steps / res.learn_cpu_steps_per_s  # approx: rounds' CPU time
    share = update_cpu[0] / max(learn_cpu, 1e-9)
    print(f"  PPO updates {share:.0%} of the loop's CPU time ({update_cpu[0]:.1f} s of {total_cpu:.1f} s in all); "
          f"ratio with free updates {res.cpu_ratio / max(1.0 - share, 1e-9):.2f} (CPU time)")


if __name__ == "__main__":
    main()
