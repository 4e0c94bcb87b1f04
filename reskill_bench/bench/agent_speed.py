"""A training loop's env steps/s against raw env stepping, side by side in one process.

Rounds alternate: ``steps`` random-action steps on a fresh env of the task, then ``agent.learn(steps)``
(PPO updates included, as they fall). Both see the same background load, and the ratio of the medians is
what gets reported: how much of raw simulation speed the agent's loop keeps. Each round is timed in wall
time and in this process's CPU time; on a machine shared with other work the CPU-time ratio is the steadier
estimate of what an idle machine's wall-clock ratio would be.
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
    raw_cpu_steps_per_s: float  # the same, per second of this process's CPU time
    learn_cpu_steps_per_s: float

    @property
    def ratio(self) -> float:
        return self.learn_steps_per_s / self.raw_steps_per_s

    @property
    def cpu_ratio(self) -> float:
        return self.learn_cpu_steps_per_s / self.raw_cpu_steps_per_s


def compare_agent_speed(agent: Any, env_fn: Callable[[], Any], steps: int, rounds: int = 3,
                        seed: int = 0) -> AgentSpeed:
    """Median env steps/s of ``agent.learn`` and of random stepping on ``env_fn()``, interleaved."""
    env = env_fn()
    env.reset(seed=seed)
    steps_per_second(env, 50, np.random.default_rng(seed))  # warm-up
    raw, learn, raw_cpu, learn_cpu = [], [], [], []
    for r in range(rounds):
        c = time.process_time()
        raw.append(steps_per_second(env, steps, np.random.default_rng(seed + r)))
        raw_cpu.append(steps / (time.process_time() - c))
        t, c = time.perf_counter(), time.process_time()
        agent.learn(steps)
        learn.append(steps / (time.perf_counter() - t))
        learn_cpu.append(steps / (time.process_time() - c))
    env.close()
    med = statistics.median
    return AgentSpeed(med(raw), med(learn), raw, learn, med(raw_cpu), med(learn_cpu))
