"""The run directory's lock: two `run`s on one --out (one trains, the other refuses with one line), stale and
foreign locks, release on errors and Ctrl-C, and a sweep's trials under their sweep's lock."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

import reskill_bench.runner as runner
from reskill_bench.cli import main
from reskill_bench.lock import RUN_LOCK, LockHeld, acquire, owner_token, run_lock, sweep_lock
from reskill_bench.runner import TrialConfig, run_trial

PPO_FAST = {"n_steps": 256, "batch_size": 64, "n_epochs": 1, "net_arch": [16, 16]}


def run_argv(out: Path, steps: int) -> list[str]:
    argv = ["run", "--method", "ppo", "--task", "fetch-slippery-push", "--steps", str(steps), "--eval-every", "256",
            "--eval-episodes", "1", "--out", str(out), "--quiet"]
    for k, v in PPO_FAST.items():
        argv += ["--set", f"{k}={json.dumps(v)}"]
    return argv


def trial(**kw) -> TrialConfig:
    return TrialConfig(**{**dict(task="fetch-slippery-push", method="ppo", env_steps=256, eval_every=256,
                                 eval_episodes=1, settings=PPO_FAST), **kw})


def write_lock(d: Path, pid: int, host: str | None = None, **extra) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    lock = d / RUN_LOCK
    lock.write_text(json.dumps({"pid": pid, "host": host or socket.gethostname(), "started": "then", **extra}))
    return lock


def dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def fake_train(seen: list, finish: bool = True):
    """A stand-in for the runner's training: notes the run lock's holder, returns a summary (and writes it
    when ``finish``)."""
    def train(trial, run, **kwargs):
        seen.append(json.loads((run.path / RUN_LOCK).read_text()))
        if finish:
            (run.path / "summary.json").write_text(json.dumps({"status": "complete"}))
        return {"status": "complete", "env_steps": 0, "final_success_rate": 0.0}
    return train


# ---------------------------------------------------------------------------------------------------
# two processes
# ---------------------------------------------------------------------------------------------------
def test_two_runs_on_one_out_one_trains_the_other_refuses(tmp_path):
    """Started together: one takes the lock and trains; the other exits 2 with one line naming it and
    writes nothing (one TensorBoard event file, the lock still the trainer's)."""
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "reskill_bench.cli", *run_argv(out, 50_000)]
    procs = [subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    try:
        deadline = time.time() + 240
        while all(p.poll() is None for p in procs) and time.time() < deadline:
            time.sleep(0.1)
        refused = next(p for p in procs if p.poll() is not None)
        trainer = procs[1 - procs.index(refused)]
        stdout, stderr = refused.communicate()
        lines = [ln for ln in stderr.splitlines() if ln.strip()]
        assert refused.returncode == 2 and len(lines) == 1, stderr[-2000:]
        assert "another run is running on" in lines[0] and f"pid {trainer.pid} on" in lines[0], lines
        assert trainer.poll() is None  # still training
        holder = json.loads((out / RUN_LOCK).read_text())
        assert holder["pid"] == trainer.pid
        deadline = time.time() + 120
        while not list((out / "tb").glob("events.out.tfevents.*")) and time.time() < deadline:
            time.sleep(0.1)
        assert len(list((out / "tb").glob("events.out.tfevents.*"))) == 1
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGKILL)
            p.wait()


# ---------------------------------------------------------------------------------------------------
# one process: stale, live and foreign locks
# ---------------------------------------------------------------------------------------------------
def test_stale_run_lock_is_taken_over_and_released(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    lock = write_lock(out, dead_pid())
    seen: list = []
    monkeypatch.setattr(runner, "_train", fake_train(seen))
    assert main(run_argv(out, 256)) == 0
    err = capsys.readouterr().err
    assert "was left by a run that is gone" in err and "taking it over" in err
    assert seen[0]["pid"] == os.getpid() and not lock.exists()


def test_live_run_lock_is_one_line_and_nothing_written(tmp_path, capsys):
    out = tmp_path / "run"
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        lock = write_lock(out, holder.pid)
        assert main(run_argv(out, 256)) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "another run is running" in err[0] and f"pid {holder.pid}" in err[0], err
        assert json.loads(lock.read_text())["pid"] == holder.pid
        assert sorted(p.name for p in out.iterdir()) == [RUN_LOCK]
    finally:
        holder.kill()
        holder.wait()


def test_a_complete_run_is_reported_without_the_lock(tmp_path, monkeypatch):
    """Asking again about a finished run needs no lock (its directory may be read-only)."""
    out = tmp_path / "run"
    monkeypatch.setattr(runner, "_train", fake_train([]))
    run_trial(trial(), out, progress=False)
    holder = write_lock(out, os.getppid())  # someone else's lock: not even looked at
    assert run_trial(trial(), out, progress=False)["skipped"]
    assert holder.exists()


def test_lock_released_on_error_and_interrupt_and_retaken_in_process(tmp_path, monkeypatch):
    out = tmp_path / "run"
    for exc in (RuntimeError("boom"), KeyboardInterrupt()):
        def boom(*a, exc=exc, **kwargs):
            assert (out / RUN_LOCK).exists()
            raise exc
        monkeypatch.setattr(runner, "_train", boom)
        with pytest.raises(type(exc)):
            run_trial(trial(), out, progress=False)
        assert not (out / RUN_LOCK).exists()
    seen: list = []
    monkeypatch.setattr(runner, "_train", fake_train(seen))
    write_lock(out, os.getpid())  # a leftover naming this very process (a recycled pid, an earlier attempt)
    run_trial(trial(), out, progress=False)
    assert seen[0]["pid"] == os.getpid() and not (out / RUN_LOCK).exists()
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]


def test_a_lock_this_process_holds_is_not_taken_twice(tmp_path):
    with run_lock(tmp_path):
        with pytest.raises(LockHeld, match="another run is running"):
            with run_lock(tmp_path):
                pass
    assert not (tmp_path / RUN_LOCK).exists()


def test_foreign_host_lock_passes_only_to_its_owner(tmp_path):
    """Another host's lock cannot be checked from here: refused, unless it records the asker's owner (an
    earlier attempt of the same sweep's trial, on another node)."""
    notes: list[str] = []
    write_lock(tmp_path, 4242, host="elsewhere", owner="sweep A")
    for owner in (None, "sweep B"):
        with pytest.raises(LockHeld, match=r"pid 4242 on elsewhere.*remove .*\.run\.lock if that run is known"):
            acquire(tmp_path, RUN_LOCK, "run", notes.append, owner)
    with run_lock(tmp_path, notes.append, owner="sweep A"):
        assert json.loads((tmp_path / RUN_LOCK).read_text())["owner"] == "sweep A"
    assert notes and "an earlier attempt of this sweep" in notes[0]
    unreadable = write_lock(tmp_path, 1)
    unreadable.write_text("[" * 100_000)  # nested past any parser: an unreadable lock, not a traceback
    with pytest.raises(LockHeld, match="an unreadable lock"):
        acquire(tmp_path, RUN_LOCK, "run", notes.append)


# ---------------------------------------------------------------------------------------------------
# inside a sweep
# ---------------------------------------------------------------------------------------------------
def test_sweep_trial_takes_its_run_lock_inside_the_sweep_lock(tmp_path, monkeypatch):
    from reskill_bench.sweep.driver import _run_trial

    out = tmp_path / "res"
    out.mkdir()
    seen: list = []
    monkeypatch.setattr(runner, "_train", fake_train(seen, finish=False))
    run_dir = out / "runs" / "t" / "ppo" / "seed-0"
    with sweep_lock(out) as lock:
        token = owner_token(lock)
        for _ in range(2):  # a retry in the same worker takes it again
            _run_trial(trial().model_dump_json(), str(run_dir), str(tmp_path / "cache"), 1, token)
        assert (out / ".sweep.lock").exists()
    assert [s["owner"] for s in seen] == [token, token] and all(s["pid"] == os.getpid() for s in seen)
    assert not (run_dir / RUN_LOCK).exists() and not (out / ".sweep.lock").exists()


def test_sweep_reports_a_trial_held_elsewhere_without_retry_or_writes(tmp_path):
    """A trial whose run directory a `reskill-bench run` holds fails as it is: not retried, its files left to
    that run. The refusal comes wrapped as Ray wraps a worker's exception."""
    from ray.exceptions import RayTaskError

    from reskill_bench.sweep import driver
    from reskill_bench.sweep.spec import expand, load_spec

    spec_file = tmp_path / "s.yaml"
    spec_file.write_text(yaml.safe_dump({
        "name": "t", "tasks": ["fetch-slippery-push"], "methods": {"ppo": {"set": PPO_FAST}}, "seeds": 1,
        "budget": {"env_steps": 256, "eval_every": 256, "eval_episodes": 1},
        "resources": {"cpus_per_trial": 1, "max_retries": 3}}))
    spec = load_spec(spec_file)[0]
    submitted: list = []
    refusal = RayTaskError("_run_trial", "Traceback ...", LockHeld("another run is running on x")).as_instanceof_cause()

    class FakeRemote:
        def options(self, **kw):
            return self

        def remote(self, *args):
            submitted.append(args)
            return len(submitted)

    class FakeRay:
        def cluster_resources(self):
            return {"CPU": 1.0}

        def remote(self, **kw):
            return lambda fn: FakeRemote()

        def wait(self, refs, num_returns=1):
            return refs[:1], refs[1:]

        def get(self, ref):
            raise refusal

    result = driver.SweepResult(total=1)
    out = tmp_path / "res"
    sweep = driver.SweepRun(spec, expand(spec), out, tmp_path / "cache", progress=False, log=lambda m: None,
                            owner="owner")
    driver._run_trials(FakeRay(), sweep, sweep.trials, result, {})
    assert len(submitted) == 1 and submitted[0][-1] == "owner"
    assert list(result.failed.values()) == ["another run is running on x"]
    assert not out.exists()  # nothing written for it
