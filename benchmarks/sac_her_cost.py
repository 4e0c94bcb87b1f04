"""What one ``sac-her`` env step costs, per SAC backend, side by side in one process.

    python benchmarks/sac_her_cost.py [--task fetch-push-stock] [--steps 1000000] [--updates 300] [--rounds 3]
                                      [--backends sb3,sbx,sbx@4] [--cpu 0]

Off-policy SAC makes one gradient update per env step (``train_freq=1``, ``gradient_steps=1``), so a trial's
length is its env steps times (env step + action selection + one update of batch 256 through the actor, both
critics and the target critics). For each backend the script builds ``sac-her``'s model exactly as a trial
does (goal-dict observations, SB3's ``HerReplayBuffer`` with the method's relabelling settings, the same SAC
hyperparameters), fills the replay buffer past ``learning_starts``, then alternates, for ``--rounds`` rounds,
the measurements side by side: ``--updates`` raw env steps on random actions, ``--updates`` updates as the
loop makes them (``model.train(gradient_steps, batch)``: HER sampling included), and ``learn(--updates)``
(the whole loop: act, step, store, update). It prints the medians in CPU ms per env step (process CPU time:
steadier than wall time on a shared machine, and it counts every thread a backend starts), each backend's
loop ratio to SB3's, and the projected single-core hours for ``--steps`` env steps.

The process pins itself to one core (``--cpu``; -1 leaves the affinity alone), because a sweep runs one
trial per core: a backend that spreads one trial over both cores would only be faster by taking a core
from the trial beside it.

Backends: ``sb3`` (Stable-Baselines3's torch SAC, what every committed trial ran) and ``sbx`` (SBX, the JAX
port of SB3 by SB3's maintainer: the same off-policy loop and replay buffers, a jitted update), measured only
when installed: ``pip install -e ".[sbx]"`` (sbx-rl 0.28.0; with this project's numpy<2 pin pip resolves
jax/jaxlib 0.7.1). ``NAME@K`` is that backend updating K times every K env steps (``train_freq=K,
gradient_steps=K``: the same updates per env step, made K at a time, so a jitted backend pays its per-call
overhead once per K; the policy then acts K - 1 steps on weights one batch older). docs/performance.md has the
figures this machine gave and why no faster backend ships.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import time

PROCESS_HOURS = 2.5  # what one process can count on in one session of these machines


def _cpu_ms_per(fn, n: int) -> float:
    t = time.process_time()
    fn()
    return (time.process_time() - t) / n * 1e3


def _sb3_model(task, config, seed):
    from reskill_bench.methods import get_method

    agent = get_method("sac-her").build_agent(task, config, seed, {}, task.make)
    return agent.model


def _sbx_model(task, config, seed):
    """SBX's SAC with sac-her's buffer, relabelling and hyperparameters (the same kwargs the method passes)."""
    import gymnasium as gym
    import sbx
    from stable_baselines3 import HerReplayBuffer

    env = gym.wrappers.FilterObservation(task.make(), ["observation", "achieved_goal", "desired_goal"])
    her = {"n_sampled_goal": config.n_sampled_goal, "goal_selection_strategy": config.goal_selection_strategy}
    return sbx.SAC("MultiInputPolicy", env, seed=seed, verbose=0, replay_buffer_class=HerReplayBuffer,
                   replay_buffer_kwargs=her, learning_rate=config.learning_rate, buffer_size=config.buffer_size,
                   batch_size=config.batch_size, gamma=config.gamma, tau=config.tau,
                   learning_starts=config.learning_starts, train_freq=config.train_freq,
                   gradient_steps=config.gradient_steps, policy_kwargs={"net_arch": list(config.net_arch)})


BUILDERS = {"sb3": _sb3_model, "sbx": _sbx_model}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="fetch-push-stock")
    p.add_argument("--steps", type=int, default=1_000_000, help="trial length to project (env steps)")
    p.add_argument("--updates", type=int, default=300, help="env steps / updates per measurement")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--backends", default="sb3,sbx", help="comma-separated: sb3, sbx (skipped if not installed)")
    p.add_argument("--cpu", type=int, default=0, help="core to pin this process to (-1: leave the affinity)")
    args = p.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # before numpy/torch load their thread pools
    if args.cpu >= 0 and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {args.cpu})

    import numpy as np
    import torch

    from reskill_bench.methods import get_method
    from reskill_bench.tasks import get_task

    torch.set_num_threads(1)  # as a sweep trial runs (cpus_per_trial: 1)
    task = get_task(args.task)
    config = get_method("sac-her").make_config({})
    models = {}
    for name in args.backends.split(","):
        backend, _, every = name.partition("@")
        if backend not in BUILDERS or not (every == "" or every.isdigit() and int(every) >= 1):
            sys.exit(f"unknown backend {name!r}: choose from {', '.join(BUILDERS)}, each optionally @K (K >= 1)")
        k = int(every or 1)
        try:
            models[name] = BUILDERS[backend](task, dataclasses.replace(config, train_freq=k, gradient_steps=k),
                                             args.seed)
        except ImportError as e:
            print(f"{name}: not installed ({e.name}); pip install -e \".[sbx]\" to measure it", file=sys.stderr)
            continue
        models[name].learn(config.learning_starts + task.horizon)  # random warm-up, then the first updates
        models[name].learn(args.updates, reset_num_timesteps=False)  # compile (sbx) outside the measurement

    env = task.make()
    env.reset(seed=args.seed)
    rng = np.random.default_rng(args.seed)

    def raw_steps() -> None:
        for _ in range(args.updates):
            _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
            if term or trunc:
                env.reset()

    def updates(model) -> None:  # as the loop makes them: gradient_steps at a time
        for _ in range(args.updates // model.gradient_steps):
            model.train(gradient_steps=model.gradient_steps, batch_size=config.batch_size)

    env_ms: list[float] = []
    upd_ms: dict[str, list[float]] = {k: [] for k in models}
    loop_ms: dict[str, list[float]] = {k: [] for k in models}
    for _ in range(args.rounds):  # interleaved, so a change in the machine's load hits every backend alike
        env_ms.append(_cpu_ms_per(raw_steps, args.updates))
        for name, model in models.items():
            upd_ms[name].append(_cpu_ms_per(lambda m=model: updates(m), args.updates))
            loop_ms[name].append(_cpu_ms_per(lambda m=model: m.learn(args.updates, reset_num_timesteps=False),
                                             args.updates))
    med = statistics.median
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"sac-her on {args.task}, one core, batch {config.batch_size}, net {config.net_arch}, median of "
          f"{args.rounds} rounds x {args.updates}, CPU ms per env step (load average {load:.2f}):")
    print(f"  env step alone (random actions)   {med(env_ms):7.2f}")
    ref = med(loop_ms["sb3"]) if "sb3" in models else None  # what every committed trial ran
    for name in models:
        u, lp = med(upd_ms[name]), med(loop_ms[name])
        hours = lp * args.steps / 1e3 / 3600
        ratio = f"   loop speed-up over sb3 {ref / lp:.2f}x" if ref is not None else ""
        print(f"  {name:6s} update alone {u:7.2f}   whole loop {lp:7.2f} ({1e3 / lp:.0f} env steps/s){ratio}")
        print(f"         {args.steps} env steps: {hours:.1f} core-hours, {hours / PROCESS_HOURS:.1f}x the "
              f"{PROCESS_HOURS} h one process can count on")


if __name__ == "__main__":
    main()
