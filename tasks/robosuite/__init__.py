"""The robosuite port (Panda, OSC position control): Lift and a pick-and-place on Lift's scene as
demonstration tasks with scripted demonstrators; Stack (a different placement height), a low-friction
pick-and-place and a pick-and-place over a fixed obstacle downstream.

Every task: episode length 100 steps at 20 Hz, skill horizon 10 (so 10 skills an episode), skill state 18.
``robosuite`` itself loads only when a task is built.
"""

from __future__ import annotations

from reskill_bench.tasks.demonstrators import register_demonstrator
from reskill_bench.tasks.registry import TaskSpec, register_task
from reskill_bench.tasks.robosuite import demonstrators as _demos
from reskill_bench.tasks.robosuite.env import HORIZON, OBS_DIM, SKILL_HORIZON, SKILL_STATE_DIM

_ENV = "reskill_bench.tasks.robosuite.env"


def _spec(name: str, cls: str, role: str, demonstrators: tuple[str, ...], description: str,
          skills_from: str | None = None, obs_dim: int = OBS_DIM) -> TaskSpec:
    return TaskSpec(
        name=name, suite="robosuite", role=role, gym_id=f"reskill_bench/{cls.removesuffix('Env')}-v0",
        entry_point=f"{_ENV}:{cls}", horizon=HORIZON, obs_dim=obs_dim, action_dim=4,
        skill_state_dim=SKILL_STATE_DIM, skills_from=skills_from, demonstrators=demonstrators,
        skill_horizon=SKILL_HORIZON, description=description,
    )


ROBOSUITE_TASKS = (
    _spec("robosuite-lift", "RobosuiteLiftEnv", "demonstration", ("robosuite-lift",),
          "Lift: grasp the cube and lift it over 4 cm (Panda, OSC position)"),
    _spec("robosuite-pick-place", "RobosuitePickPlaceEnv", "demonstration", ("robosuite-pick-place",),
          "Lift's scene, cube to a goal on the table (xy within 3 cm, resting)"),
    _spec("robosuite-stack", "RobosuiteStackEnv", "downstream", ("robosuite-pick-place",),
          "Stack: cube A onto cube B, placement 4.5 cm above the table (height)", "robosuite-pick-place",
          obs_dim=OBS_DIM + 3),
    _spec("robosuite-slippery-pick-place", "RobosuiteSlipperyPickPlaceEnv", "downstream", ("robosuite-pick-place",),
          "the pick-and-place with cube and table sliding friction x 0.25 (friction)", "robosuite-pick-place"),
    _spec("robosuite-obstacle-pick-place", "RobosuiteObstaclePickPlaceEnv", "downstream", ("robosuite-pick-place",),
          "the pick-and-place over a fixed 3 cm box across the middle of the cube-goal line (obstacle)",
          "robosuite-pick-place", obs_dim=OBS_DIM + 3),
)


def register() -> None:
    """Register the robosuite suite (entry point of the ``reskill_bench.tasks`` group)."""
    for name, make in _demos.FACTORIES.items():
        register_demonstrator(name, make)
    for spec in ROBOSUITE_TASKS:
        register_task(spec)
