"""A training loop's env steps/s against raw env stepping, side by side in one process.

Rounds alternate: ``steps`` random-action steps on a fresh env of the task, then ``agent.learn(steps)``
(PPO updates included, as they fall). Both see the same background load, and the ratio of the medians is
what gets reported: how much of raw simulation speed the agent's loop keeps.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from reskill_bench.bench.env_speed import steps_per_second


@dataclass(frozen=True)
class AgentSpeed:
    raw_steps_per_s: float  # median over rounds
    learn_steps_per_s: float  # median over rounds
    raw_rounds: list[float]
    learn_rounds: list[float]

    @property
    def ratio(self) -> float:
        return self.learn_steps_per_s / self.raw_steps_per_s


def compare_agent_speed(agent: Any, env_fn: Callable[[], Any], steps: int, rounds: int = 3,
                        seed: int = 0) -> AgentSpeed:
    """Median env steps/s of ``agent.learn`` and of random stepping on ``env_fn()``, interleaved."""
    env = env_fn()
    env.reset(seed=seed)
    steps_per_second(env, 50, np.random.default_rng(seed))  # warm-up
    raw, learn = [], []
    for r in range(rounds):
        raw.append(steps_per_second(env, steps, np.random.default_rng(seed + r)))
        t = time.perf_counter()
        agent.learn(steps)
        learn.append(steps / (time.perf_counter() - t))
    env.close()
    return AgentSpeed(statistics.median(raw), statistics.median(learn), raw, learn)
