"""PARROT: the chain through the runner, the flow's invertibility and training, the bounded wrapped action
space, and checkpoint/resume of the SAC agent."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest
import torch

from reskill_bench.baselines.parrot import ParrotActions, ParrotFlowConfig, load_flow, pairs, train_flow, u_to_noise
from reskill_bench.methods import ArtifactSettings, get_method
from reskill_bench.runner import TrialConfig, run_trial
from reskill_bench.store import ArtifactStore
from reskill_bench.tasks import get_task

TINY = ArtifactSettings(dataset_episodes=24, dataset_workers=1, skill_epochs=1)
TASK = "fetch-slippery-push"
FAST = {"learning_starts": 100, "batch_size": 32, "net_arch": [32, 32], "flow_hidden": [64, 64]}


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    """One tiny PARROT trial through the runner; its store holds the dataset and the flow."""
    root = tmp_path_factory.mktemp("parrot")
    store = ArtifactStore(root / "store")
    summary = run_trial(TrialConfig(task=TASK, method="parrot", env_steps=300, eval_every=150, eval_episodes=2,
                                    artifacts=TINY, settings=FAST), root / "run", store=store, progress=False)
    return root, store, summary


def test_trial_runs_through_the_store(trial):
    root, store, summary = trial
    assert summary["status"] == "complete" and summary["env_steps"] == 300
    assert len(store.list("parrot-flow")) == 1 and len(store.list("dataset")) == 1
    with open(root / "run" / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["env_steps"]) for r in rows] == [0, 150, 300]
    assert float(rows[-1]["n_updates"]) > 0


def test_flow_is_invertible(trial):
    flow = load_flow(trial[2]["artifacts"]["parrot_flow"])
    g = torch.Generator().manual_seed(0)
    s = torch.randn(256, flow.state_dim, generator=g) * flow.state_std + flow.state_mean
    z = torch.randn(256, flow.action_dim, generator=g)
    a = flow.action(z, s)
    assert a.abs().max() < 1.0
    assert torch.allclose(flow.noise(a, s), z, atol=1e-3)
    a2 = torch.rand(256, flow.action_dim, generator=g) * 1.8 - 0.9
    assert torch.allclose(flow.action(flow.noise(a2, s), s), a2, atol=1e-4)


def test_wrapped_action_space_is_bounded(trial):
    flow = load_flow(trial[2]["artifacts"]["parrot_flow"])
    env = ParrotActions(get_task(TASK).make(), flow)
    space = env.action_space
    assert np.all(space.low == -1.0) and np.all(space.high == 1.0) and space.shape == (flow.action_dim,)
    edge = u_to_noise(torch.tensor([-1.0, 1.0, -5.0, 5.0]))
    assert torch.allclose(edge, torch.tensor([-1, 1, -1, 1]) * 1.6448536, atol=1e-5)  # Phi^-1(0.95)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    rng = np.random.default_rng(0)
    for u in [np.full(4, -1.0), np.full(4, 1.0), *rng.uniform(-1, 1, (20, 4))]:
        a = env.prior_action(u.astype(np.float32), env._obs)
        assert np.all(np.abs(a) <= 1.0)
        obs, *_ = env.step(u.astype(np.float32))


def test_log_likelihood_rises_with_training(trial):
    dataset = trial[2]["artifacts"]["dataset"]
    cfg = ParrotFlowConfig(hidden=(64, 64), epochs=3)
    train, val = pairs(dataset, cfg)
    flow, rows = train_flow(train, val, cfg)
    assert [r["epoch"] for r in rows] == [0, 1, 2, 3]
    assert rows[-1]["train_nll"] < rows[0]["train_nll"] - 1.0
    assert rows[-1]["val_nll"] < rows[0]["val_nll"]
    s, a = train
    assert torch.isfinite(flow.log_prob(a, s)).all()  # actions at the bounds (the gripper's +-1) included


def _agent(trial):
    task = get_task(TASK)
    method = get_method("parrot")
    config = method.make_config(FAST)
    return method.build_agent(task, config, 5, {"parrot_flow": trial[2]["artifacts"]["parrot_flow"]}, task.make)


def _policy(agent) -> torch.Tensor:
    return torch.cat([p.detach().flatten() for p in agent.model.policy.parameters()])


def test_checkpoint_resumes_nets_buffer_and_counters(trial):
    first = _agent(trial)
    first.learn(250)
    buf = io.BytesIO()
    torch.save(first.state_dict(), buf)
    buf.seek(0)
    resumed = _agent(trial)
    assert not torch.equal(_policy(resumed), _policy(first))  # the check below can fail
    resumed.load_state_dict(torch.load(buf, weights_only=True))
    assert torch.equal(_policy(resumed), _policy(first))
    assert resumed.env_steps == 250 and resumed.model._n_updates == first.model._n_updates > 0
    rb, fb = resumed.model.replay_buffer, first.model.replay_buffer
    assert rb.pos == fb.pos == 250 and np.array_equal(rb.actions[:250], fb.actions[:250])
    assert math.isclose(float(resumed.model.log_ent_coef.detach()), float(first.model.log_ent_coef.detach()))
    resumed.learn(100)
    assert resumed.env_steps == 350 and resumed.model._n_updates > first.model._n_updates
