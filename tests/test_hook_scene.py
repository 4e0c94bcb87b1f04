"""Complex Hook's per-episode scenes without recompiling: the same scenes and physics as the implementation
that recompiled the model at every reset.

tests/data/hook_scenes.json was written by tests/data/make_hook_scenes.py running that implementation
(commit 931cfcf): for seeds 0-14 (every shape with 8 and with 9 bumps) the object and bumps, the observation
after ``reset(seed)`` and after 20 seeded random actions, and 20 noise-free hook demonstrator episodes.
Here the scene parameters must match exactly. The observations matched bit for bit on the machine that
wrote the fixture; they are held to 1e-9 so that another CPU's rounding cannot fail the test, while any
real difference in the physics (a wrong inertia, a missed contact) shows after 20 steps by far more.
"""

from __future__ import annotations

import ast
import ctypes.util
import json
import os
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from reskill_bench.data.collect import episode_rng, run_episode
from reskill_bench.tasks import get_task
from reskill_bench.tasks.fetch import scene
from reskill_bench.tasks.fetch.demonstrators import GRIP, HOOK_POS, HookDemonstrator

FIXTURE = os.path.join(os.path.dirname(__file__), "data", "hook_scenes.json")
OBS_ATOL = 1e-9


@pytest.fixture(scope="module")
def recorded() -> dict:
    with open(FIXTURE) as f:
        return json.load(f)


@pytest.fixture()
def env():
    env = get_task("fetch-complex-hook").make()
    yield env
    env.close()


def check_scene(env, rec: dict) -> None:
    """The episode's sampled variant and the model's arrays are the recorded ones, exactly."""
    v = env.unwrapped.variant()
    assert v["shape"] == rec["shape"]
    assert v["size"].tolist() == rec["size"] and v["mass"] == rec["mass"] and v["friction"] == rec["friction"]
    assert v["bump_centres"].tolist() == rec["bump_centres"] and v["bump_halves"].tolist() == rec["bump_halves"]
    m = env.unwrapped.model
    geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "object0")
    body = m.geom_bodyid[geom]
    bumps = [g for g in range(m.ngeom) if m.geom(g).name.startswith("bump")]
    got = {
        "geom_type": int(m.geom_type[geom]), "geom_size": m.geom_size[geom].tolist(),
        "geom_friction": m.geom_friction[geom].tolist(), "body_mass": float(m.body_mass[body]),
        "body_inertia": m.body_inertia[body].tolist(), "body_ipos": m.body_ipos[body].tolist(),
        "body_iquat": m.body_iquat[body].tolist(),
        "bump_pos": m.geom_pos[bumps].tolist(), "bump_size": m.geom_size[bumps].tolist(),
    }
    assert got == rec["model"], f"seed {rec['seed']}"


def check_obs(obs: dict, rec: dict, what: str) -> None:
    for key in ("observation", "achieved_goal", "desired_goal"):
        np.testing.assert_allclose(obs[key], rec[key], rtol=0, atol=OBS_ATOL, err_msg=f"{what}: {key}")


def test_scenes_and_short_rollouts_match_the_recompiling_implementation(env, recorded):
    scenes = recorded["scenes"]
    assert {(s["shape"], len(s["bump_centres"])) for s in scenes} == {
        (shape, n) for shape in ("box", "cylinder", "sphere") for n in (8, 9)}
    # In order, then in reverse: a model reused after other episodes must not remember them.
    for rec in scenes + scenes[::-1]:
        seed = rec["seed"]
        obs, _ = env.reset(seed=seed)
        check_scene(env, rec)
        check_obs(obs, rec["reset_obs"], f"seed {seed} after reset")
        for a in np.random.default_rng(seed).uniform(-1.0, 1.0, size=(recorded["random_steps"], 4)):
            obs, *_ = env.step(a)
        check_obs(obs, rec["stepped_obs"], f"seed {seed} after {recorded['random_steps']} steps")


def test_resets_compile_at_most_one_model_per_bump_count(env):
    u = env.unwrapped
    compiles = []
    build = u.build_spec
    u.build_spec = lambda: compiles.append(1) or build()
    for seed in range(30):
        env.reset(seed=seed)
    assert len(compiles) <= 1  # the model built in the constructor serves one bump count
    assert sorted(u._compiled) == [8, 9]


def model_arrays(m: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Every array of a model, and its option and statistic fields."""
    out = {k: getattr(m, k) for k in dir(m) if not k.startswith("_") and isinstance(getattr(m, k), np.ndarray)}
    for group in ("opt", "stat"):
        obj = getattr(m, group)
        for k in dir(obj):
            value = getattr(obj, k)
            if not k.startswith("_") and isinstance(value, (float, int, np.ndarray)):
                out[f"{group}.{k}"] = np.asarray(value)
    return out


def test_edited_model_equals_a_fresh_compile_of_the_episode(env):
    """After the env's model served other episodes, each reset leaves it equal, array for array, to
    compiling the episode's scene from scratch (as every reset used to)."""
    u = env.unwrapped
    served = set()
    checked = 0
    # seeds 2, 11, 12 (8 bumps: sphere, box, cylinder) and 1, 7, 14 (9 bumps: cylinder, sphere, box)
    for seed in (0, 3, 1, 2, 7, 11, 12, 14):
        env.reset(seed=seed)
        reused = id(u.model) in served
        served.add(id(u.model))
        if reused:
            fresh, _ = u.compile_variant(u.variant())
            got, want = model_arrays(u.model), model_arrays(fresh)
            assert got.keys() == want.keys()
            differ = [k for k in want if not np.array_equal(got[k], want[k])]
            assert not differ, f"seed {seed}: {differ}"
            checked += 1
        for a in np.random.default_rng(seed).uniform(-1.0, 1.0, size=(5, 4)):  # leave a used state behind
            env.step(a)
    assert checked >= 5


class HookAsRecorded(HookDemonstrator):
    """The hook demonstrator as the fixture recorded it (before its version 4): its sweep drove the gripper to
    put the hook, through its current pose in the hand, at rest height; version 4 holds the grasp height."""

    def _control(self, o, goal):
        before = self._phase
        xyz, grip, gain = super()._control(o, goal)
        if before == self._phase == "sweep":  # the sweep branch ran (a lost hook leaves it for approach)
            hook_z_in_hand = o[HOOK_POS][2] - o[GRIP][2]
            xyz[2] = np.clip(self.gain * (self._hook_rest_z - hook_z_in_hand - o[GRIP][2]), -0.5, 0.5)
        return xyz, grip, gain


def test_hook_demonstrator_episodes_match(env, recorded):
    """The closed loop over 100 steps (grasp, lift, sweep) sees the same physics; run with the controller the
    fixture was recorded with."""
    demos = recorded["demonstrator"]
    assert 0 < sum(d["success"] for d in demos) < len(demos)  # both outcomes occur: a real check
    for d in demos:
        env_seed, rng = episode_rng(0, d["index"])
        assert env_seed == d["env_seed"]
        ep = run_episode(env, HookAsRecorded(noise=0.0), env_seed, rng)
        assert (len(ep), bool(ep.success[-1]), bool(ep.success.any())) == (
            d["steps"], d["success"], d["ever_success"]), f"episode {d['index']}"
        np.testing.assert_allclose(ep.achieved_goal[-1], d["final_achieved"], rtol=0, atol=1e-6)


def test_set_bumps_refuses_a_model_with_another_bump_count(env):
    env.reset(seed=0)  # 9 bumps
    v = env.unwrapped.variant()
    with pytest.raises(ValueError, match="more than 8 bumps"):
        scene.set_bumps(env.unwrapped.model, v["bump_centres"][:8], v["bump_halves"][:8])


def test_bvh_rebuild_matches_the_compiler_for_moved_geoms():
    """Writing the bumps in another order changes which geom sits in which leaf of the table's
    bounding-volume hierarchy; the rebuild makes the same tree as the compiler."""
    env = get_task("fetch-complex-hook").make()
    u = env.unwrapped
    v = u.sample_variant(np.random.default_rng(5))
    rev = dict(v, bump_centres=v["bump_centres"][::-1].copy(), bump_halves=v["bump_halves"][::-1].copy())
    model, _ = u.compile_variant(v)
    want, _ = u.compile_variant(rev)
    assert not np.array_equal(model.bvh_nodeid, want.bvh_nodeid)  # the trees differ: a real check
    scene.set_bumps(model, rev["bump_centres"], rev["bump_halves"])
    for name in ("bvh_aabb", "bvh_nodeid", "bvh_child", "bvh_depth", "geom_pos", "geom_aabb", "geom_rbound"):
        np.testing.assert_array_equal(getattr(model, name), getattr(want, name), err_msg=name)
    env.close()


_RENDER = """
import reskill_bench
from reskill_bench.tasks import get_task
env = get_task("fetch-complex-hook").make(render_mode="rgb_array", width=64, height=64)
means = []
for seed in (0, 2, 1):  # 9, 8, 9 bumps: the second and third resets switch models
    env.reset(seed=seed)
    means.append(float(env.render().mean()))
print(means)
"""


@pytest.mark.skipif(ctypes.util.find_library("OSMesa") is None, reason="OSMesa (libosmesa6) is not installed")
def test_renders_after_a_reset_switches_models():
    """The renderer follows the model to the next episode's (closed viewers used to render black)."""
    r = subprocess.run([sys.executable, "-c", _RENDER], env={**os.environ, "MUJOCO_GL": "osmesa"},
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    means = ast.literal_eval(r.stdout.strip().splitlines()[-1])
    assert min(means) > 0.5 * max(means) > 0, means
