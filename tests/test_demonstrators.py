"""Scripted demonstrators: success rates on the demonstration tasks, noise properties, reuse downstream."""

from __future__ import annotations

import numpy as np
import pytest

from reskill_bench.data.collect import episode_rng, run_episode
from reskill_bench.errors import UserError
from reskill_bench.tasks import get_task
from reskill_bench.tasks.demonstrators import (
    DEFAULT_NOISE, Demonstrator, SmoothNoise, get_demonstrator, list_demonstrators,
)

EPISODES = 50


def success_rate(task: str, name: str, noise: float, episodes: int = EPISODES, seed: int = 123) -> float:
    env = get_task(task).make()
    wins = 0
    for i in range(episodes):
        env_seed, rng = episode_rng(seed, i)
        ep = run_episode(env, get_demonstrator(name, noise=noise), env_seed, rng)
        wins += ep.succeeded
    env.close()
    return wins / episodes


@pytest.mark.parametrize("task,name,target", [
    ("fetch-place-multigoal", "push", 0.85),
    ("fetch-place-multigoal", "pick-and-place", 0.85),
    ("fetch-hook", "hook", 0.70),
])
def test_success_rate_with_noise(task, name, target):
    rate = success_rate(task, name, DEFAULT_NOISE)
    assert rate >= target, f"{name} on {task}: {rate:.0%} < {target:.0%} over {EPISODES} noisy episodes"


def test_noise_free_pick_and_place_is_reliable():
    assert success_rate("fetch-place-multigoal", "pick-and-place", 0.0, episodes=20) >= 0.9


def test_registry():
    assert set(list_demonstrators()) >= {"push", "pick-and-place", "hook"}
    for name in list_demonstrators():
        assert isinstance(get_demonstrator(name), Demonstrator)
    with pytest.raises(UserError, match="did you mean 'push'"):
        get_demonstrator("pusj")
    # Every task's demonstrators resolve.
    for task in ("fetch-place-multigoal", "fetch-hook", "fetch-slippery-push", "fetch-complex-hook"):
        for name in get_task(task).demonstrators:
            get_demonstrator(name)


def test_smooth_noise_is_bounded_correlated_and_seeded():
    noise = SmoothNoise(0.5)
    noise.reset(np.random.default_rng(0))
    path = np.array([noise() for _ in range(200)])
    assert path.shape == (200, 3)
    assert np.abs(path).max() <= 0.5 + 1e-12
    assert path.std() > 0.05  # not degenerate
    # Temporally smooth: step-to-step changes are far smaller than white noise's of the same spread.
    steps = np.abs(np.diff(path, axis=0)).mean()
    assert steps < 0.25 * path.std(), (steps, path.std())
    lag1 = np.corrcoef(path[:-1, 0], path[1:, 0])[0, 1]
    assert lag1 > 0.9
    again = SmoothNoise(0.5)
    again.reset(np.random.default_rng(0))
    assert np.array_equal(path, np.array([again() for _ in range(200)]))
    off = SmoothNoise(0.0)
    off.reset(np.random.default_rng(0))
    assert not np.any([off() for _ in range(10)])


def test_noise_changes_the_path_not_the_start():
    env = get_task("fetch-place-multigoal").make()
    a = run_episode(env, get_demonstrator("push", noise=0.0), 7, np.random.default_rng(0))
    b = run_episode(env, get_demonstrator("push", noise=0.5), 7, np.random.default_rng(0))
    assert np.array_equal(a.observation[0], b.observation[0])
    n = min(len(a), len(b))
    assert not np.allclose(a.actions[:n, :3], b.actions[:n, :3])
    np.testing.assert_array_equal(a.actions[:, 3], np.clip(a.actions[:, 3], -1, 1))


@pytest.mark.parametrize("task", ["fetch-slippery-push", "fetch-table-cleanup", "fetch-pyramid-stack",
                                  "fetch-complex-hook"])
def test_runs_unchanged_on_downstream_tasks(task):
    """The evaluation-only `scripted` baseline runs the task's demonstrator as is."""
    spec = get_task(task)
    env = spec.make()
    env_seed, rng = episode_rng(0, 0)
    ep = run_episode(env, get_demonstrator(spec.demonstrators[0], noise=0.0), env_seed, rng)
    assert 1 <= len(ep) <= spec.horizon
    assert np.all(np.abs(ep.actions) <= 1.0)
    assert ep.terminations[-1] or ep.truncations[-1]


def test_hook_needs_the_hook_observation():
    env = get_task("fetch-place-multigoal").make()
    obs, _ = env.reset(seed=0)
    demo = get_demonstrator("hook")
    demo.reset(np.random.default_rng(0))
    with pytest.raises(ValueError, match="40-d hook observation"):
        demo.act(obs)


def test_a_changed_controller_re_keys_only_its_own_datasets_and_scripted_trials():
    """The hook controller's version 4 changes the hook task's dataset key and scripted trial identity; the
    block tasks' (whose controllers are unchanged) stay what their committed runs were recorded under."""
    from reskill_bench.data.collect import dataset_params
    from reskill_bench.runner import TrialConfig, resolve_config

    assert dataset_params("fetch-hook", 10, 0)["demonstrator_version"] == 4
    assert dataset_params("fetch-place-multigoal", 10, 0)["demonstrator_version"] == 3

    def method_config(task):
        *_, r = resolve_config(TrialConfig(task=task, method="scripted", env_steps=100, eval_every=100,
                                           eval_episodes=1))
        return r["method_config"]

    assert method_config("fetch-complex-hook")["controller_version"] == 4
    assert "controller_version" not in method_config("fetch-slippery-push")
    with pytest.raises(UserError, match="controller_version"):
        resolve_config(TrialConfig(task="fetch-hook", method="scripted", env_steps=100, eval_every=100,
                                   eval_episodes=1, settings={"controller_version": 9}))
