"""What one ``sac-her`` env step costs, and what a trial of a given length therefore takes on this machine.

    python benchmarks/sac_her_cost.py [--task fetch-push-stock] [--steps 1000000] [--updates 300] [--rounds 3]

Off-policy SAC makes one gradient update per env step (``train_freq=1``, ``gradient_steps=1``), so a trial's
length is its env steps times (env step + action selection + one update of batch 256 through the actor, both
critics and the target critics). The script builds the ``sac-her`` method exactly as a trial does, fills the
replay buffer past ``learning_starts``, then alternates, for ``--rounds`` rounds, three measurements side by
side: ``--updates`` raw env steps on random actions, ``--updates`` calls of the SB3 update alone, and
``agent.learn(--updates)`` (the whole loop: act, step, store, update). It prints the medians in this process's
CPU time (steadier than wall time on a shared machine), the update's share of the loop, and the projected
single-core hours for ``--steps`` env steps against the 2.5 hours a process can count on here.

This is the measurement behind ladder rung 5's status: ``sac-her`` 2 x 1M env steps on ``fetch-push-stock``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

PROCESS_HOURS = 2.5  # what one process can count on in one session of these machines


def _cpu_ms_per(fn, n: int) -> float:
    t = time.process_time()
    fn()
    return (time.process_time() - t) / n * 1e3


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="fetch-push-stock")
    p.add_argument("--steps", type=int, default=1_000_000, help="trial length to project (env steps)")
    p.add_argument("--updates", type=int, default=300, help="env steps / updates per measurement")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # before numpy/torch load their thread pools

    import numpy as np
    import torch

    from reskill_bench.methods import get_method
    from reskill_bench.tasks import get_task

    torch.set_num_threads(1)  # as a sweep trial runs (cpus_per_trial: 1)
    task = get_task(args.task)
    method = get_method("sac-her")
    config = method.make_config({})
    agent = method.build_agent(task, config, args.seed, {}, task.make)
    agent.learn(config.learning_starts + task.horizon)  # random warm-up, then the first updates
    model = agent.model

    env = task.make()
    env.reset(seed=args.seed)
    rng = np.random.default_rng(args.seed)

    def raw_steps() -> None:
        for _ in range(args.updates):
            _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
            if term or trunc:
                env.reset()

    env_ms, upd_ms, loop_ms = [], [], []
    for _ in range(args.rounds):
        env_ms.append(_cpu_ms_per(raw_steps, args.updates))
        upd_ms.append(_cpu_ms_per(lambda: model.train(gradient_steps=args.updates, batch_size=config.batch_size),
                                  args.updates))
        loop_ms.append(_cpu_ms_per(lambda: agent.learn(args.updates), args.updates))
    env_m, upd_m, loop_m = (statistics.median(x) for x in (env_ms, upd_ms, loop_ms))
    hours = loop_m * args.steps / 1e3 / 3600
    print(f"sac-her on {args.task}, torch threads 1, batch {config.batch_size}, net {config.net_arch}, "
          f"median of {args.rounds} rounds x {args.updates}, CPU ms per env step:")
    print(f"  env step alone (random actions)   {env_m:7.2f}")
    print(f"  SB3 SAC update alone              {upd_m:7.2f}")
    print(f"  whole loop (agent.learn)          {loop_m:7.2f}   ({1e3 / loop_m:.0f} env steps/s of one core)")
    print(f"  update's share of the loop        {upd_m / loop_m:7.2f}")
    print(f"  {args.steps} env steps: {hours:.1f} core-hours, {hours / PROCESS_HOURS:.1f}x the "
          f"{PROCESS_HOURS} h one process can count on")


if __name__ == "__main__":
    main()
