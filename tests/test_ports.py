"""The Meta-World and robosuite ports: registry, Gymnasium API, seeding, demonstrators and the shifts."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import reskill_bench  # noqa: F401  (registers the gym ids)
from reskill_bench.data.collect import run_episode
from reskill_bench.tasks import get_task, list_tasks
from reskill_bench.tasks.demonstrators import get_demonstrator, list_demonstrators

MW = [t.name for t in list_tasks(suite="metaworld")]
RS = [t.name for t in list_tasks(suite="robosuite")]


def test_both_suites_register_with_demonstration_and_downstream_tasks():
    assert {"metaworld-push", "metaworld-pick-place", "metaworld-push-wall", "metaworld-slippery-push",
            "metaworld-shelf-place"} <= set(MW)
    assert {"robosuite-lift", "robosuite-pick-place", "robosuite-stack", "robosuite-slippery-pick-place"} <= set(RS)
    for name in MW + RS:
        t = get_task(name)
        assert t.horizon // t.skill_horizon <= 30  # at most ~30 skills a task
        src = get_task(t.skills_from or t.name)
        assert src.role == "demonstration" and src.skill_state_dim == t.skill_state_dim
        for d in t.demonstrators:
            assert d in list_demonstrators()


def test_importing_the_package_loads_neither_simulator():
    code = ("import sys, reskill_bench; from reskill_bench.tasks import list_tasks; list_tasks(); "
            "print('metaworld' in sys.modules, 'robosuite' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


def _check_api(env, spec, steps):
    obs, info = env.reset(seed=3)
    assert obs["observation"].shape == (spec.obs_dim,) and env.action_space.shape == (4,)
    assert env.observation_space.contains(obs) or spec.suite == "metaworld"
    assert env.unwrapped.skill_state(obs).shape == (spec.skill_state_dim,)
    np.testing.assert_allclose(obs["achieved_goal"], env.unwrapped.object_position())
    a, _ = env.reset(seed=11)
    b, _ = env.reset(seed=12)
    c, _ = env.reset(seed=11)
    for k in a:
        np.testing.assert_array_equal(a[k], c[k])
    assert not np.array_equal(a["achieved_goal"], b["achieved_goal"]) or not np.array_equal(
        a["desired_goal"], b["desired_goal"])
    env.reset(seed=0)
    for t in range(steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert isinstance(info["is_success"], bool) and reward == float(info["is_success"])
        assert not terminated
        assert truncated == (t == spec.horizon - 1)


@pytest.mark.parametrize("name", MW)
def test_metaworld_task_api_seeding_and_truncation(name):
    spec = get_task(name)
    env = gym.make(spec.gym_id)
    assert env.spec.max_episode_steps == spec.horizon
    _check_api(env, spec, spec.horizon)
    # the Meta-World observation the experts read is exactly the skill state
    obs, _ = env.reset(seed=5)
    flat = env.unwrapped.mw._get_obs()
    np.testing.assert_allclose(env.unwrapped.skill_state(obs)[:18], flat[:18])
    np.testing.assert_allclose(obs["desired_goal"], flat[-3:])


@pytest.mark.parametrize("name", RS)
def test_robosuite_task_api_seeding(name):
    spec = get_task(name)
    _check_api(spec.make(), spec, 3)


def test_robosuite_instances_build_the_same_scene():
    """robosuite samples the cube's size once per instance: two instances (as two worker processes build
    them) must give the same episode for the same seed, or datasets would not reproduce."""
    a, b = (get_task("robosuite-pick-place").make() for _ in range(2))
    cube = a.unwrapped.rs.cube.root_body
    sizes = [e.unwrapped.sim.model.geom_size[e.unwrapped.sim.model.body_geomadr[
        e.unwrapped.sim.model.body_name2id(cube)]].copy() for e in (a, b)]
    np.testing.assert_array_equal(sizes[0], sizes[1])
    obs_a, obs_b = a.reset(seed=11)[0], b.reset(seed=11)[0]
    for key in obs_a:
        np.testing.assert_array_equal(obs_a[key], obs_b[key])


def test_robosuite_horizon_becomes_truncation_not_termination():
    env = get_task("robosuite-lift").make()
    env.reset(seed=0)
    for t in range(env.unwrapped.horizon):
        _, _, terminated, truncated, _ = env.unwrapped.step(np.zeros(4))  # robosuite's own done, no TimeLimit
        assert not terminated and truncated == (t == env.unwrapped.horizon - 1)


@pytest.mark.parametrize("task,expert", [("metaworld-push", "metaworld-push"),
                                         ("metaworld-pick-place", "metaworld-pick-place")])
def test_metaworld_experts_succeed_through_the_port(task, expert):
    """Meta-World's own expert policies, with the default collection noise, on 10 seeded episodes."""
    env = get_task(task).make()
    wins = [run_episode(env, get_demonstrator(expert, noise=0.5), seed, np.random.default_rng(seed)).succeeded
            for seed in range(10)]
    assert np.mean(wins) >= 0.8, wins


@pytest.mark.parametrize("task", ["robosuite-lift", "robosuite-pick-place"])
def test_robosuite_demonstrators_succeed(task):
    env = get_task(task).make()
    demo = get_task(task).demonstrators[0]
    wins = [run_episode(env, get_demonstrator(demo, noise=0.5), seed, np.random.default_rng(seed)).succeeded
            for seed in range(3)]
    assert sum(wins) >= 2, wins


def test_success_is_reported_when_the_object_is_at_the_goal():
    env = get_task("metaworld-push").make()
    obs, _ = env.reset(seed=0)
    assert not env.step(np.zeros(4))[-1]["is_success"]
    env.unwrapped.set_object_pose("object0", obs["desired_goal"] + [0.0, 0.0, 0.0])
    assert env.step(np.zeros(4))[-1]["is_success"]


@pytest.mark.parametrize("name", MW + RS)
def test_goal_relabelling_api_is_vectorised_and_agrees_with_the_step(name):
    """HER and HAC relabel through ``compute_reward``/``goal_reached`` on goals alone: every port task must
    offer both, vectorised over leading axes, and score the env's own goals as its step does."""
    env = get_task(name).make()
    obs, _ = env.reset(seed=1)
    u = env.unwrapped
    ach = np.stack([obs["achieved_goal"], obs["desired_goal"], obs["achieved_goal"]])
    des = np.stack([obs["desired_goal"], obs["desired_goal"], obs["achieved_goal"] + [0.0, 0.0, 0.3]])
    r = u.compute_reward(ach, des, [{}] * 3)
    assert r.shape == (3,) and r.dtype == np.float64
    np.testing.assert_array_equal(r, u.goal_reached(ach, des).astype(np.float64))
    assert r[1] == 1.0 and r[2] == 0.0  # a goal is met by itself, not by a point 30 cm above
    for _ in range(3):
        obs, reward, *_ , info = env.step(np.zeros(4))
        assert u.compute_reward(obs["achieved_goal"], obs["desired_goal"], info) == reward


@pytest.mark.parametrize("name", ["robosuite-pick-place", "robosuite-slippery-pick-place",
                                  "robosuite-obstacle-pick-place"])
def test_robosuite_placement_reward_from_goals_matches_robosuite_at_the_goal(name):
    env = get_task(name).make()
    obs, _ = env.reset(seed=2)
    env.unwrapped.set_object_pose("object0", obs["desired_goal"])
    obs, reward, *_, info = env.step(np.zeros(4))
    assert info["is_success"] and reward == 1.0
    assert env.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"], info) == 1.0


@pytest.mark.parametrize("method", ["sac-her", "hac"])
@pytest.mark.parametrize("task", ["metaworld-slippery-push", "robosuite-slippery-pick-place"])
def test_goal_relabelling_methods_learn_on_the_ports(method, task):
    """Past their first updates (where relabelling starts), with tiny settings: a port's first sweep once
    failed here because its env had no ``compute_reward``."""
    from reskill_bench.methods import get_method

    spec, m = get_task(task), get_method(method)
    tiny = {"sac-her": {"learning_starts": spec.horizon + 10, "batch_size": 16, "buffer_size": 1000,
                        "net_arch": [16, 16]},
            "hac": {"batch_size": 16, "updates_per_episode": 1, "buffer_size": 2000}}[method]
    config = m.make_config(tiny, task=task)
    agent = m.build_agent(spec, config, 0, {}, spec.make)
    agent.learn(2 * spec.horizon + 50)
    assert agent.env_steps >= 2 * spec.horizon + 50
    assert all(np.isfinite(v) for v in agent.metrics().values() if isinstance(v, float))


# --------------------------------------------------------------------------------------------------
# The shifts are real
# --------------------------------------------------------------------------------------------------
def test_metaworld_friction_shift_is_in_the_compiled_model():
    stock = get_task("metaworld-push").make().unwrapped.model.geom_friction[:, 0]
    slip = get_task("metaworld-slippery-push").make().unwrapped.model.geom_friction[:, 0]
    np.testing.assert_allclose(slip, 0.25 * stock)
    assert stock.max() >= 1.0 and slip.max() <= 0.5


def test_metaworld_wall_lies_between_the_puck_and_the_goal():
    env = get_task("metaworld-push-wall").make().unwrapped
    m = env.model
    wall = m.body("wall").id
    boxes = [g for g in range(m.ngeom) if m.geom_bodyid[g] == wall and m.geom_type[g] == 6]  # mjGEOM_BOX
    assert boxes
    np.testing.assert_allclose(m.geom_size[boxes[0]], [0.12, 0.01, 0.06])
    assert "wall" not in [m.body(i).name for i in range(get_task("metaworld-push").make().unwrapped.model.nbody)]
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        wall_y = env.data.body("wall").xpos[1]
        assert obs["achieved_goal"][1] < wall_y < obs["desired_goal"][1]


def test_metaworld_height_shifts_raise_the_goal_above_every_demonstration_goal():
    def goal_z(name, n=8):
        env = get_task(name).make()
        return np.array([env.reset(seed=s)[0]["desired_goal"][2] for s in range(n)])

    demo = np.r_[goal_z("metaworld-pick-place"), goal_z("metaworld-push")]
    assert demo.max() <= 0.3
    high, shelf = goal_z("metaworld-pick-place-high"), goal_z("metaworld-shelf-place")
    assert high.min() >= 0.35 and shelf.min() > 0.29
    assert "shelf" in " ".join(get_task("metaworld-shelf-place").make().unwrapped.model.body(i).name
                               for i in range(get_task("metaworld-shelf-place").make().unwrapped.model.nbody))


def test_robosuite_friction_and_height_shifts():
    stock = get_task("robosuite-pick-place").make().unwrapped
    slip = get_task("robosuite-slippery-pick-place").make().unwrapped
    g = slip.slippery_geoms()
    assert g and g == stock.slippery_geoms()
    np.testing.assert_allclose(slip.sim.model.geom_friction[g, 0], 0.25 * stock.sim.model.geom_friction[g, 0])
    assert slip.sim.model.geom_friction[g, 0].max() <= 0.25 + 1e-9
    # Stack: the cube goes on cube B's top, 4.5 cm above where the pick-and-place puts it down.
    stack = get_task("robosuite-stack").make()
    obs, _ = stack.reset(seed=0)
    b = obs["observation"][15:18]
    np.testing.assert_allclose(obs["desired_goal"], b + [0.0, 0.0, 0.045], atol=1e-3)
    place, _ = stock.reset(seed=0)
    assert obs["desired_goal"][2] - place["desired_goal"][2] > 0.04


# --------------------------------------------------------------------------------------------------
# robosuite-obstacle-pick-place: a fixed box across the middle of the cube-goal line
# --------------------------------------------------------------------------------------------------
def _obstacle_pose(env):
    m, d, g = env.sim.model, env.sim.data, env.obstacle_geom()
    return d.geom_xpos[g].copy(), d.geom_xmat[g].reshape(3, 3).copy(), m.geom_size[g].copy()


def test_robosuite_obstacle_task_is_registered_like_the_other_downstream_tasks():
    from reskill_bench.tasks.robosuite.env import OBS_DIM, SKILL_STATE_DIM

    spec, demo = get_task("robosuite-obstacle-pick-place"), get_task("robosuite-pick-place")
    assert "robosuite-obstacle-pick-place" in RS  # so the parametrised API/seeding test above runs on it too
    assert spec.role == "downstream" and spec.skills_from == "robosuite-pick-place"
    assert spec.demonstrators == ("robosuite-pick-place",)
    assert (spec.horizon, spec.skill_horizon, spec.action_dim) == (demo.horizon, demo.skill_horizon, demo.action_dim)
    assert spec.skill_state_dim == demo.skill_state_dim == SKILL_STATE_DIM
    assert spec.obs_dim == OBS_DIM + 3  # the 15 shared numbers, then the obstacle's centre
    env = spec.make()
    obs, _ = env.reset(seed=4)
    u = env.unwrapped
    np.testing.assert_allclose(obs["observation"][OBS_DIM:], u.obstacle_position())
    np.testing.assert_array_equal(u.skill_state(obs), np.r_[obs["observation"][:OBS_DIM], obs["desired_goal"]])


def test_robosuite_obstacle_is_a_static_box_between_the_cube_and_the_goal():
    from reskill_bench.tasks.robosuite.env import OBSTACLE_HALF_SIZE

    env = get_task("robosuite-obstacle-pick-place").make().unwrapped
    m, g = env.sim.model, env.obstacle_geom()
    body = m.geom_bodyid[g]
    assert m.geom_type[g] == 6 and m.geom_contype[g] and m.geom_conaffinity[g]  # a colliding mjGEOM_BOX
    # static: no joint, welded to the world, not a mocap body
    assert m.body_jntnum[body] == 0 and m.body_weldid[body] == 0 and m.body_mocapid[body] == -1
    np.testing.assert_allclose(m.geom_size[g], OBSTACLE_HALF_SIZE)
    plain = get_task("robosuite-pick-place").make().unwrapped.sim.model
    assert not any((plain.geom_id2name(i) or "").startswith("obstacle") for i in range(plain.ngeom))
    table_top = float(env.rs.table_offset[2])
    cube_half_diagonal = float(np.hypot(*env.rs.cube.size[:2]))
    for seed in range(8):
        obs, _ = env.reset(seed=seed)
        centre, rot, half = _obstacle_pose(env)
        start, goal = env.rs.start, obs["desired_goal"]
        seg = goal[:2] - start[:2]
        length = float(np.linalg.norm(seg))
        along = float(np.dot(centre[:2] - start[:2], seg)) / length ** 2
        lateral = float(np.cross(seg / length, centre[:2] - start[:2]))
        assert 0.4 < along < 0.6 and abs(lateral) < 1e-6, (seed, along, lateral)
        assert abs(float(np.dot(rot[:2, 0], seg / length))) > 0.999  # thin along the line, wide across it
        assert abs(rot[2, 2] - 1.0) < 1e-9  # upright
        for p in (start, goal):  # footprint gap to the cube's start and to the goal: more than a cube's half-diagonal
            local = rot[:2, :2].T @ (p[:2] - centre[:2])
            gap = float(np.linalg.norm(np.maximum(np.abs(local) - half[:2], 0.0)))
            assert gap > cube_half_diagonal + 0.01, (seed, gap)
        assert abs(centre[2] - half[2] - table_top) < 1e-9  # standing on the table
        assert obs["observation"][2] - (centre[2] + half[2]) > 0.15  # the gripper starts far above its top


def test_robosuite_obstacle_reset_is_deterministic():
    env = get_task("robosuite-obstacle-pick-place").make().unwrapped
    env.reset(seed=7)
    a = _obstacle_pose(env)
    env.reset(seed=8)
    b = _obstacle_pose(env)
    env.reset(seed=7)
    c = _obstacle_pose(env)
    for x, z in zip(a, c):
        np.testing.assert_array_equal(x, z)
    assert not np.allclose(a[0], b[0])
    # the obstacle's pose depends on the seed only, not on the instance (robosuite draws each instance's cube size)
    other = get_task("robosuite-obstacle-pick-place").make().unwrapped
    other.reset(seed=7)
    for x, z in zip(a, _obstacle_pose(other)):
        np.testing.assert_allclose(x, z, atol=1e-12)


def test_robosuite_obstacle_stops_a_cube_driven_along_the_table():
    env = get_task("robosuite-obstacle-pick-place").make().unwrapped
    m, d, g = env.sim.model, env.sim.data, env.obstacle_geom()
    cube_geoms = {m.geom_name2id(n) for n in env.rs.cube.contact_geoms}
    cube_body = m.body_name2id(env.rs.cube.root_body)

    def drive(collide: bool):
        """Push the cube along the table towards the goal (1.2 N through its centre of mass) for 0.5 s."""
        obs, _ = env.reset(seed=0)
        start, goal = obs["achieved_goal"], obs["desired_goal"]
        u = (goal[:2] - start[:2]) / np.linalg.norm(goal[:2] - start[:2])
        m.geom_contype[g] = m.geom_conaffinity[g] = int(collide)
        touched, furthest = False, 0.0
        for _ in range(10):
            d.xfrc_applied[cube_body, :2] = 1.2 * u
            env.step(np.zeros(4))
            furthest = max(furthest, float(np.dot(env.object_position()[:2] - start[:2], u)))
            touched |= any({c.geom1, c.geom2} & cube_geoms and g in (c.geom1, c.geom2) for c in d.contact[:d.ncon])
        return touched, furthest, float(np.linalg.norm(goal[:2] - start[:2]))

    try:
        touched, furthest, length = drive(True)
        assert touched and furthest < length / 2, (furthest, length)  # stopped before the midpoint
        touched, furthest, length = drive(False)  # the same push with the box made non-colliding
        assert not touched and furthest > length / 2 + 0.05, (furthest, length)
    finally:
        m.geom_contype[g] = m.geom_conaffinity[g] = 1
        d.xfrc_applied[:] = 0.0


def test_robosuite_scripted_pick_place_lifts_the_cube_over_the_obstacle():
    """The ``scripted`` row (the pick-and-place demonstrator, noise-free) on 10 seeded episodes: it carries the
    cube over the box (seeds 0-9: 6-10 successes over 13 processes, which draw different cube sizes; the
    misses fall on cube starts it also fails from on the plain task, see docs/tasks.md), so an impassable box would fail this."""
    env = get_task("robosuite-obstacle-pick-place").make()
    wins = [run_episode(env, get_demonstrator("robosuite-pick-place", noise=0.0), seed,
                        np.random.default_rng(seed)).succeeded for seed in range(10)]
    assert sum(wins) >= 4, wins
