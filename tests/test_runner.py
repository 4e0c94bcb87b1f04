"""The trial runner: run directory contents, resume without gaps or duplicates, corrupt checkpoints, seeding."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from reskill_bench.cli import main
from reskill_bench.runner import TrialConfig, checkpoint_path, resolve_config, run_trial

PPO_FAST = {"n_steps": 256, "batch_size": 64, "n_epochs": 2, "net_arch": [32, 32]}


def rows(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


def trial(**kw) -> TrialConfig:
    base = dict(task="fetch-slippery-push", method="ppo", seed=0, env_steps=1024, eval_every=256, eval_episodes=2,
                settings=PPO_FAST)
    return TrialConfig(**{**base, **kw})


def test_run_writes_the_run_directory(tmp_path):
    out = tmp_path / "run"
    summary = run_trial(trial(), out, progress=False)
    assert summary["status"] == "complete" and summary["env_steps"] == 1024
    config = json.loads((out / "config.json").read_text())
    assert config["hash"] == resolve_config(trial())[3]["hash"] and config["method_config"]["n_steps"] == 256
    r = rows(out / "metrics.csv")
    assert [int(x["env_steps"]) for x in r] == [0, 256, 512, 768, 1024]
    assert all(0.0 <= float(x["success_rate"]) <= 1.0 for x in r) and r[-1]["steps_per_s"]
    prov = json.loads((out / "provenance.json").read_text())
    assert "torch" in prov["versions"] and prov["started"] <= prov["ended"]
    assert isinstance(prov["cpu"], str) and prov["host"]
    # invoked again: nothing runs, nothing changes
    before = (out / "metrics.csv").read_bytes()
    again = run_trial(trial(), out, progress=False)
    assert again.get("skipped") and (out / "metrics.csv").read_bytes() == before


def test_same_seed_same_curve(tmp_path):
    a = run_trial(trial(env_steps=512), tmp_path / "a", progress=False)
    b = run_trial(trial(env_steps=512), tmp_path / "b", progress=False)
    strip = lambda rs: [{k: v for k, v in r.items() if k not in ("wall_s", "steps_per_s")} for r in rs]  # noqa: E731
    assert strip(rows(tmp_path / "a" / "metrics.csv")) == strip(rows(tmp_path / "b" / "metrics.csv"))
    assert a["final_success_rate"] == b["final_success_rate"]


def test_other_config_in_the_same_dir_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    run_trial(trial(env_steps=256), out, progress=False)
    before = (out / "metrics.csv").read_bytes()
    code = main(["run", "--method", "ppo", "--task", "fetch-slippery-push", "--steps", "512", "--out", str(out),
                 "--quiet"])
    assert code == 2 and "another config" in capsys.readouterr().err
    assert (out / "metrics.csv").read_bytes() == before


def test_bad_names_and_settings_exit_2(capsys):
    assert main(["run", "--method", "ppp", "--task", "fetch-slippery-push"]) == 2
    assert "unknown method 'ppp'" in capsys.readouterr().err
    assert main(["run", "--method", "ppo", "--task", "fetch-slippery-push", "--set", "n_step=3"]) == 2
    assert "did you mean 'n_steps'" in capsys.readouterr().err
    assert main(["run", "--method", "ppo", "--task", "fetch-slippery-push", "--set", "gamma=abc"]) == 2
    assert "gamma" in capsys.readouterr().err


def test_corrupt_checkpoint_is_a_clear_error(tmp_path, capsys):
    out = tmp_path / "run"
    t = trial(env_steps=512)
    _, _, _, resolved = resolve_config(t)
    ckpt = checkpoint_path(resolved, out)
    ckpt.parent.mkdir(parents=True)
    ckpt.write_bytes(b"not a checkpoint")
    argv = ["run", "--method", "ppo", "--task", "fetch-slippery-push", "--steps", "512", "--eval-every", "256",
            "--eval-episodes", "2", "--out", str(out), "--quiet"]
    for k, v in PPO_FAST.items():
        argv += ["--set", f"{k}={json.dumps(v)}"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "corrupt" in err[0] and str(ckpt) in err[0]
    assert ckpt.read_bytes() == b"not a checkpoint"  # left in place


def test_killed_run_resumes_without_gap_or_duplicate(tmp_path):
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "reskill_bench.cli", "run", "--method", "ppo", "--task", "fetch-slippery-push",
            "--steps", "2048", "--eval-every", "256", "--eval-episodes", "2", "--out", str(out), "--quiet"]
    for k, v in PPO_FAST.items():
        argv += ["--set", f"{k}={json.dumps(v)}"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 240
    while time.time() < deadline:  # kill -9 once at least two evaluations past the first are on disk
        if (out / "metrics.csv").exists() and len(rows(out / "metrics.csv")) >= 3:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (out / "summary.json").exists()
    done = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "resuming at" in done.stderr  # from the checkpoint, not from scratch
    steps = [int(r["env_steps"]) for r in rows(out / "metrics.csv")]
    assert steps == list(range(0, 2049, 256))
    assert json.loads((out / "summary.json").read_text())["status"] == "complete"
