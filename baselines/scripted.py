"""``scripted``: the demonstration controllers, unchanged, on a downstream task (evaluation only).

The row shows how far the domain shift hurts the demonstrators themselves: the same push / pick-and-place
/ hook state machines that produced the skill datasets, run noise-free on the shifted task. Which
controller runs is the task's ``demonstrators`` entry (e.g. push on Slippery Push), or ``controller=...``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from reskill_bench.errors import UserError, unknown_name
from reskill_bench.methods import Method
from reskill_bench.tasks.demonstrators import get_demonstrator, list_demonstrators


@dataclass
class ScriptedConfig:
    controller: str = "auto"  # "auto": the task's first listed demonstrator
    noise: float = 0.0  # exploration noise amplitude; 0 = the noise-free controller
    #: the controller's behaviour version (``tasks.demonstrators.version``), derived, not a setting: a changed
    #: controller is a new trial. Versions up to 3 (before this field) are left out of the trial's identity.
    controller_version: int = field(default=3, metadata={"hash": "omit-default"})


class ScriptedAgent:
    """Wraps a demonstrator; nothing to learn, nothing to checkpoint but the RNG seed."""

    def __init__(self, controller: str, noise: float, seed: int):
        self.controller = get_demonstrator(controller, noise=noise)
        self.seed = seed
        self._episode = 0

    env_steps = 0

    def learn(self, env_steps, callback=None) -> None:
        raise RuntimeError("the scripted method is evaluation-only")

    def reset_episode(self) -> None:
        self.controller.reset(np.random.default_rng([self.seed, self._episode]))
        self._episode += 1

    def act(self, obs: dict, deterministic: bool = True) -> np.ndarray:
        return self.controller.act(obs)

    def state_dict(self) -> dict:
        return {"episode": self._episode}

    def load_state_dict(self, state: dict) -> None:
        self._episode = int(state["episode"])

    def metrics(self) -> dict[str, float]:
        return {}


class Scripted(Method):
    name = "scripted"
    exact_resume = True  # nothing learns; the noise RNG is the whole state
    description = "the demonstration controllers unchanged on the task (evaluation only)"
    config_class = ScriptedConfig
    evaluation_only = True

    def make_config(self, overrides=None, task: str | None = None) -> ScriptedConfig:
        if "controller_version" in (overrides or {}):
            raise UserError(f"method {self.name}: controller_version is the controller's own, not a setting")
        config = super().make_config(overrides, task)
        if task is None:
            return config
        from reskill_bench.tasks import get_task
        from reskill_bench.tasks.demonstrators import version

        return dataclasses.replace(config, controller_version=version([self.controller(get_task(task), config)]))

    @staticmethod
    def controller(task, config: ScriptedConfig) -> str:
        """The demonstrator that runs on ``task`` (a UserError if there is none by that name)."""
        controller = config.controller
        if controller == "auto":
            if not task.demonstrators:
                raise unknown_name(f"controller for task {task.name} (it lists none)", "auto", list_demonstrators())
            controller = task.demonstrators[0]
        if controller not in list_demonstrators():
            raise unknown_name("controller", controller, list_demonstrators())
        return controller

    def check_config(self, config: ScriptedConfig, task=None) -> None:
        super().check_config(config, task)
        if task is not None:
            self.controller(task, config)

    def build_agent(self, task, config: ScriptedConfig, seed, artifacts, env_fn):
        return ScriptedAgent(self.controller(task, config), config.noise, seed)
