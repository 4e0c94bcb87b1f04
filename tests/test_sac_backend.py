"""The SAC backend setting: ``sb3`` (default, absent from a trial's hash) or ``sbx`` (SBX's JAX SAC, an optional
extra). Without SBX, ``backend=sbx`` is one line naming the install; with it, each SAC-based method trains,
checkpoints and resumes on SBX, HER is SB3's own buffer with the method's strategy and k, and bc-finetune's
SBX actor starts as the cloned policy."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import torch
from test_baselines_flat import HER_FAST, TINY, interrupted_then_resumed, metric_steps, roundtrip

from reskill_bench.errors import UserError
from reskill_bench.methods import get_method
from reskill_bench.runner import TrialConfig, resolve_artifacts, resolve_config
from reskill_bench.store import ArtifactStore
from reskill_bench.tasks import get_task

HAVE_SBX = importlib.util.find_spec("sbx") is not None
needs_sbx = pytest.mark.skipif(not HAVE_SBX, reason='SBX not installed (pip install -e ".[sbx]")')


def _trial(method: str, settings: dict) -> TrialConfig:
    return TrialConfig(task="fetch-slippery-push", method=method, env_steps=100, eval_every=100,
                       eval_episodes=1, settings=settings)


@pytest.mark.parametrize("method", ["sac", "sac-her", "parrot"])
def test_default_backend_is_not_part_of_the_hash(method):
    *_, default = resolve_config(_trial(method, {}))
    *_, explicit = resolve_config(_trial(method, {"backend": "sb3"}))
    assert "backend" not in default["method_config"]
    assert explicit["method_config"] == default["method_config"]  # (the hash also holds the settings given)
    if HAVE_SBX:
        *_, sbx = resolve_config(_trial(method, {"backend": "sbx"}))
        assert sbx["method_config"]["backend"] == "sbx" and sbx["hash"] != default["hash"]


def test_bc_finetune_backend_is_the_sac_learners():
    *_, default = resolve_config(_trial("bc-finetune", {}))
    assert "backend" not in default["method_config"]["rl_config"]
    with pytest.raises(UserError, match="backend"):
        resolve_config(_trial("bc-finetune", {"sac.backend": "tf"}))


def test_unknown_backend_is_one_line():
    with pytest.raises(UserError) as e:
        resolve_config(_trial("sac", {"backend": "sbx3"}))
    assert "\n" not in str(e.value) and "sb3" in str(e.value)


def test_sbx_without_the_extra_says_what_to_install(monkeypatch):
    """A config naming sbx resolves (its hash needs no SBX); building the learner says what to install."""
    from reskill_bench.baselines import sac_backend

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "sbx" else real(name, *a))
    task, method = get_task("fetch-reach-stock"), get_method("sac-her")
    *_, resolved = resolve_config(_trial("sac-her", {"backend": "sbx"}))
    assert resolved["method_config"]["backend"] == "sbx"
    with pytest.raises(UserError) as e:
        method.build_agent(task, method.make_config({**HER_FAST, "backend": "sbx"}), 0, {}, task.make)
    assert "\n" not in str(e.value) and 'pip install -e ".[sbx]"' in str(e.value)
    assert sac_backend.is_sbx(object()) is False


# -- with SBX --------------------------------------------------------------------------------------
@needs_sbx
def test_sbx_her_is_sb3s_buffer_with_the_methods_relabelling():
    """HER under SBX is SB3's HerReplayBuffer itself: same 'future' strategy, k = 4, so 80 % of a batch is
    relabelled, with rewards recomputed by the task's compute_reward; SBX's update reads the dict in the
    order its policy flattens observations when it acts."""
    from stable_baselines3 import HerReplayBuffer
    from stable_baselines3.her.goal_selection_strategy import GoalSelectionStrategy

    task, method = get_task("fetch-reach-stock"), get_method("sac-her")
    cfg = method.make_config({**HER_FAST, "backend": "sbx"})
    agent = method.build_agent(task, cfg, 0, {}, task.make)
    buf = agent.model.replay_buffer
    assert type(buf) is HerReplayBuffer
    assert buf.n_sampled_goal == 4 and buf.goal_selection_strategy == GoalSelectionStrategy.FUTURE
    assert buf.her_ratio == pytest.approx(0.8)
    agent.learn(150)  # three finished episodes
    batch = buf.sample(2000)
    stored = buf.next_observations["desired_goal"][: buf.pos, 0]
    relabelled = ~np.isin(batch.observations["desired_goal"].numpy()[:, 0], stored)
    assert 0.7 < relabelled.mean() < 0.9
    achieved, desired = (batch.next_observations[k].numpy() for k in ("achieved_goal", "desired_goal"))
    expect = task.make().unwrapped.compute_reward(achieved, desired, {})
    np.testing.assert_allclose(batch.rewards.numpy()[:, 0], expect)
    obs = task.make().reset(seed=1)[0]
    obs = {k: obs[k] for k in ("observation", "achieved_goal", "desired_goal")}
    flat, _ = agent.model.policy.prepare_obs(obs)
    keys = list(agent.model.observation_space.keys())  # the order SBX's train() concatenates
    np.testing.assert_allclose(flat[0], np.concatenate([obs[k] for k in keys]))


@needs_sbx
def test_sbx_sac_her_checkpoint_round_trip():
    task, method = get_task("fetch-reach-stock"), get_method("sac-her")
    cfg = method.make_config({**HER_FAST, "backend": "sbx"})
    a = method.build_agent(task, cfg, 0, {}, task.make)
    a.learn(160)
    state = roundtrip(a.state_dict())
    assert all(isinstance(v, torch.Tensor) for part in state["sbx"].values() for v in part.values())
    b = method.build_agent(task, cfg, 1, {}, task.make)
    b.load_state_dict(state)
    obs = task.make().reset(seed=3)[0]
    np.testing.assert_allclose(b.act(obs), a.act(obs), atol=1e-6)
    assert b.env_steps == 160 and b.model.replay_buffer.pos == 160
    b.learn(60)
    assert b.env_steps == 220
    sb3 = method.build_agent(task, method.make_config(HER_FAST), 0, {}, task.make)
    with pytest.raises(ValueError, match="sbx SAC backend"):
        sb3.load_state_dict(state)


@needs_sbx
@pytest.mark.parametrize("method,settings", [
    ("sac", {**HER_FAST, "backend": "sbx"}),
    ("sac-her", {**HER_FAST, "backend": "sbx"}),
    ("parrot", {"learning_starts": 100, "batch_size": 32, "net_arch": [32, 32], "flow_hidden": [64, 64],
                "backend": "sbx"}),
    ("bc-finetune", {"rl": "sac", "net_arch": [32, 32], "sac.learning_starts": 100, "sac.batch_size": 64,
                     "sac.buffer_size": 5000, "sac.backend": "sbx"}),
])
def test_sbx_trial_runs_checkpoints_and_resumes(tmp_path, capsys, method, settings):
    t = TrialConfig(task="fetch-slippery-push", method=method, env_steps=300, eval_every=100, eval_episodes=2,
                    settings=settings, artifacts=TINY)
    interrupted_then_resumed(t, tmp_path / "run", ArtifactStore(tmp_path / "store"), capsys)
    assert metric_steps(tmp_path / "run" / "metrics.csv") == [0, 100, 200, 300]


@needs_sbx
def test_sbx_fine_tuned_actor_starts_as_the_bc_policy(tmp_path):
    from reskill_bench.baselines.bc_finetune import load_bc_policy

    task, method = get_task("fetch-slippery-push"), get_method("bc-finetune")
    cfg = method.make_config({"rl": "sac", "net_arch": [32, 32], "sac.backend": "sbx"})
    arts = resolve_artifacts(method.artifacts(task, cfg, TINY), ArtifactStore(tmp_path / "store"))
    agent = method.build_agent(task, cfg, 0, arts, task.make)
    bc = load_bc_policy(arts["bc_policy"])
    env = task.make()
    obs = env.reset(seed=5)[0]
    s = torch.as_tensor(env.unwrapped.skill_state(obs), dtype=torch.float32)
    np.testing.assert_allclose(agent.act(obs), np.clip(bc(s[None])[0].detach().numpy(), -1, 1), atol=1e-5)
