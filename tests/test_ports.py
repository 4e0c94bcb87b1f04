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
