"""An example reskill-bench method plugin: ``zero-action``, a policy that never moves.

Trivial, but a real method: it "learns" by stepping its own training env with zero actions (so it counts
true env steps, honours the callback and resumes), and it is the floor every learner must beat (on tasks where
the block can start at the goal its success rate is not zero). Written only against the public API:
``reskill_bench.methods.Method`` and the agent protocol of ``reskill_bench.agents.base``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reskill_bench.methods import Method


@dataclass
class ZeroActionConfig:
    gripper: float = 0.0  # the constant gripper command (-1 closes, 1 opens)


class ZeroActionAgent:
    def __init__(self, env, config: ZeroActionConfig, seed: int):
        self.env, self.config, self.seed = env, config, seed
        self.env_steps, self.episodes = 0, 0
        self._obs = None

    def _action(self) -> np.ndarray:
        a = np.zeros(self.env.action_space.shape, np.float32)
        a[-1] = self.config.gripper
        return a

    def learn(self, env_steps, callback=None) -> None:
        for _ in range(env_steps):
            if self._obs is None:
                self._obs, _ = self.env.reset(seed=self.seed * 100_003 + self.episodes)
            self._obs, _, terminated, truncated, _ = self.env.step(self._action())
            self.env_steps += 1
            if terminated or truncated:
                self._obs, self.episodes = None, self.episodes + 1
            if callback is not None and self.env_steps % 250 == 0 and not callback(self.env_steps):
                break

    def reset_episode(self) -> None:
        pass

    def act(self, obs, deterministic: bool = True) -> np.ndarray:
        return self._action()

    def state_dict(self) -> dict:
        return {"env_steps": self.env_steps, "episodes": self.episodes}

    def load_state_dict(self, state: dict) -> None:
        self.env_steps, self.episodes = int(state["env_steps"]), int(state["episodes"])
        self._obs = None

    def metrics(self) -> dict[str, float]:
        return {"episodes": float(self.episodes)}


class ZeroAction(Method):
    name = "zero-action"
    description = "example plugin: the zero action at every step (a floor for every learner)"
    config_class = ZeroActionConfig

    def build_agent(self, task, config, seed, artifacts, env_fn):
        return ZeroActionAgent(env_fn(), config, seed)
