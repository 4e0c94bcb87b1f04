"""Methods used only by the sweep tests (importable by Ray workers through PYTHONPATH)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reskill_bench.methods import Method


@dataclass
class BrokenConfig:
    message: str = "this method always fails"


class BrokenAgent:
    env_steps = 0

    def __init__(self, message: str):
        self.message = message

    def learn(self, env_steps, callback=None):
        raise RuntimeError(self.message)

    def act(self, obs, deterministic=True):
        return np.zeros(4)

    def reset_episode(self):
        pass

    def state_dict(self):
        return {}

    def load_state_dict(self, state):
        pass

    def metrics(self):
        return {}


class Broken(Method):
    """Raises in ``learn``: for the retry-then-record-failed path."""

    name = "broken"
    config_class = BrokenConfig

    def build_agent(self, task, config, seed, artifacts, env_fn):
        return BrokenAgent(config.message)
