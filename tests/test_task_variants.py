"""Shift axes and task variants (``BASE@PARAM=VALUE``): names, validation, the physics they set, and their
place in a sweep spec and a trial's identity."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import yaml

import reskill_bench  # noqa: F401  (registers the suites)
from reskill_bench.cli import main
from reskill_bench.errors import UserError
from reskill_bench.runner import TrialConfig, resolve_config
from reskill_bench.sweep.spec import expand, load_spec
from reskill_bench.tasks import get_task, list_tasks, split_variant, variant_name

SLIPPERY = "fetch-slippery-push@sliding_friction=0.1"


def test_variant_name_is_canonical_and_sets_the_constructor_argument():
    t = get_task("fetch-slippery-push@sliding_friction=0.10")
    assert t.name == SLIPPERY and t.variant_of == "fetch-slippery-push"
    assert t.shift_values == {"sliding_friction": 0.1} and t.kwargs["sliding_friction"] == 0.1
    assert get_task("fetch-slippery-push@sliding_friction=1").name == "fetch-slippery-push@sliding_friction=1.0"
    assert variant_name("a", {"y": 2, "x": 0.5}) == "a@x=0.5@y=2.0"
    assert split_variant("a@x=0.5@y=2") == ("a", {"x": "0.5", "y": "2"})
    assert split_variant("plain") == ("plain", {})
    # a variant is built on demand: the registry's own list is unchanged
    assert SLIPPERY not in [x.name for x in list_tasks()]
    base = get_task("fetch-slippery-push")
    assert (t.gym_id, t.horizon, t.obs_dim, t.skills_from) == (base.gym_id, base.horizon, base.obs_dim,
                                                               base.skills_from)


def test_slippery_push_variant_has_its_friction_and_the_base_keeps_its_own():
    env = get_task("fetch-slippery-push@sliding_friction=0.05").make()
    env.reset(seed=0)
    np.testing.assert_allclose(env.unwrapped.model.geom_friction[:, 0], 0.05)
    env = get_task("fetch-slippery-push").make()
    env.reset(seed=0)
    np.testing.assert_allclose(env.unwrapped.model.geom_friction[:, 0], 0.25)


def test_pyramid_stack_variant_grows_the_big_block_and_its_goal():
    env = get_task("fetch-pyramid-stack@big_half=0.08").make()
    obs, _ = env.reset(seed=1)
    u = env.unwrapped
    g = mujoco.mj_name2id(u.model, mujoco.mjtObj.mjOBJ_GEOM, "big_block")
    np.testing.assert_allclose(u.model.geom_size[g], [0.08] * 3)
    top = u.object_position("big_block") + [0, 0, 0.08 + 0.025]
    np.testing.assert_allclose(obs["desired_goal"], top, atol=1e-6)


def test_metaworld_slippery_push_variant_scales_friction():
    stock = get_task("metaworld-push").make()
    stock.reset(seed=0)
    env = get_task("metaworld-slippery-push@friction_scale=0.1").make()
    env.reset(seed=0)
    np.testing.assert_allclose(env.unwrapped.model.geom_friction[:, 0],
                               0.1 * stock.unwrapped.model.geom_friction[:, 0])


@pytest.mark.parametrize("name, message", [
    ("fetch-slippery-push@slidingfriction=0.1", "unknown shift axis of task fetch-slippery-push 'slidingfriction'; "
                                                "did you mean 'sliding_friction'"),
    ("fetch-slippery-push@sliding_friction=abc", "sliding_friction must be a number in [0.01, 2.0], got 'abc'"),
    ("fetch-slippery-push@sliding_friction=nan", "must be a number in [0.01, 2.0], got 'nan'"),
    ("fetch-slippery-push@sliding_friction=5", "must be a number in [0.01, 2.0], got '5'"),
    ("fetch-slippery-push@sliding_friction", "'sliding_friction' is not PARAM=VALUE"),
    ("fetch-slippery-push@sliding_friction=0.1@sliding_friction=0.2", "sets sliding_friction twice"),
    ("fetch-table-cleanup@wall=0.1", "fetch-table-cleanup has no shift axes to set"),
    ("fetch-slipery-push@sliding_friction=0.1", "unknown task 'fetch-slipery-push'; did you mean"),
])
def test_bad_variant_is_one_clear_line(name, message):
    with pytest.raises(UserError) as exc:
        get_task(name)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_variant_is_part_of_the_trial_identity():
    def trial_hash(task):
        return resolve_config(TrialConfig(task=task, method="reskill-no-residual", seed=0))[3]["hash"]

    a, b = trial_hash("fetch-slippery-push@sliding_friction=0.1"), trial_hash("fetch-slippery-push@sliding_friction=0.10")
    assert a == b  # the same level written two ways is the same trial
    assert len({a, trial_hash("fetch-slippery-push@sliding_friction=0.15"), trial_hash("fetch-slippery-push")}) == 3


def _spec(path, tasks):
    path.write_text(yaml.safe_dump({
        "name": "s", "tasks": tasks, "methods": {"reskill-no-residual": {}}, "seeds": 1,
        "budget": {"env_steps": 1000, "eval_every": 500, "eval_episodes": 1}}))
    return path


def test_spec_names_levels_canonically(tmp_path):
    spec, _ = load_spec(_spec(tmp_path / "s.yaml", ["fetch-slippery-push@sliding_friction=0.20",
                                                    "fetch-slippery-push@sliding_friction=0.1"]))
    trials = expand(spec)
    assert [t.task for t in trials] == ["fetch-slippery-push@sliding_friction=0.2", SLIPPERY]
    assert str(trials[0].run_path) == "runs/fetch-slippery-push@sliding_friction=0.2/reskill-no-residual/seed-0"


@pytest.mark.parametrize("tasks, message", [
    (["fetch-slippery-push@sliding_friction=0.1", "fetch-slippery-push@sliding_friction=0.10"],
     "tasks[1]: 'fetch-slippery-push@sliding_friction=0.10' is the same task as tasks[0]"),
    (["fetch-slippery-push@sliding_friction=-1"], "tasks[0]: task 'fetch-slippery-push@sliding_friction=-1': "
                                                  "sliding_friction must be a number"),
    (["fetch-slippery-push@mass=2"], "tasks[0]: unknown shift axis of task fetch-slippery-push 'mass'"),
])
def test_bad_level_in_a_spec_is_one_line_and_writes_nothing(tmp_path, capsys, tasks, message):
    out = tmp_path / "results"
    assert main(["sweep", str(_spec(tmp_path / "s.yaml", tasks)), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()


def test_shipped_shift_specs_expand_to_their_levels():
    spec, _ = load_spec("shift-fetch")
    tasks = list(dict.fromkeys(t.task for t in expand(spec)))
    axes = {split_variant(t)[0] for t in tasks}
    assert axes == {"fetch-slippery-push", "fetch-pyramid-stack"} and len(tasks) >= 10
    assert all(get_task(t).variant_of in axes for t in tasks)


def test_shipped_metaworld_shift_spec_is_one_axis():
    spec, _ = load_spec("shift-metaworld")
    tasks = list(dict.fromkeys(t.task for t in expand(spec)))
    assert {get_task(t).variant_of for t in tasks} == {"metaworld-slippery-push"} and len(tasks) >= 5
