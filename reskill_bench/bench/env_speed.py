"""Env stepping speed: the harness's Fetch tasks against the stock Gymnasium-Robotics env, in one process.

The two envs are stepped in interleaved rounds (A, B, A, B, ...) with the same seeded random actions, so
background load on a shared machine hits both alike, and the ratio of medians is reported.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np


@dataclass(frozen=True)
class SpeedResult:
    name: str
    steps_per_s: float  # median over rounds
    rounds: list[float]


def steps_per_second(env: gym.Env, steps: int, rng: np.random.Generator) -> float:
    """Env steps per second over ``steps`` random-action steps (resets included, as in training)."""
    env.action_space.seed(int(rng.integers(2**31)))
    actions = rng.uniform(-1.0, 1.0, size=(steps, *env.action_space.shape))
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def compare(env_ids: dict, steps: int = 1000, rounds: int = 5, seed: int = 0) -> list[SpeedResult]:
    """Median steps/s of each ``gym.make(id)`` (or of each zero-argument env constructor) over interleaved
    rounds."""
    envs = {name: env_id() if callable(env_id) else gym.make(env_id) for name, env_id in env_ids.items()}
    for env in envs.values():
        env.reset(seed=seed)
        steps_per_second(env, 50, np.random.default_rng(seed))  # warm up caches and the env checker
    samples: dict[str, list[float]] = {name: [] for name in envs}
    for r in range(rounds):
        for name, env in envs.items():
            samples[name].append(steps_per_second(env, steps, np.random.default_rng(seed + r)))
    for env in envs.values():
        env.close()
    return [SpeedResult(name, statistics.median(v), v) for name, v in samples.items()]


#: MuJoCo's per-stage timers shown by :func:`stage_profile`: (label, timer), each a part of the step.
_STAGES = (("collision", "mjTIMER_POS_COLLISION"), ("constraint solver", "mjTIMER_CONSTRAINT"))


def stage_profile(env: gym.Env, steps: int, rng: np.random.Generator) -> dict[str, float]:
    """Where a MuJoCo env's step time goes: milliseconds per env step inside ``mj_step`` in all and in its
    collision and constraint-solver stages (MuJoCo's own timers), with the mean number of contacts and of
    constraint rows. Why one task steps slower than another is usually here: more contacts, more rows for
    the solver. Needs an env whose ``unwrapped`` has MuJoCo ``model`` and ``data`` (the Fetch suite)."""
    import mujoco

    u = env.unwrapped
    if not (isinstance(getattr(u, "model", None), mujoco.MjModel) and isinstance(getattr(u, "data", None),
                                                                                  mujoco.MjData)):
        raise TypeError(f"{type(u).__name__} has no MuJoCo model and data to profile")
    previous = mujoco.get_mjcb_time()
    mujoco.set_mjcb_time(lambda: time.perf_counter() * 1e3)  # MuJoCo's timers then read milliseconds
    total = {name: 0.0 for name in ("mj_step", *(label for label, _ in _STAGES))}
    ncon = nefc = 0
    try:
        actions = rng.uniform(-1.0, 1.0, size=(steps, *env.action_space.shape))
        for a in actions:
            d = u.data  # read each step: a task may switch models at reset
            for t in d.timer:
                t.duration, t.number = 0.0, 0
            _, _, terminated, truncated, _ = env.step(a)
            d = u.data
            total["mj_step"] += d.timer[mujoco.mjtTimer.mjTIMER_STEP].duration
            for label, timer in _STAGES:
                total[label] += d.timer[getattr(mujoco.mjtTimer, timer)].duration
            ncon += d.ncon
            nefc += d.nefc
            if terminated or truncated:
                env.reset()
    finally:
        mujoco.set_mjcb_time(previous)
    out = {f"{name} ms": v / steps for name, v in total.items()}
    out.update({"contacts": ncon / steps, "constraint rows": nefc / steps})
    return out
