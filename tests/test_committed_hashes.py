"""Every committed run must still resolve to the hash it was recorded under, and to the artifacts it was
trained on.

A trial's hash names its run and checkpoint: a sweep skips a complete trial only when the hash the current
code resolves equals the one in ``config.json``. A refactor that moves a method class or renames a config
field silently changes hashes, and every committed result would then conflict with, or be re-run by, the
sweep that should resume it. This test re-resolves each committed ``config.json`` with today's code.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from reskill_bench.methods import ArtifactSettings
from reskill_bench.runner import TrialConfig, resolve_config

RESULTS = Path(__file__).resolve().parent.parent / "results"
# superseded/ holds runs a sweep replaced because their config changed: by definition they no longer resolve
CONFIGS = sorted(p for p in RESULTS.rglob("config.json")
                 if (p.parent / "summary.json").exists() and "superseded" not in p.relative_to(RESULTS).parts)


def _artifacts(recorded: dict) -> ArtifactSettings:
    values = dict(recorded)
    values["skill_overrides"] = tuple((k, tuple(v) if isinstance(v, list) else v)
                                      for k, v in values.get("skill_overrides", ()))
    return ArtifactSettings(**values)


def test_results_exist():
    assert CONFIGS, f"no committed runs under {RESULTS}"


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: str(p.parent.relative_to(RESULTS)))
def test_committed_run_resolves_to_its_hash(path: Path):
    recorded = json.loads(path.read_text())
    trial = TrialConfig(task=recorded["task"], method=recorded["method"], seed=recorded["seed"],
                        env_steps=recorded["env_steps"], eval_every=recorded["eval_every"],
                        eval_episodes=recorded["eval_episodes"], settings=recorded["settings"],
                        artifacts=_artifacts(recorded["artifacts"]))
    *_, resolved = resolve_config(trial)
    assert json.loads(json.dumps(resolved["method_config"])) == recorded["method_config"]
    assert resolved["hash"] == recorded["hash"]


SWEEPS = sorted(p.parent for p in RESULTS.rglob("sweep.yaml") if "superseded" not in p.relative_to(RESULTS).parts)


@pytest.mark.parametrize("out", SWEEPS, ids=lambda p: str(p.relative_to(RESULTS)))
def test_committed_runs_were_trained_on_todays_artifacts(out: Path):
    """A recipe change the trial config does not hold (an artifact's epochs, a demonstrator's version)
    would leave committed results describing artifacts the code no longer builds; a sweep would re-run them."""
    from reskill_bench.runner import RunDir
    from reskill_bench.sweep.driver import changed_artifacts, classify
    from reskill_bench.sweep.spec import expand, load_spec

    trials = expand(load_spec(out / "sweep.yaml")[0])
    stale = classify(trials, out)["stale"]
    assert not stale, [(str(t.run_path), changed_artifacts(t, RunDir(out / t.run_path))) for t in stale]


REPORTED = sorted(p.parent.parent for p in RESULTS.rglob("tables/claims.md"))


@pytest.mark.parametrize("out", REPORTED, ids=lambda p: str(p.relative_to(RESULTS)))
def test_committed_report_regenerates_byte_for_byte(out: Path, tmp_path: Path):
    """`reskill-bench report` on a committed sweep's complete runs gives back its committed tables."""
    import shutil

    from reskill_bench.cli import main

    copy = tmp_path / out.name
    (copy / "runs").mkdir(parents=True)
    shutil.copy(out / "sweep.yaml", copy / "sweep.yaml")
    if (out / "levels.json").is_file():  # a shift sweep's measured levels, which its dose-response table joins
        shutil.copy(out / "levels.json", copy / "levels.json")
    for summary in (out / "runs").rglob("summary.json"):  # complete runs only: what a commit holds
        run = summary.parent
        shutil.copytree(run, copy / run.relative_to(out), ignore=shutil.ignore_patterns("tb", ".*"))
    assert main(["report", str(copy), "--no-plots"]) == 0
    committed = sorted(p.name for p in (out / "tables").iterdir())
    assert sorted(p.name for p in (copy / "tables").iterdir()) == committed
    for name in committed:
        assert (copy / "tables" / name).read_bytes() == (out / "tables" / name).read_bytes(), name


ARCHIVES = sorted(p for p in RESULTS.rglob("artifacts/*.tar.gz") if "superseded" not in p.relative_to(RESULTS).parts)


@pytest.mark.parametrize("archive", ARCHIVES, ids=lambda p: str(p.relative_to(RESULTS)))
def test_shipped_artifact_is_verified_on_import(archive: Path, tmp_path: Path):
    """A shipped artifact is what a resumed sweep trains on: its archive must list every file's SHA-256, so
    that import checks each one (an archive without them is imported unchecked, with only a note)."""
    from reskill_bench.store import ArtifactStore

    notes: list[str] = []
    kind, key, new = ArtifactStore(tmp_path / "store").import_artifact(archive, note=notes.append)
    assert new and not notes, notes
    assert archive.name == f"{kind}-{key}.tar.gz"


@pytest.mark.parametrize("archive", ARCHIVES, ids=lambda p: str(p.relative_to(RESULTS)))
def test_shipped_artifact_is_one_its_committed_runs_would_use_today(archive: Path):
    """An archive whose key no committed trial resolves to would be imported and never used: the sweep
    resuming those results would build the artifact again instead (and not bit for bit). An archive shipped
    ahead of its trials (so a fresh clone resumes them without rebuilding) counts when a trial of the shipped
    spec of the results' name (``sweeps/cpu-paper.yaml`` for ``results/cpu-paper``) resolves to it."""
    from reskill_bench.sweep.spec import expand, load_spec, trial_artifacts
    from reskill_bench.trial import config_from_run, resolve

    def keys(spec):
        yield f"{spec.kind}-{spec.store_key()}"
        for dep in spec.deps.values():
            yield from keys(dep)

    used = set()
    for config in (archive.parent.parent / "runs").rglob("config.json"):
        if (config.parent / "summary.json").exists() and "superseded" not in config.parts:
            for spec in resolve(config_from_run(json.loads(config.read_text()))).artifacts().values():
                used.update(keys(spec))
    shipped = RESULTS.parent / "sweeps" / f"{archive.parent.parent.name}.yaml"
    if archive.name.removesuffix(".tar.gz") not in used and shipped.exists():
        for trial in expand(load_spec(shipped)[0]):
            for spec in trial_artifacts(trial).values():
                used.update(keys(spec))
    assert archive.name.removesuffix(".tar.gz") in used
