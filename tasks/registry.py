"""The task registry: every task of every suite, by name.

A task is a :class:`TaskSpec`: its name, suite, role (``demonstration`` tasks give datasets, ``downstream``
tasks are where RL is measured, ``reference`` tasks exist for benchmarks), the demonstration task its skills
come from, its horizon and dimensions, and the Gymnasium id it is registered under. Suites register
their tasks here with :func:`register_task`; :func:`reskill_bench.tasks.load_suites` runs every suite's
``register()`` (the ``reskill_bench.tasks`` entry-point group, the built-in Fetch suite included, so a
third-party suite plugs in the same way) once, on ``import reskill_bench``, so the lookups below see every
suite's tasks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

from reskill_bench.errors import unknown_name

#: ``control``: a downstream-shaped task with no shift from its demonstrations (a learnability check)
ROLES = ("demonstration", "downstream", "control", "reference")


@dataclass(frozen=True)
class TaskSpec:
    """One registered task."""

    name: str
    suite: str
    role: str
    gym_id: str
    entry_point: str
    horizon: int
    obs_dim: int
    action_dim: int
    skill_state_dim: int
    skills_from: str | None = None
    #: scripted controllers, by name, that solve the task; a demonstration task collects with all of them
    demonstrators: tuple[str, ...] = ()
    #: steps per skill for skill-based methods on this task
    skill_horizon: int = 10
    description: str = ""
    kwargs: dict[str, Any] = field(default_factory=dict)
    #: indices of velocity features in the skill state (the skill decoder leaves them out by default)
    skill_state_velocity_dims: tuple[int, ...] = ()
    #: the largest reward of one step (every suite's rewards are sparse 0/1): horizon x this bounds a return
    max_step_reward: float = 1.0

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise ValueError(f"task {self.name}: role must be one of {ROLES}, got {self.role!r}")

    def make(self, **kwargs: Any) -> gym.Env:
        """Build the task through ``gymnasium.make`` (with its time limit)."""
        return gym.make(self.gym_id, **{**self.kwargs, **kwargs})

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name, "suite": self.suite, "role": self.role, "skills_from": self.skills_from,
            "obs_dim": self.obs_dim, "action_dim": self.action_dim, "skill_state_dim": self.skill_state_dim,
            "horizon": self.horizon, "skill_horizon": self.skill_horizon, "gym_id": self.gym_id,
            "demonstrators": list(self.demonstrators), "description": self.description,
        }


_TASKS: dict[str, TaskSpec] = {}


def register_task(spec: TaskSpec) -> None:
    """Add a task to the registry (and to Gymnasium's, under ``spec.gym_id``)."""
    if spec.name in _TASKS and _TASKS[spec.name] != spec:
        raise ValueError(f"task {spec.name!r} is already registered differently")
    _TASKS[spec.name] = spec
    if spec.gym_id not in gym.registry:
        gym.register(id=spec.gym_id, entry_point=spec.entry_point, max_episode_steps=spec.horizon,
                     kwargs=dict(spec.kwargs))


def list_tasks(role: str | None = None, suite: str | None = None) -> list[TaskSpec]:
    """Registered tasks, optionally filtered by role and suite, in registration order."""
    return [t for t in _TASKS.values() if (role is None or t.role == role) and (suite is None or t.suite == suite)]


def get_task(name: str) -> TaskSpec:
    """The task called ``name``; an unknown name is a UserError naming the close matches."""
    if name not in _TASKS:
        raise unknown_name("task", name, _TASKS)
    return _TASKS[name]


def make_task(name: str, **kwargs: Any) -> gym.Env:
    """``get_task(name).make(**kwargs)``."""
    return get_task(name).make(**kwargs)
