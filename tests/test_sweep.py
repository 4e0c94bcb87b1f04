"""Sweeps: spec validation, and on one shared local Ray: completion, resume, retries, faults, spec changes;
plus a sweep through a real `ray start --head` cluster on 127.0.0.1."""

from __future__ import annotations

import csv
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from reskill_bench.cli import main
from reskill_bench.sweep.driver import run_sweep
from reskill_bench.sweep.spec import expand, load_spec

TESTS = Path(__file__).resolve().parent
PPO = {"n_steps": 256, "batch_size": 64, "n_epochs": 1, "net_arch": [16, 16]}


def write_spec(path: Path, **over) -> Path:
    spec = {"name": "t", "tasks": ["fetch-slippery-push"], "methods": {"ppo": {"set": PPO}}, "seeds": 2,
            "budget": {"env_steps": 512, "eval_every": 256, "eval_episodes": 1},
            "resources": {"cpus_per_trial": 1, "max_retries": 1}}
    spec.update(over)
    path.write_text(yaml.safe_dump(spec))
    return path


def steps(run: Path) -> list[int]:
    with open(run / "metrics.csv") as f:
        return [int(r["env_steps"]) for r in csv.DictReader(f)]


# ---------------------------------------------------------------------------------------------------
# validation (no Ray)
# ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("over, message", [
    ({"budgett": {}}, "unknown key 'budgett'; did you mean 'budget'"),
    ({"budget": {"env_steps": 10, "eval_evry": 5}}, "unknown key 'budget.eval_evry'; did you mean 'eval_every'"),
    ({"tasks": ["fetch-slipery-push"]}, "unknown task (tasks[0]) 'fetch-slipery-push'; did you mean 'fetch-slippery-push'"),
    ({"methods": {"reskil": {}}}, "unknown method (methods.reskil) 'reskil'; did you mean 'reskill'"),
    ({"methods": {"x": {"method": "ppo", "set": {"n_step": 3}}}}, "methods.x.set: method ppo has no setting 'n_step'"),
    ({"methods": {"x": {"mehtod": "ppo"}}}, "unknown key 'methods.x.mehtod'; did you mean 'method'"),
])
def test_malformed_spec_is_one_clear_line(tmp_path, capsys, over, message):
    path = write_spec(tmp_path / "s.yaml", **over)
    out = tmp_path / "results"
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()


def test_bad_yaml_and_missing_spec(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    assert main(["sweep", str(bad)]) == 2
    assert "not valid YAML" in capsys.readouterr().err
    assert main(["sweep", "smok"]) == 2
    assert "did you mean 'smoke.yaml'" in capsys.readouterr().err


def test_bare_name_resolves_to_the_shipped_spec(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    spec, path = load_spec("smoke.yaml")
    assert spec.name == "smoke" and path.parent.name in ("sweeps", "sweep_specs")
    assert load_spec("smoke")[0] == spec


def test_every_shipped_spec_expands(capsys):
    """The shipped specs (sweeps/) and the experiments' own (experiments/specs/, run by path: the ladder's)."""
    shipped = sorted(load_spec("smoke")[1].parent.glob("*.yaml"))
    assert {p.stem for p in shipped} >= {"smoke"}
    experiments = sorted((TESTS.parent / "experiments" / "specs").glob("*.yaml"))
    assert {p.stem for p in experiments} >= {"ladder-control", "ladder-sac"}
    for p in shipped + experiments:
        spec, _ = load_spec(p)
        assert len(expand(spec)) == len(spec.tasks) * len(spec.methods) * len(spec.seed_list())


def test_dry_run_lists_trials_and_artifacts(tmp_path, capsys):
    assert main(["sweep", "smoke", "--dry-run", "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    assert "3 trials" in out and "[pending ]" in out and "[missing] dataset" in out
    assert not (tmp_path / "r").exists()


# ---------------------------------------------------------------------------------------------------
# execution on one shared local Ray
# ---------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def local_ray():
    import ray

    os.environ["PYTHONPATH"] = os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR",
             runtime_env={"env_vars": {"OMP_NUM_THREADS": "1"}})
    yield ray
    ray.shutdown()


def test_sweep_completes_then_rerun_runs_nothing(local_ray, tmp_path):
    spec, _ = load_spec(write_spec(tmp_path / "s.yaml"))
    out = tmp_path / "results"
    first = run_sweep(spec, out, progress=False, log=lambda m: None)
    assert sorted(first.completed) == ["runs/fetch-slippery-push/ppo/seed-0", "runs/fetch-slippery-push/ppo/seed-1"]
    for k in (0, 1):
        assert steps(out / f"runs/fetch-slippery-push/ppo/seed-{k}") == [0, 256, 512]
    assert (out / "sweep.yaml").exists()
    before = (out / "runs/fetch-slippery-push/ppo/seed-0/metrics.csv").read_bytes()
    again = run_sweep(spec, out, progress=False, log=lambda m: None)
    assert again.completed == [] and len(again.skipped) == 2
    assert (out / "runs/fetch-slippery-push/ppo/seed-0/metrics.csv").read_bytes() == before


def test_failing_trial_is_retried_then_recorded_while_others_finish(local_ray, tmp_path):
    spec, _ = load_spec(write_spec(tmp_path / "s.yaml", seeds=1, methods={
        "ppo": {"set": PPO}, "broken": {"method": "sweep_helpers:Broken"}},
        resources={"cpus_per_trial": 1, "max_retries": 2}))
    out = tmp_path / "results"
    logs: list[str] = []
    result = run_sweep(spec, out, progress=False, log=logs.append)
    assert result.completed == ["runs/fetch-slippery-push/ppo/seed-0"]
    broken = out / "runs/fetch-slippery-push/broken/seed-0"
    assert list(result.failed) == ["runs/fetch-slippery-push/broken/seed-0"]
    summary = yaml.safe_load((broken / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["attempts"] == 3
    assert "this method always fails" in (broken / "error.txt").read_text()
    assert sum("retrying" in m for m in logs) == 2


def test_killed_worker_resumes_and_every_trial_completes_once(local_ray, tmp_path):
    spec, _ = load_spec(write_spec(tmp_path / "s.yaml", seeds=1,
                                   budget={"env_steps": 2560, "eval_every": 256, "eval_episodes": 1}))
    out = tmp_path / "results"
    run = out / "runs/fetch-slippery-push/ppo/seed-0"
    logs: list[str] = []
    box = {}
    worker = threading.Thread(target=lambda: box.update(r=run_sweep(spec, out, progress=False, log=logs.append)))
    worker.start()
    deadline = time.time() + 180
    while time.time() < deadline and not ((run / "metrics.csv").exists() and len(steps(run)) >= 3):
        time.sleep(0.2)
    pid = int((run / ".worker.pid").read_text())
    os.kill(pid, signal.SIGKILL)
    worker.join(timeout=300)
    result = box["r"]
    assert result.completed == ["runs/fetch-slippery-push/ppo/seed-0"] and not result.failed
    assert any("retrying" in m for m in logs)
    assert steps(run) == list(range(0, 2561, 256))  # unbroken: no gap, no duplicate
    again = run_sweep(spec, out, progress=False, log=lambda m: None)
    assert again.completed == [] and again.skipped == ["runs/fetch-slippery-push/ppo/seed-0"]


def test_spec_change_reruns_only_changed_trials(local_ray, tmp_path):
    path = write_spec(tmp_path / "s.yaml", methods={"ppo": {"set": PPO}, "ppo-b": {"method": "ppo", "set": PPO}})
    out = tmp_path / "results"
    run_sweep(load_spec(path)[0], out, progress=False, log=lambda m: None)
    changed = write_spec(tmp_path / "s.yaml", methods={"ppo": {"set": PPO},
                                                       "ppo-b": {"method": "ppo", "set": {**PPO, "gamma": 0.9}}})
    result = run_sweep(load_spec(changed)[0], out, progress=False, log=lambda m: None)
    assert sorted(result.completed) == ["runs/fetch-slippery-push/ppo-b/seed-0", "runs/fetch-slippery-push/ppo-b/seed-1"]
    assert len(result.skipped) == 2 and sorted(result.superseded) == sorted(result.completed)
    assert len(list((out / "superseded").rglob("metrics.csv"))) == 2  # the old runs are kept


def test_complete_trial_on_a_changed_artifact_is_stale(tmp_path):
    """A recipe change that the trial config does not hold (BC's epochs once came from the artifact profile)
    still re-runs the trial: summary.json records the artifact's key, and it must be the one built today."""
    import json

    from reskill_bench.sweep.driver import changed_artifacts, classify, stale_reason
    from reskill_bench.runner import RunDir
    from reskill_bench.sweep.spec import trial_artifacts

    path = write_spec(tmp_path / "s.yaml", methods={"bc-finetune": {}}, seeds=1, artifacts="small")
    out = tmp_path / "results"
    (trial,) = expand(load_spec(path)[0])
    specs = trial_artifacts(trial)
    key, data_key = specs["bc_policy"].store_key(), specs["dataset"].store_key()
    assert key is not None and data_key is not None
    run = out / trial.run_path
    run.mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"hash": trial.config_hash}))

    def finished(bc_key: str, dataset_key: str) -> None:
        (run / "summary.json").write_text(json.dumps({"status": "complete", "config_hash": trial.config_hash,
            "artifacts": {"bc_policy": f"/dataset/bc-policy/{bc_key}",
                          "dataset": f"/dataset/dataset/{dataset_key}/data.hdf5"}}))

    finished(key, data_key)
    assert classify([trial], out)["complete"] == [trial]
    finished("0123456789abcdef", data_key)  # trained on a BC policy the current recipe no longer builds
    assert classify([trial], out)["stale"] == [trial]
    assert changed_artifacts(trial, RunDir(run)) == ["bc_policy"]
    assert stale_reason(trial, out) == "trained on a bc_policy built differently today"
    finished(key, "0123456789abcdef")  # or on other demonstrations
    assert changed_artifacts(trial, RunDir(run)) == ["dataset"]


def test_a_skill_model_key_is_compared_unless_the_summary_predates_its_key_scheme(tmp_path):
    """Recipe 2 keyed skill models by their dataset's bytes: a summary of that time (no artifact_versions) is
    judged by its dataset; a later one by the skill model's own key too."""
    import json

    from reskill_bench.runner import RunDir
    from reskill_bench.sweep.driver import changed_artifacts
    from reskill_bench.sweep.spec import trial_artifacts

    path = write_spec(tmp_path / "s.yaml", methods={"reskill": {}}, seeds=1, artifacts="small")
    (trial,) = expand(load_spec(path)[0])
    specs = trial_artifacts(trial)
    run = tmp_path / "results" / trial.run_path
    run.mkdir(parents=True)

    def finished(model_key: str, dataset_key: str, **extra) -> list[str]:
        (run / "summary.json").write_text(json.dumps({"status": "complete", "config_hash": trial.config_hash,
            "artifacts": {"skill_model": f"/c/skill-model/{model_key}",
                          "dataset": f"/c/dataset/{dataset_key}/data.hdf5"}, **extra}))
        return changed_artifacts(trial, RunDir(run))

    model_key, data_key = specs["skill_model"].store_key(), specs["dataset"].store_key()
    versions = {"artifact_versions": {"skill_model": 3, "dataset": 2}}
    assert finished(model_key, data_key, **versions) == []
    assert finished("0123456789abcdef", data_key, **versions) == ["skill_model"]
    assert finished("0123456789abcdef", data_key) == []  # a recipe-2 key: not comparable
    assert finished("0123456789abcdef", "fedcba9876543210") == ["dataset"]


# ---------------------------------------------------------------------------------------------------
# a real cluster head on 127.0.0.1
# ---------------------------------------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_sweep_through_a_ray_head_on_localhost(tmp_path):
    ray_bin = Path(sys.executable).with_name("ray")
    port = _free_port()
    env = {**os.environ, "OMP_NUM_THREADS": "1", "RAY_USAGE_STATS_ENABLED": "0"}
    temp = Path("/tmp") / f"rbh{port}"  # Ray's socket paths must stay short
    start = subprocess.run([str(ray_bin), "start", "--head", "--node-ip-address=127.0.0.1", f"--port={port}",
                            "--num-cpus=2", "--include-dashboard=false", f"--temp-dir={temp}", "--disable-usage-stats"],
                           env=env, capture_output=True, text=True, timeout=120)
    assert start.returncode == 0, start.stderr
    try:
        path = write_spec(tmp_path / "s.yaml", seeds=1)
        out = tmp_path / "results"
        done = subprocess.run([sys.executable, "-m", "reskill_bench.cli", "sweep", str(path), "--out", str(out),
                               "--address", f"127.0.0.1:{port}", "--quiet"], env=env, capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, done.stderr[-2000:]
        assert "1 run, 0 already complete, 0 failed" in done.stdout
        assert steps(out / "runs/fetch-slippery-push/ppo/seed-0") == [0, 256, 512]
    finally:
        _stop_head(temp)


def _stop_head(temp: Path) -> None:
    """Stop only this test's Ray head: every process whose command line names its temp dir.

    Not ``ray stop``: that kills every Ray process on the machine, other users' sweeps included.
    """

    def ours() -> list[int]:
        pids = []
        for entry in Path("/proc").iterdir():
            if entry.name.isdigit() and int(entry.name) != os.getpid():
                try:
                    if str(temp).encode() in (entry / "cmdline").read_bytes():
                        pids.append(int(entry.name))
                except OSError:
                    pass
        return pids

    for sig, wait in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 2.0)):
        for pid in ours():
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.time() + wait
        while ours() and time.time() < deadline:
            time.sleep(0.2)
