"""SPiRL: the chain through the runner, exact resume, the policy starts at the prior, alpha's dual descent."""

from __future__ import annotations

import csv
import io

import pytest
import torch

from reskill_bench.baselines.spirl import SpirlAgent
from reskill_bench.baselines.spirl_model import gaussian_kl, load_spirl_model
from reskill_bench.methods import ArtifactSettings, get_method
from reskill_bench.runner import TrialConfig, run_trial
from reskill_bench.store import ArtifactStore
from reskill_bench.tasks import get_task

TINY = ArtifactSettings(dataset_episodes=24, dataset_workers=1, skill_epochs=1)
TASK = "fetch-slippery-push"
FAST = {"warmup_transitions": 8, "batch_size": 16, "critic_hidden": [32, 32]}


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    """One tiny SPiRL trial through the runner; its store holds the dataset and the SPiRL model."""
    root = tmp_path_factory.mktemp("spirl")
    store = ArtifactStore(root / "store")
    summary = run_trial(TrialConfig(task=TASK, method="spirl", env_steps=400, eval_every=200, eval_episodes=2,
                                    artifacts=TINY, settings=FAST), root / "run", store=store, progress=False)
    return root, store, summary


def _agent(trial, **over) -> SpirlAgent:
    _, _, summary = trial
    method = get_method("spirl")
    config = method.make_config({**FAST, **over})
    task = get_task(TASK)
    return SpirlAgent(task.make, load_spirl_model(summary["artifacts"]["spirl_model"]), config, seed=3)


def test_trial_runs_through_the_store(trial):
    root, store, summary = trial
    assert summary["status"] == "complete" and summary["env_steps"] == 400
    assert len(store.list("spirl-model")) == 1 and len(store.list("dataset")) == 1
    with open(root / "run" / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["env_steps"]) for r in rows] == [0, 200, 400]
    assert int(float(rows[-1]["skill_transitions"])) == 40  # one decision per H = 10 env steps
    assert float(rows[-1]["updates"]) > 0 and "kl_to_prior" in rows[-1]


def test_dataset_is_the_artifact_reskill_uses():
    task = get_task(TASK)
    spirl = get_method("spirl")
    reskill = get_method("reskill")
    a = spirl.artifacts(task, spirl.make_config({}), TINY)["dataset"]
    b = reskill.artifacts(task, reskill.make_config({}, task=TASK), TINY)["dataset"]
    assert (a.kind, a.key_params()) == (b.kind, b.key_params())


def test_policy_starts_as_the_prior(trial):
    agent = _agent(trial)
    s = torch.randn(64, agent.ds)
    kl = gaussian_kl(*agent.policy(s), *agent.model.prior(s))
    assert torch.allclose(kl, torch.zeros_like(kl), atol=1e-6)


def _params(agent: SpirlAgent) -> torch.Tensor:
    return torch.cat([p.detach().flatten() for net in (agent.policy, agent.q1, agent.q2_target)
                      for p in net.parameters()] + [agent.log_alpha.detach().reshape(1)])


def test_resume_equals_an_uninterrupted_run(trial):
    whole = _agent(trial)
    whole.learn(135)  # mid-skill and mid-episode
    whole.learn(165)
    first = _agent(trial)
    first.learn(135)
    buf = io.BytesIO()
    torch.save(first.state_dict(), buf)
    buf.seek(0)
    resumed = _agent(trial)
    resumed.load_state_dict(torch.load(buf, weights_only=True))
    resumed.learn(165)
    assert resumed.env_steps == whole.env_steps == 300 and resumed.updates == whole.updates > 0
    assert torch.equal(_params(resumed), _params(whole))
    assert len(resumed.buffer) == len(whole.buffer) == 30
    # a fresh agent that skipped the load does not land on the same weights: the check can fail
    fresh = _agent(trial)
    fresh.learn(165)
    assert not torch.equal(_params(fresh), _params(whole))


def _alpha_after_updates(agent: SpirlAgent, n: int = 25) -> tuple[float, float]:
    kls = [agent.update()["kl_to_prior"] for _ in range(n)]
    return agent.alpha, sum(kls) / n


def test_alpha_rises_above_the_target_divergence_and_falls_below_it(trial):
    # buffers filled with prior skills; no automatic updates (warm-up longer than the run)
    high = _agent(trial, target_divergence=0.5, warmup_transitions=10_000, alpha_lr=1e-2)
    high.learn(200)
    with torch.no_grad():  # move the policy's mean far from the prior: KL(pi || p) >> 0.5
        high.policy.net[-1].bias[: high.dz] += 5.0
    alpha0 = high.alpha
    alpha, kl = _alpha_after_updates(high)
    assert kl > 0.5 and alpha > alpha0 * 1.1

    low = _agent(trial, target_divergence=5.0, warmup_transitions=10_000, alpha_lr=1e-2)
    low.learn(200)
    alpha, kl = _alpha_after_updates(low)  # the policy starts at the prior: KL ~ 0 < 5
    assert kl < 5.0 and alpha < alpha0 / 1.1


def test_bad_settings_are_user_errors():
    from reskill_bench.errors import UserError

    with pytest.raises(UserError, match="target_divergence"):
        get_method("spirl").make_config({"target_divergence": 0})
    with pytest.raises(UserError, match="no setting"):
        get_method("spirl").make_config({"target_divergnce": 1})
