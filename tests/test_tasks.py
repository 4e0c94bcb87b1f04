"""The Fetch task suite: registry, Gymnasium API, seeding, scene edits and success tests."""

from __future__ import annotations

import gymnasium as gym
import gymnasium_robotics
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import reskill_bench  # noqa: F401  (registers the gym ids)
from reskill_bench.cli import main
from reskill_bench.tasks import get_task, list_tasks

SIX = ["fetch-place-multigoal", "fetch-hook", "fetch-slippery-push", "fetch-table-cleanup", "fetch-pyramid-stack",
       "fetch-complex-hook"]


def settle(env, steps=10, action=(0.0, 0.0, 0.0, 0.0)):
    for _ in range(steps):
        obs, *_ = env.step(np.array(action))
    return obs


def test_registry_lists_the_six_tasks_with_roles():
    names = [t.name for t in list_tasks(suite="fetch") if t.role in ("demonstration", "downstream")]
    assert names == SIX
    assert get_task("fetch-push-control").role == "control"
    assert {t.name for t in list_tasks(role="demonstration")} >= {"fetch-place-multigoal", "fetch-hook"}
    for name in SIX[2:]:
        t = get_task(name)
        assert t.role == "downstream"
        assert get_task(t.skills_from).role == "demonstration"
    assert get_task("fetch-complex-hook").skills_from == "fetch-hook"
    assert get_task("fetch-pyramid-stack").horizon == 50 and get_task("fetch-hook").horizon == 100


@pytest.mark.parametrize("name", SIX + ["fetch-push-control"])
def test_task_builds_with_plain_gym_make_and_passes_check_env(name):
    spec = get_task(name)
    env = gym.make(spec.gym_id)
    assert env.spec.max_episode_steps == spec.horizon
    obs, _ = env.reset(seed=3)
    assert obs["observation"].shape == (spec.obs_dim,)
    assert env.action_space.shape == (spec.action_dim,)
    skill_state = env.unwrapped.skill_state(obs)
    assert skill_state.shape == (spec.skill_state_dim,)
    assert skill_state.shape == (get_task(spec.skills_from or spec.name).skill_state_dim,)
    check_env(env.unwrapped, skip_render_check=True)
    # a full episode ends by truncation at the horizon, reporting is_success every step
    env.reset(seed=0)
    for _ in range(spec.horizon):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert isinstance(info["is_success"], bool)
        assert reward == float(info["is_success"])
        assert not terminated
    assert truncated


@pytest.mark.parametrize("name", SIX)
def test_reset_with_a_seed_reproduces_start_and_goal(name):
    env = get_task(name).make()
    a, _ = env.reset(seed=11)
    b, _ = env.reset(seed=12)
    c, _ = env.reset(seed=11)
    for k in a:
        np.testing.assert_array_equal(a[k], c[k])
    assert not np.array_equal(a["achieved_goal"], b["achieved_goal"]) or not np.array_equal(
        a["desired_goal"], b["desired_goal"])


def test_push_equivalent_matches_stock_fetch_push_exactly():
    """Same seed and actions -> same observations as stock FetchPush-v4: the speed-up changes no physics."""
    gym.register_envs(gymnasium_robotics)
    stock, ours = gym.make("FetchPush-v4"), get_task("fetch-push-stock").make()
    rng = np.random.default_rng(0)
    for seed in range(3):
        oa, _ = stock.reset(seed=seed)
        ob, _ = ours.reset(seed=seed)
        for t in range(50):
            for k in oa:
                np.testing.assert_allclose(ob[k], oa[k], rtol=0, atol=1e-9, err_msg=f"{k} at step {t}")
            action = rng.uniform(-1, 1, 4)
            oa, *_ = stock.step(action)
            ob, *_ = ours.step(action)


def test_place_multigoal_success_region():
    env = get_task("fetch-place-multigoal").make()
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    goal = obs["desired_goal"]
    assert abs(goal[2] - u.height_offset) < 1e-9  # goals lie on the table
    u.set_object_pose("object0", goal)
    assert settle(env, 1) is not None and env.step(np.zeros(4))[4]["is_success"]
    u.set_object_pose("object0", goal + [0.08, 0.0, 0.0])
    assert not env.step(np.zeros(4))[4]["is_success"]


def test_slippery_push_friction_and_closed_fingers():
    env = get_task("fetch-slippery-push").make()
    env.reset(seed=0)
    m = env.unwrapped.model
    np.testing.assert_allclose(m.geom_friction[:, 0], 0.25)
    demo = get_task("fetch-place-multigoal").make()
    demo.reset(seed=0)
    np.testing.assert_allclose(demo.unwrapped.model.geom_friction[:, 0], 1.0)
    obs = settle(env, 5, action=(0, 0, 0, 1.0))  # an "open" command is ignored: fingers stay closed
    np.testing.assert_allclose(obs["observation"][9:11], 0.0, atol=1e-6)
    # success is xy-only within 3 cm
    u = env.unwrapped
    g = obs["desired_goal"]
    assert u.goal_reached(g + [0.02, 0.0, 0.05], g) and not u.goal_reached(g + [0.035, 0.0, 0.0], g)


def test_table_cleanup_tray_geometry_and_success():
    env = get_task("fetch-table-cleanup").make()
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    m = u.model
    walls = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"tray:wall{s}") for s in ("x+", "x-", "y+", "y-")]
    assert all(w >= 0 for w in walls) and all(m.geom_contype[w] for w in walls)
    for w in walls:  # every wall is tilted (sloped), not vertical
        mat = u.data.geom_xmat[w].reshape(3, 3)
        assert 0.05 < np.degrees(np.arccos(mat[2, 2])) < 60
    goal = obs["desired_goal"]
    np.testing.assert_allclose(goal[:2], [1.4, 1.06])
    # inside the tray, resting on its base: success once settled
    u.set_object_pose("object0", goal + [0.03, -0.02, 0.002])
    assert settle(env, 10)["achieved_goal"] is not None
    assert env.step(np.zeros(4))[4]["is_success"]
    # on the rim (top of the +x wall): not inside
    tray = u.tray
    rim_x = tray.centre[0] + tray.base_half + tray.wall_height * np.sin(tray.slope)
    rim = np.array([rim_x, tray.centre[1], tray.base_top + tray.wall_height + 0.025])
    assert not u.goal_reached(rim, goal)
    u.set_object_pose("object0", rim)
    assert not env.step(np.zeros(4))[4]["is_success"]
    # beside the tray on the table: not inside
    beside = np.array([tray.centre[0] - 0.2, tray.centre[1], 0.425])
    assert not u.goal_reached(beside, goal)


def test_pyramid_stack_success_on_big_block_not_beside():
    env = get_task("fetch-pyramid-stack").make()
    obs, _ = env.reset(seed=1)
    u = env.unwrapped
    m = u.model
    big = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "big_block")
    assert abs(m.body_mass[big] - 10.0) < 1e-9
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "big_block")
    np.testing.assert_allclose(m.geom_size[g], [0.035] * 3)
    top = u.object_position("big_block") + [0, 0, 0.035 + 0.025]
    np.testing.assert_allclose(obs["desired_goal"], top, atol=1e-6)
    u.set_object_pose("object0", top + [0.005, 0.0, 0.001])
    settle(env, 10)
    assert env.step(np.zeros(4))[4]["is_success"]
    beside = u.object_position("big_block") + [0.1, 0.0, -0.01]
    u.set_object_pose("object0", beside)
    settle(env, 5)
    assert not env.step(np.zeros(4))[4]["is_success"]
    # skill state: stock 25 numbers plus the block's target (the big block's top)
    s = u.skill_state(obs)
    np.testing.assert_allclose(s[25:], obs["desired_goal"])


def test_hook_scene_and_success():
    env = get_task("fetch-hook").make()
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    m = u.model
    shaft = m.geom_size[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "hook:shaft")]
    head = m.geom_size[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "hook:head")]
    assert abs(2 * shaft[0] - 0.4) < 1e-9 and abs(2 * head[1] - 0.1) < 1e-9
    np.testing.assert_allclose(obs["observation"][25:28], u.object_position("hook"))
    assert obs["achieved_goal"][0] > 1.7  # the block starts out of reach, beyond the hook
    g = obs["desired_goal"]
    assert u.goal_reached(g + [0.03, 0.0, 0.0], g) and not u.goal_reached(g + [0.06, 0.0, 0.0], g)


def test_complex_hook_varies_object_and_bumps_across_seeds():
    env = get_task("fetch-complex-hook").make()
    variants = []
    for seed in range(6):
        obs, _ = env.reset(seed=seed)
        u = env.unwrapped
        m = u.model
        v = u.variant()
        obj = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "object0")
        geom_type = {"box": mujoco.mjtGeom.mjGEOM_BOX, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
                     "sphere": mujoco.mjtGeom.mjGEOM_SPHERE}[v["shape"]]
        assert m.geom_type[obj] == geom_type  # the compiled model really has that shape
        bumps = [g for g in range(m.ngeom) if m.geom(g).name.startswith("bump")]
        assert len(bumps) in (8, 9) and all(m.geom_contype[b] for b in bumps)
        assert abs(obs["achieved_goal"][0] - 1.8) <= 0.05 + 1e-6 and abs(obs["achieved_goal"][1] - 0.75) <= 0.05 + 1e-6
        np.testing.assert_allclose(obs["desired_goal"], [1.65, 0.75, 0.42])
        variants.append((v["shape"], tuple(np.round(m.geom_size[obj], 4)), len(bumps),
                         tuple(np.round(m.geom_pos[bumps[0]], 3))))
    assert len({v[0] for v in variants}) >= 2
    assert len({v[1] for v in variants}) == 6 and len({v[3] for v in variants}) == 6
    # same seed, same scene
    env.reset(seed=2)
    again = env.unwrapped.variant()
    env.reset(seed=2)
    assert env.unwrapped.variant()["shape"] == again["shape"]
    np.testing.assert_array_equal(env.unwrapped.variant()["bump_centres"], again["bump_centres"])


def test_unknown_task_is_one_line_with_close_matches(capsys):
    assert main(["bench", "env", "--task", "fetch-slipery-push"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown task 'fetch-slipery-push'" in err[0] and "fetch-slippery-push" in err[0]


def test_tasks_cli_json(capsys):
    import json

    assert main(["tasks", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {r["name"] for r in rows} >= set(SIX)
    row = next(r for r in rows if r["name"] == "fetch-table-cleanup")
    assert row["skills_from"] == "fetch-place-multigoal" and row["obs_dim"] == 25 and row["horizon"] == 50


def _resets(name, n=200):
    env = get_task(name).make().unwrapped
    grips, objs, goals = [], [], []
    for i in range(n):
        obs, _ = env.reset(seed=i)
        grips.append(obs["observation"][:3])
        objs.append(obs["observation"][3:6])
        goals.append(obs["desired_goal"])
    return np.array(grips), np.array(objs), np.array(goals)


@pytest.mark.parametrize("name", ["fetch-slippery-push", "fetch-push-control", "fetch-table-cleanup",
                                  "fetch-pyramid-stack"])
def test_downstream_resets_like_its_demonstrations_except_for_the_shift(name):
    """The gripper start and the block's start range are the demonstration task's (the released envs'):
    the named shift (friction, tray, big block) and the goal are the only differences."""
    grip_d, obj_d, _ = _resets("fetch-place-multigoal")
    grip, obj, goal = _resets(name)
    np.testing.assert_allclose(grip, grip_d, atol=1e-3)  # the same start (held fingers settle 0.05 mm apart)
    g = grip_d[0]
    for o in (obj, obj_d):
        # grip + U(-0.15, 0.15) - 0.05 per axis, on the table
        assert np.all(o[:, :2] >= g[:2] - 0.2 - 1e-6) and np.all(o[:, :2] <= g[:2] + 0.1 + 1e-6)
        assert np.all(np.linalg.norm(o[:, :2] - g[:2], axis=1) >= 0.1 - 1e-6)
    # same spread: means within what 200 uniform draws allow (sd of a mean ~0.006 m)
    np.testing.assert_allclose(obj[:, :2].mean(0), obj_d[:, :2].mean(0), atol=0.03)
    np.testing.assert_allclose(obj[:, :2].std(0), obj_d[:, :2].std(0), atol=0.02)
    if name in ("fetch-slippery-push", "fetch-push-control"):
        np.testing.assert_allclose(goal, np.tile([1.316193226, 0.7074910037, 0.4245288], (len(goal), 1)))


def test_slippery_push_starts_the_gripper_where_the_demonstrations_do():
    grip_d, _, _ = _resets("fetch-place-multigoal", 3)
    grip, _, _ = _resets("fetch-slippery-push", 3)
    assert abs(grip[0, 2] - 0.535) < 0.002 and np.allclose(grip, grip_d, atol=1e-3)


def test_demonstration_goals_follow_the_released_sampling():
    grip, obj, goal = _resets("fetch-place-multigoal", 300)
    d = goal[:, :2] - grip[0, :2]
    assert np.all(np.abs(d[:, 0]) <= 0.15 + 1e-9) and np.all(np.abs(d[:, 1]) <= 0.5 + 1e-9)
    assert np.abs(d[:, 1]).max() > 0.3  # the extra +-0.35 in y is there
    assert np.all(np.linalg.norm(obj[:, :2] - goal[:, :2], axis=1) >= 0.05 - 1e-9)


def test_stage_profile_splits_the_mujoco_step():
    from reskill_bench.bench.env_speed import stage_profile

    env = get_task("fetch-complex-hook").make()  # switches compiled models at reset: read data each step
    env.reset(seed=0)
    p = stage_profile(env, 120, np.random.default_rng(0))
    assert p["mj_step ms"] > 0
    assert 0 < p["collision ms"] < p["mj_step ms"] and 0 < p["constraint solver ms"] < p["mj_step ms"]
    assert p["contacts"] > 0 and p["constraint rows"] >= p["contacts"]  # each contact has >= 1 row
    import mujoco
    assert mujoco.get_mjcb_time() is None  # the timer callback is put back

    class NoMuJoCo:
        unwrapped = object()

    with pytest.raises(TypeError, match="no MuJoCo model"):
        stage_profile(NoMuJoCo(), 5, np.random.default_rng(0))


def test_bench_env_takes_several_tasks(capsys):
    assert main(["bench", "env", "--task", "fetch-push-stock", "--task", "fetch-hook", "--steps", "30",
                 "--rounds", "1", "--stages"]) == 0
    out = capsys.readouterr().out
    assert "fetch-hook" in out and "fetch-push-stock" in out and "constraint rows" not in out and "solver" in out
