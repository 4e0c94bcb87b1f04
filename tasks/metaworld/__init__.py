"""The Meta-World port (Sawyer arm, 4-d action): two demonstration tasks driven by Meta-World's own expert
policies and five downstream tasks, each with a shift its demonstrations never showed.

Every task: episode length 200 steps, skill horizon 10 (so 20 skills an episode), observation 36, skill state
39 (= Meta-World's own observation). ``metaworld`` itself loads only when a task is built.
"""

from __future__ import annotations

from reskill_bench.tasks.demonstrators import register_demonstrator
from reskill_bench.tasks.metaworld import demonstrators as _demos
from reskill_bench.tasks.metaworld.env import HORIZON, OBS_DIM, SKILL_HORIZON, SKILL_STATE_DIM
from reskill_bench.tasks.registry import Shift, TaskSpec, register_task

_ENV = "reskill_bench.tasks.metaworld.env"


def _spec(name: str, cls: str, role: str, demonstrators: tuple[str, ...], description: str,
          skills_from: str | None = None, shifts: dict[str, Shift] | None = None) -> TaskSpec:
    return TaskSpec(
        name=name, suite="metaworld", role=role, gym_id=f"reskill_bench/{cls.removesuffix('Env')}-v0",
        entry_point=f"{_ENV}:{cls}", horizon=HORIZON, obs_dim=OBS_DIM, action_dim=4,
        skill_state_dim=SKILL_STATE_DIM, skills_from=skills_from, demonstrators=demonstrators,
        skill_horizon=SKILL_HORIZON, description=description, shifts=shifts or {},
    )


METAWORLD_TASKS = (
    _spec("metaworld-push", "MetaWorldPushEnv", "demonstration", ("metaworld-push",),
          "push-v3: push the puck to a goal on the table (Meta-World's expert)"),
    _spec("metaworld-pick-place", "MetaWorldPickPlaceEnv", "demonstration", ("metaworld-pick-place",),
          "pick-place-v3: lift the puck to a goal 5-30 cm up (Meta-World's expert)"),
    _spec("metaworld-push-wall", "MetaWorldPushWallEnv", "downstream", ("metaworld-push",),
          "push-wall-v3: a 24 x 2 x 12 cm wall between puck and goal (obstacle)", "metaworld-push"),
    _spec("metaworld-pick-place-wall", "MetaWorldPickPlaceWallEnv", "downstream", ("metaworld-pick-place",),
          "pick-place-wall-v3: a wall between puck and goal to lift over (obstacle)", "metaworld-pick-place"),
    _spec("metaworld-slippery-push", "MetaWorldSlipperyPushEnv", "downstream", ("metaworld-push",),
          "push-v3 with every geom's sliding friction x 0.25 (friction)", "metaworld-push",
          {"friction_scale": Shift(0.25, 0.01, 2.0, "factor on every geom's sliding friction (1 = stock)")}),
    _spec("metaworld-shelf-place", "MetaWorldShelfPlaceEnv", "downstream", ("metaworld-pick-place",),
          "shelf-place-v3: place the block on a shelf 30 cm up, inside its frame (height, layout)",
          "metaworld-pick-place"),
    _spec("metaworld-pick-place-high", "MetaWorldPickPlaceHighEnv", "downstream", ("metaworld-pick-place",),
          "pick-place-v3 with the goal 35-45 cm up, above every demonstration goal (height)",
          "metaworld-pick-place"),
)

# Built once, so registering the suite again registers the very same constructors.
_FACTORIES = {name: _demos.factory(name) for name in _demos.EXPERTS}


def register() -> None:
    """Register the Meta-World suite (entry point of the ``reskill_bench.tasks`` group)."""
    for name, make in _FACTORIES.items():
        register_demonstrator(name, make)
    for spec in METAWORLD_TASKS:
        register_task(spec)
