"""One contract for every registered method: the runner drives all of them through :class:`Agent` alone.

Parametrised over :func:`reskill_bench.methods.registered_methods`, so a method added to the registry is
checked here without a line of new test code. With tiny settings each method must: build from its config
and artifacts; satisfy the protocol (``env_steps`` included); learn a few hundred steps, counting them;
act on an evaluation env without touching its training state or RNG; and survive a checkpoint: a state
saved mid-training loads (``weights_only``) into a fresh agent, and training on from it gives exactly the
state an uninterrupted run reaches, for every method whose class claims ``exact_resume``.
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np
import pytest
import torch

from reskill_bench.agents.base import Agent
from reskill_bench.methods import ArtifactSettings, get_method, registered_methods
from reskill_bench.runner import resolve_artifacts
from reskill_bench.store import ArtifactStore
from reskill_bench.tasks import get_task

TASK = "fetch-push-control"  # a downstream task with demonstrations: every method runs on it
TINY = ArtifactSettings(dataset_episodes=24, dataset_workers=1, skill_epochs=1)
N1, N2 = 160, 140  # two learn() chunks, neither a multiple of any method's rollout or episode length

#: Settings that make each method's learn() touch every code path within N1 + N2 steps: updates start early.
SETTINGS: dict[str, dict[str, Any]] = {
    "reskill": {"rollout_steps": 100, "warmup_steps": 50, "gate_C": 20.0, "hl.hidden_sizes": "32,32",
                "res.hidden_sizes": "32,32"},
    "reskill-no-prior": {"rollout_steps": 100, "warmup_steps": 50, "gate_C": 20.0},
    "reskill-no-residual": {"rollout_steps": 100},
    "ppo": {"n_steps": 100, "batch_size": 50, "n_epochs": 2, "net_arch": [32, 32]},
    "sac": {"learning_starts": 50, "batch_size": 32, "buffer_size": 2000, "net_arch": [32, 32]},
    "sac-her": {"learning_starts": 100, "batch_size": 32, "buffer_size": 2000, "net_arch": [32, 32]},
    "bc-finetune": {"net_arch": [32, 32], "sac.learning_starts": 50, "sac.batch_size": 32,
                    "sac.buffer_size": 2000},
    "hac": {"batch_size": 32, "updates_per_episode": 2, "buffer_size": 5000},
    "spirl": {"warmup_transitions": 4, "batch_size": 8, "critic_hidden": [32, 32]},
    "parrot": {"learning_starts": 50, "batch_size": 32, "net_arch": [32, 32], "flow_hidden": [32, 32]},
}


def _flat(x: Any, prefix: str = "") -> dict[str, Any]:
    """A nested state (dicts, lists, tensors, arrays, scalars) as {path: leaf}."""
    if isinstance(x, dict):
        out: dict[str, Any] = {}
        for k, v in x.items():
            out.update(_flat(v, f"{prefix}/{k}"))
        return out
    if isinstance(x, (list, tuple)):
        out = {}
        for i, v in enumerate(x):
            out.update(_flat(v, f"{prefix}[{i}]"))
        return out
    return {prefix: x}


def assert_same_state(a: dict[str, Any], b: dict[str, Any], skip: tuple[str, ...] = ("wall", "time", "fps")) -> None:
    fa, fb = _flat(a), _flat(b)
    assert fa.keys() == fb.keys()
    for k in fa:
        if any(s in k.lower() for s in skip):
            continue
        va, vb = fa[k], fb[k]
        if isinstance(va, torch.Tensor):
            assert torch.equal(va, vb), k
        elif isinstance(va, np.ndarray):
            np.testing.assert_array_equal(va, vb, err_msg=k)
        elif isinstance(va, float) and np.isnan(va):
            assert np.isnan(vb), k
        else:
            assert va == vb, k


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return ArtifactStore(tmp_path_factory.mktemp("contract-store"))


def build(name: str, store, seed: int = 0):
    task, method = get_task(TASK), get_method(name)
    config = method.make_config(SETTINGS.get(name, {}), task=task.name)
    artifacts = resolve_artifacts(method.artifacts(task, config, TINY), store)
    return method, method.build_agent(task, config, seed, artifacts, task.make)


def roundtrip(state: dict[str, Any]) -> dict[str, Any]:
    buf = io.BytesIO()
    torch.save(state, buf)
    buf.seek(0)
    return torch.load(buf, weights_only=True)


def test_every_method_has_contract_settings():
    assert set(registered_methods()) <= set(SETTINGS) | {"scripted"}, "add tiny settings for the new method"


@pytest.mark.parametrize("name", sorted(registered_methods()))
def test_method_contract(name, store):
    method, agent = build(name, store)
    assert isinstance(agent, Agent)
    assert agent.env_steps == 0
    if method.evaluation_only:
        env = get_task(TASK).make()
        obs, _ = env.reset(seed=7)
        agent.reset_episode()
        a = agent.act(obs)
        assert a.shape == env.action_space.shape and np.all(np.isfinite(a))
        return

    agent.learn(N1)
    assert agent.env_steps >= N1, "learn(n) must advance at least n env steps"
    steps_1 = agent.env_steps
    mid = roundtrip(agent.state_dict())

    # Acting on an evaluation env changes nothing that training reads.
    before = roundtrip(agent.state_dict())
    env = get_task(TASK).make()
    obs, _ = env.reset(seed=123)
    agent.reset_episode()
    for _ in range(15):
        a = agent.act(obs, deterministic=True)
        assert a.shape == env.action_space.shape and np.all(np.isfinite(a))
        obs, *_ = env.step(a)
    assert_same_state(before, roundtrip(agent.state_dict()))
    agent.learn(N2)
    assert agent.env_steps >= steps_1 + N2
    assert all(np.isfinite(v) for v in agent.metrics().values() if isinstance(v, float))

    # A checkpoint loads into a fresh agent, which then trains on from it.
    _, resumed = build(name, store)
    resumed.load_state_dict(mid)
    assert resumed.env_steps == steps_1
    resumed.learn(N2)
    assert resumed.env_steps == agent.env_steps
    if method.exact_resume:
        assert_same_state(roundtrip(agent.state_dict()), roundtrip(resumed.state_dict()))
