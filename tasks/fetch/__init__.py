"""The Fetch suite: the ReSkill paper's four downstream tasks and their two demonstration tasks."""

from __future__ import annotations

from reskill_bench.tasks.demonstrators import register_demonstrator
from reskill_bench.tasks.fetch.demonstrators import FETCH_DEMONSTRATORS
from reskill_bench.tasks.registry import Shift, TaskSpec, register_task

_ENV = "reskill_bench.tasks.fetch.tasks"
# Velocities in the skill state (observation ++ goal): the block's linear and angular velocity relative to
# the gripper, the gripper's and the fingers' (all times dt); for 40-d observations also the extra object's.
_VEL = tuple(range(14, 25))
_VEL_HOOK = _VEL + tuple(range(34, 40))

FETCH_TASKS = (
    TaskSpec(
        name="fetch-place-multigoal", suite="fetch", role="demonstration",
        gym_id="reskill_bench/FetchPlaceMultiGoal-v0", entry_point=f"{_ENV}:FetchPlaceMultiGoalEnv",
        horizon=50, obs_dim=25, action_dim=4, skill_state_dim=28, skill_state_velocity_dims=_VEL,
        demonstrators=("push", "pick-and-place"),
        description="one block, goal on the table around the gripper start (x +-0.15, y +-0.35)",
    ),
    TaskSpec(
        name="fetch-hook", suite="fetch", role="demonstration",
        gym_id="reskill_bench/FetchHook-v0", entry_point=f"{_ENV}:FetchHookEnv",
        horizon=100, obs_dim=40, action_dim=4, skill_state_dim=43, skill_state_velocity_dims=_VEL_HOOK,
        demonstrators=("hook",),
        description="L-shaped hook within reach, block out of reach beyond it, goal within reach",
    ),
    TaskSpec(
        name="fetch-slippery-push", suite="fetch", role="downstream", skills_from="fetch-place-multigoal",
        gym_id="reskill_bench/FetchSlipperyPush-v0", entry_point=f"{_ENV}:FetchSlipperyPushEnv",
        horizon=50, obs_dim=25, action_dim=4, skill_state_dim=28, skill_state_velocity_dims=_VEL,
        demonstrators=("push",),
        description="sliding friction 1.0 -> 0.25, fingers held closed; block within 3 cm (xy) of the goal",
        # 1.0 is the demonstrations' friction (the scene of fetch-push-control); the noise-free push
        # demonstrator solves 1.00 there, 0.90 at 0.25, 0.08 at 0.1, 0.01 at 0.05 (docs/tasks.md)
        shifts={"sliding_friction": Shift(0.25, 0.01, 2.0, "every geom's sliding friction (1.0 in the "
                                                            "demonstrations)")},
    ),
    TaskSpec(
        name="fetch-push-control", suite="fetch", role="control", skills_from="fetch-place-multigoal",
        gym_id="reskill_bench/FetchPushControl-v0", entry_point=f"{_ENV}:FetchPushControlEnv",
        horizon=50, obs_dim=25, action_dim=4, skill_state_dim=28, skill_state_velocity_dims=_VEL,
        demonstrators=("push",),
        description="no-shift control: Slippery Push's fixed goal and closed fingers at the demonstrations' "
                    "friction",
    ),
    TaskSpec(
        name="fetch-table-cleanup", suite="fetch", role="downstream", skills_from="fetch-place-multigoal",
        gym_id="reskill_bench/FetchTableCleanup-v0", entry_point=f"{_ENV}:FetchTableCleanupEnv",
        horizon=50, obs_dim=25, action_dim=4, skill_state_dim=28, skill_state_velocity_dims=_VEL,
        demonstrators=("pick-and-place",),
        description="a tray with sloped walls on the table; the block must end inside it, on its base",
    ),
    TaskSpec(
        name="fetch-pyramid-stack", suite="fetch", role="downstream", skills_from="fetch-place-multigoal",
        gym_id="reskill_bench/FetchPyramidStack-v0", entry_point=f"{_ENV}:FetchPyramidStackEnv",
        horizon=50, obs_dim=40, action_dim=4, skill_state_dim=28, skill_state_velocity_dims=_VEL,
        demonstrators=("pick-and-place",),
        description="stack the 5 cm block on a 7 cm, 10 kg block at a random place",
        # the noise-free pick-and-place demonstrator: 1.00 at 0.035, 0.82 at 0.065, 0.42 at 0.10 (docs/tasks.md)
        shifts={"big_half": Shift(0.035, 0.02, 0.15, "half the side of the big block, m (its top rises with it)")},
    ),
    TaskSpec(
        name="fetch-complex-hook", suite="fetch", role="downstream", skills_from="fetch-hook",
        gym_id="reskill_bench/FetchComplexHook-v0", entry_point=f"{_ENV}:FetchComplexHookEnv",
        horizon=100, obs_dim=40, action_dim=4, skill_state_dim=43, skill_state_velocity_dims=_VEL_HOOK,
        demonstrators=("hook",),
        description="random object shape/size/mass/friction, 8-9 fixed bumps; object to (1.65, 0.75, 0.42)",
    ),
    TaskSpec(
        name="fetch-push-stock", suite="fetch", role="reference",
        gym_id="reskill_bench/FetchPushStock-v0", entry_point=f"{_ENV}:FetchPushStockEnv",
        horizon=50, obs_dim=25, action_dim=4, skill_state_dim=28, skill_state_velocity_dims=_VEL,
        description="stock FetchPush-v4 scene through the harness's fast state reads (bench env, tests)",
    ),
    # Gymnasium-Robotics' FetchReach-v4, unchanged (rewards -1/0 as there) but for a goal test: the flat
    # baselines' sanity rung, where published results say PPO, HER and HAC reach ~100 % quickly.
    TaskSpec(
        name="fetch-reach-stock", suite="fetch", role="reference",
        gym_id="reskill_bench/FetchReachStock-v0",
        entry_point="reskill_bench.tasks.fetch.reach:FetchReachStockEnv", kwargs={"reward_type": "sparse"},
        horizon=50, obs_dim=10, action_dim=4, skill_state_dim=13, max_step_reward=0.0,
        description="stock FetchReach-v4 (Gymnasium-Robotics' class and rewards): move the gripper to a goal",
    ),
    # FetchReachDense-v4: the same env with the reward -distance to the goal. PPO has no signal on the sparse
    # reward until it reaches the goal by chance; this task tells a PPO that cannot learn from a broken one.
    TaskSpec(
        name="fetch-reach-dense-stock", suite="fetch", role="reference",
        gym_id="reskill_bench/FetchReachDenseStock-v0",
        entry_point="reskill_bench.tasks.fetch.reach:FetchReachStockEnv", kwargs={"reward_type": "dense"},
        horizon=50, obs_dim=10, action_dim=4, skill_state_dim=13, max_step_reward=0.0,
        description="stock FetchReachDense-v4 (reward: minus the distance to the goal): the dense-reward twin "
                    "of fetch-reach-stock",
    ),
)


def register() -> None:
    """Register the Fetch suite (entry point of the ``reskill_bench.tasks`` group)."""
    for name, make in FETCH_DEMONSTRATORS.items():
        register_demonstrator(name, make)
    for spec in FETCH_TASKS:
        register_task(spec)
