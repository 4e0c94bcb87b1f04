"""The task registry: every task of every suite, by name.

A task is a :class:`TaskSpec`: its name, suite, role (``demonstration`` tasks give datasets, ``downstream``
tasks are where RL is measured, ``reference`` tasks exist for benchmarks), the demonstration task its skills
come from, its horizon and dimensions, and the Gymnasium id it is registered under. Suites register
their tasks here with :func:`register_task`; :func:`reskill_bench.tasks.load_suites` runs every suite's
``register()`` (the ``reskill_bench.tasks`` entry-point group, the built-in Fetch suite included, so a
third-party suite plugs in the same way) once, on ``import reskill_bench``, so the lookups below see every
suite's tasks.

A task may declare **shift axes** (:class:`Shift`): constructor parameters that scale its shift from the
demonstrations, such as Slippery Push's sliding friction. A *variant* names a level on them,
``BASE@PARAM=VALUE`` (several: ``BASE@A=1.0@B=2.0``), e.g. ``fetch-slippery-push@sliding_friction=0.1``;
:func:`get_task` builds its :class:`TaskSpec` on demand (same environment class, the value passed to the
constructor), so every command and sweep spec that takes a task name takes a variant, and the variant's
canonical name (values as Python's shortest ``repr`` of the float, parameters sorted) is part of a trial's
identity. A variant naming the base's default value is still its own name, hence its own trial identity.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

from reskill_bench.errors import UserError, unknown_name

#: ``control``: a downstream-shaped task with no shift from its demonstrations (a learnability check)
ROLES = ("demonstration", "downstream", "control", "reference")


@dataclass(frozen=True)
class Shift:
    """One shift axis of a task: a constructor parameter, its value in the registered task, and the closed
    range a variant may set."""

    default: float
    low: float
    high: float
    description: str = ""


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
    #: shift axes by constructor parameter (a variant ``NAME@PARAM=VALUE`` sets one, see the module docstring)
    shifts: dict[str, Shift] = field(default_factory=dict)
    #: for a variant: the registered task it is a level of, and the values it sets
    variant_of: str | None = None
    shift_values: dict[str, float] = field(default_factory=dict)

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
            "shifts": {k: dataclasses.asdict(v) for k, v in self.shifts.items()},
            **({"variant_of": self.variant_of, "shift_values": dict(self.shift_values)} if self.variant_of else {}),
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


def split_variant(name: str) -> tuple[str, dict[str, str]]:
    """A task name's base and its ``@PARAM=VALUE`` parts, as written (no registry lookup, nothing
    validated but the shape): ``"a@x=0.1"`` -> ``("a", {"x": "0.1"})``."""
    base, *parts = name.split("@")
    values: dict[str, str] = {}
    for part in parts:
        key, sep, value = part.partition("=")
        if not sep or not key or not value:
            raise UserError(f"task {name!r}: {part!r} is not PARAM=VALUE (a variant is BASE@PARAM=VALUE, e.g. "
                            f"fetch-slippery-push@sliding_friction=0.1)")
        if key in values:
            raise UserError(f"task {name!r} sets {key} twice")
        values[key] = value
    return base, values


def variant_name(base: str, values: dict[str, float]) -> str:
    """The canonical name of a variant: parameters sorted, each value as ``repr(float)``."""
    return base + "".join(f"@{k}={float(values[k])!r}" for k in sorted(values))


def _variant(name: str) -> TaskSpec:
    base_name, raw = split_variant(name)
    if base_name not in _TASKS:
        raise unknown_name("task", base_name, _TASKS)
    base = _TASKS[base_name]
    if not base.shifts:
        raise UserError(f"task {name!r}: {base_name} has no shift axes to set (tasks with some: "
                        f"{', '.join(t.name for t in _TASKS.values() if t.shifts) or 'none'})")
    values: dict[str, float] = {}
    for key, text in raw.items():
        if key not in base.shifts:
            raise unknown_name(f"shift axis of task {base_name}", key, base.shifts)
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        axis = base.shifts[key]
        if not math.isfinite(value) or not axis.low <= value <= axis.high:
            raise UserError(f"task {name!r}: {key} must be a number in [{axis.low}, {axis.high}], got {text!r}")
        values[key] = value
    return dataclasses.replace(base, name=variant_name(base_name, values), kwargs={**base.kwargs, **values},
                               description=f"{base.description} [{', '.join(f'{k}={v!r}' for k, v in values.items())}]",
                               variant_of=base_name, shift_values=values)


def get_task(name: str) -> TaskSpec:
    """The task called ``name``, a registered one or a variant of one (``BASE@PARAM=VALUE``); an unknown name
    or a bad variant is a UserError naming what is wrong (and the close matches)."""
    if name in _TASKS:
        return _TASKS[name]
    if not isinstance(name, str) or "@" not in name:
        raise unknown_name("task", str(name), _TASKS)
    return _variant(name)


def make_task(name: str, **kwargs: Any) -> gym.Env:
    """``get_task(name).make(**kwargs)``."""
    return get_task(name).make(**kwargs)
