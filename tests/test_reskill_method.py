"""ReSkill through the runner: dataset -> skill model -> agent, artifacts built once and shared."""

from __future__ import annotations

import csv

import pytest

from reskill_bench.cli import main
from reskill_bench.methods import ArtifactSettings, get_method
from reskill_bench.runner import TrialConfig, run_trial
from reskill_bench.store import ArtifactStore

TINY = ArtifactSettings(dataset_episodes=24, dataset_workers=1, skill_epochs=1)


def test_chain_runs_and_shares_artifacts_between_seeds(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    common = dict(task="fetch-slippery-push", method="reskill", env_steps=600, eval_every=300, eval_episodes=2,
                  artifacts=TINY, settings={"rollout_steps": 300, "warmup_steps": 450})
    a = run_trial(TrialConfig(seed=0, **common), tmp_path / "s0", store=store, progress=False)
    b = run_trial(TrialConfig(seed=1, **common), tmp_path / "s1", store=store, progress=False)
    assert a["status"] == b["status"] == "complete"
    assert a["artifacts"] == b["artifacts"]  # one dataset and one skill model serve both seeds
    assert len(store.list("dataset")) == 1 and len(store.list("skill-model")) == 1
    with open(tmp_path / "s0" / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["env_steps"]) for r in rows] == [0, 300, 600]
    assert "gate_weight" in rows[-1] and "meaningful_skill_ratio" in rows[-1]
    assert float(rows[1]["gate_weight"]) == 0.0  # still in the high-level-only warm-up


def test_ablations_fix_their_setting_and_presets_resolve():
    cfg = get_method("reskill-no-residual").make_config({}, task="fetch-slippery-push")
    assert cfg.agent.residual is False
    assert get_method("reskill-no-prior").make_config({}).agent.prior == "none"
    released = get_method("reskill").make_config({"preset": "released"}, task="fetch-pyramid-stack")
    assert (released.agent.gate_C, released.agent.gate_k) == (45_000.0, 1.25e-4)
    assert released.skills.name == "released"
    assert get_method("reskill").make_config({"skills.beta": 0.001}).skills.beta == pytest.approx(1e-3)


def test_ablation_refuses_to_undo_itself(capsys):
    assert main(["run", "--method", "reskill-no-residual", "--task", "fetch-slippery-push", "--set",
                 "residual=true", "--quiet"]) == 2
    assert "fixes residual=false" in capsys.readouterr().err
