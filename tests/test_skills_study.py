"""The skill-model study (experiments/skills_study.py): its latent figures on known distributions, and one
tiny model trained, measured, resumed without re-measuring and reported."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from reskill_bench.reskill.meaningful import latent_spread, outside_fraction

ROOT = Path(__file__).resolve().parents[1]


def _study():
    spec = importlib.util.spec_from_file_location("skills_study", ROOT / "experiments" / "skills_study.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def test_latent_spread_reads_scale_and_width():
    rng = np.random.default_rng(0)
    mu = rng.normal(0.0, [0.1, 0.2, 0.3, 0.4], size=(20_000, 4))
    s = latent_spread(mu, np.full_like(mu, np.log(0.05)))
    assert s["std_per_dim"] == pytest.approx([0.1, 0.2, 0.3, 0.4], rel=0.05)
    assert s["mean_std"] == pytest.approx(0.25, rel=0.05)
    assert s["posterior_std"] == pytest.approx(0.05)
    with pytest.raises(ValueError, match="means must have shape"):
        latent_spread(np.zeros(4))


def test_outside_fraction_separates_a_small_ball_from_its_own_distribution():
    rng = np.random.default_rng(1)
    iso = rng.normal(size=(2000, 4))
    small = rng.normal(0.0, 0.05, size=(2000, 4))  # skills packed far inside N(0, I)
    assert outside_fraction(iso, small) > 0.9
    same = rng.normal(size=(2000, 4))  # draws from the means' own distribution: about 1 - quantile
    assert 0.02 < outside_fraction(iso, same) < 0.1
    with pytest.raises(ValueError, match="must be"):
        outside_fraction(iso[:, :3], same)


def test_study_trains_measures_resumes_and_reports(tmp_path, monkeypatch, capsys):
    study = _study()
    monkeypatch.setattr(study, "GRID", [study.StudyModel("tiny", 1e-2, epochs=1, episodes=12)])
    monkeypatch.setattr(study, "SAMPLES", 3)
    monkeypatch.setattr(study, "FIDELITY_EPISODES", 2)
    monkeypatch.setattr(study, "LATENT_WINDOWS", 64)
    out = tmp_path / "study"
    assert study.main(["--out", str(out), "--no-plots"]) == 0
    row = json.loads((out / "models" / "tiny.json").read_text())
    assert row["model"]["beta"] == 1e-2 and row["training"]["epochs"] == 1
    assert row["training"]["gradient_steps"] >= 1 and row["latent"]["windows"] <= 64
    assert 0.0 <= row["latent"]["outside_isotropic"] <= 1.0
    assert row["meaningful"]["prior"]["executions"] >= 3 and row["fidelity"]["episodes"] == 2 * 2  # pooled over its two demonstrators
    table = (out / "table.md").read_text()
    assert "| tiny | 0.01 | mean | 1 | 12 |" in table

    def must_not_run(m):
        raise AssertionError(f"{m.label} measured again")

    monkeypatch.setattr(study, "measure", must_not_run)
    assert study.main(["--out", str(out), "--no-plots"]) == 0  # the row exists: nothing trained or measured
    assert (out / "table.md").read_text() == table
    assert study.main(["--out", str(out), "--only", "nope"]) == 2
    assert "unknown model label(s) nope" in capsys.readouterr().err
    assert study.main(["--out", str(out), "--threads", "0"]) == 2
    assert "--threads must be at least 1, not 0" in capsys.readouterr().err


def test_committed_table_regenerates_from_the_committed_rows(tmp_path):
    committed = ROOT / "results" / "skills-study"
    if not (committed / "models").is_dir():
        pytest.skip("no committed skills-study rows yet")
    study = _study()
    out = tmp_path / "study"
    (out / "models").mkdir(parents=True)
    for row in (committed / "models").glob("*.json"):
        (out / "models" / row.name).write_bytes(row.read_bytes())
    study.write_report(out, plots=False)
    for name in ("table.md", "table.csv"):
        assert (out / name).read_text() == (committed / name).read_text(), name
