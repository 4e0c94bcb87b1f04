"""Malformed input at the command line: exit status 2, exactly one line on stderr, no traceback, nothing
created outside the scratch directory; plus the sweep lock, the CPU check, the umask, a full disk and the
store's stale temporary directories.

Every malformed case is ``reskill_bench.cli.main(argv)`` in this process, with cwd, HOME, XDG_CACHE_HOME,
RESKILL_BENCH_CACHE inside a scratch directory and TMPDIR in a sentinel directory beside it that must stay
empty (SB3 and torch write there). Validation must fire before any heavy work, so none of these cases
starts Ray or trains anything. (tests/test_bad_input_cli.py holds ~250 more, each also run as its own
process: `pytest -m slow`.)
"""

from __future__ import annotations

import errno
import json
import os
import socket
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from reskill_bench.cli import main

PPO = "{n_steps: 256, batch_size: 64, n_epochs: 1, net_arch: [16, 16]}"
SPEC = {
    "name": "name: t",
    "tasks": "tasks: [fetch-slippery-push]",
    "methods": f"methods:\n  ppo: {{set: {PPO}}}",
    "seeds": "seeds: 1",
    "budget": "budget: {env_steps: 512, eval_every: 256, eval_episodes: 1}",
}


def spec(**over: str | None) -> str:
    """The valid base spec with top-level entries replaced (None drops one)."""
    parts = {**SPEC, **over}
    return "\n".join(v for v in parts.values() if v is not None) + "\n"


SWEEP = ["sweep", "s.yaml", "--out", "res", "--quiet"]
RUN = ["run", "--method", "ppo", "--task", "fetch-slippery-push", "--steps", "512", "--quiet", "--out", "r"]
COLLECT = ["collect", "fetch-place-multigoal", "--no-progress", "--episodes", "2"]
EVAL = ["skills-eval", "{FIX}/model.pt", "--task", "fetch-slippery-push", "--no-progress", "--fidelity-episodes", "0"]


def sweep_case(name: str, text: str | bytes, *extra: str):
    return pytest.param({"files": {"s.yaml": text}, "argv": SWEEP + list(extra)}, id=f"sweep-{name}")


def case(name: str, argv: list[str], files: dict | None = None, dirs: tuple = ()):
    return pytest.param({"files": files or {}, "dirs": dirs, "argv": argv}, id=name)


CASES = [
    # -- the sweep spec: values, ranges, types, labels, duplicates, the file itself --------------------------
    sweep_case("seeds-0", spec(seeds="seeds: 0")),
    sweep_case("seeds-negative", spec(seeds="seeds: -2")),
    sweep_case("seeds-empty-list", spec(seeds="seeds: []")),
    sweep_case("seeds-list-negative", spec(seeds="seeds: [-1]")),
    sweep_case("seeds-list-1e29", spec(seeds="seeds: [1e29]")),
    sweep_case("seeds-huge-count", spec(seeds="seeds: 99999999999999")),
    sweep_case("seeds-duplicate", spec(seeds="seeds: [3, 3]")),
    sweep_case("seeds-bool", spec(seeds="seeds: true")),
    sweep_case("seeds-above-2**32", spec(seeds="seeds: [4294967296]")),
    sweep_case("seeds-float", spec(seeds="seeds: 1.5")),
    sweep_case("tasks-duplicate", spec(tasks="tasks: [fetch-slippery-push, fetch-slippery-push]")),
    sweep_case("tasks-empty", spec(tasks="tasks: []")),
    sweep_case("tasks-unknown", spec(tasks="tasks: [fetch-nosuch]")),
    sweep_case("tasks-a-string", spec(tasks="tasks: fetch-slippery-push")),
    sweep_case("label-dotdot", spec(methods='methods: {"../outside": {method: ppo}}')),
    sweep_case("label-slash", spec(methods='methods: {"a/b": {method: ppo}}')),
    sweep_case("label-empty", spec(methods='methods: {"": {method: ppo}}')),
    sweep_case("label-dot", spec(methods='methods: {".": {method: ppo}}')),
    sweep_case("label-nul", spec(methods='methods: {"a\\0b": {method: ppo}}')),
    sweep_case("methods-a-list", spec(methods="methods: [ppo]")),
    sweep_case("method-unknown", spec(methods="methods: {x: {method: nosuch}}")),
    sweep_case("method-not-a-class", spec(methods='methods: {x: {method: "os:path"}}')),
    sweep_case("set-n_steps-negative", spec(methods="methods: {ppo: {set: {n_steps: -500}}}")),
    sweep_case("set-batch_size-0", spec(methods="methods: {ppo: {set: {batch_size: 0}}}")),
    sweep_case("set-lr-nan", spec(methods="methods: {ppo: {set: {learning_rate: .nan}}}")),
    sweep_case("set-n_steps-bool", spec(methods="methods: {ppo: {set: {n_steps: true}}}")),
    sweep_case("set-unknown-key", spec(methods="methods: {ppo: {set: {n_stepz: 3}}}")),
    sweep_case("set-gamma-2", spec(methods="methods: {ppo: {set: {gamma: 2}}}")),
    sweep_case("set-nested-unknown", spec(methods="methods: {reskill: {set: {hl.nope: 1}}}")),
    sweep_case("set-her-strategy", spec(methods="methods: {sac-her: {set: {goal_selection_strategy: nope}}}")),
    sweep_case("set-ppo-batch_size-1", spec(methods="methods: {ppo: {set: {batch_size: 1}}}")),
    sweep_case("set-her-learning_starts-below-horizon", spec(methods="methods: {sac-her: {set: {learning_starts: 10}}}")),
    sweep_case("scripted-without-demonstrators", spec(tasks="tasks: [fetch-reach-stock]", methods="methods: {scripted: {}}")),
    sweep_case("reskill-without-demonstration-task", spec(tasks="tasks: [fetch-push-stock]", methods="methods: {reskill: {}}")),
    sweep_case("env_steps-bool", spec(budget="budget: {env_steps: true, eval_every: 1}")),
    sweep_case("env_steps-1e29", spec(budget="budget: {env_steps: 1.0e+29, eval_every: 1}")),
    sweep_case("env_steps-0", spec(budget="budget: {env_steps: 0, eval_every: 1}")),
    sweep_case("eval_episodes-huge", spec(budget="budget: {env_steps: 512, eval_every: 256, eval_episodes: 99999999999}")),
    sweep_case("budget-missing", spec(budget=None)),
    sweep_case("cpus_per_trial-0", spec() + "resources: {cpus_per_trial: 0}\n"),
    sweep_case("max_retries-negative", spec() + "resources: {max_retries: -1}\n"),
    sweep_case("artifacts-profile-unknown", spec() + "artifacts: {profile: nosuch}\n"),
    sweep_case("artifacts-episodes-0", spec() + "artifacts: {dataset_episodes: 0}\n"),
    sweep_case("artifacts-an-int", spec() + "artifacts: 5\n"),
    sweep_case("name-dotdot", spec(name="name: '..'")),
    sweep_case("name-slash", spec(name="name: ../outside")),
    sweep_case("unknown-key", spec() + "budgett: {}\n"),
    sweep_case("duplicate-top-key", spec() + "name: u\n"),
    sweep_case("duplicate-nested-key", spec(budget="budget: {env_steps: 512, env_steps: 9, eval_every: 256}")),
    sweep_case("yaml-scalar", "just a string\n"),
    sweep_case("yaml-list", "- 1\n- 2\n"),
    sweep_case("yaml-empty", ""),
    sweep_case("yaml-unclosed", "name: [unclosed\n"),
    sweep_case("yaml-python-tag", "!!python/object/apply:os.system ['true']\n"),
    sweep_case("binary", bytes(range(256)) * 4),
    sweep_case("utf-16", spec().encode("utf-16")),
    sweep_case("nul-bytes", spec().encode() + b"\x00"),
    sweep_case("alias-bomb", "a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join([f'*{chr(97 + i)}'] * 10)}]\n" for i in range(6))),
    sweep_case("parallel-0", spec(), "--parallel", "0"),
    sweep_case("parallel-not-a-number", spec(), "--parallel", "two"),
    sweep_case("address-garbage", spec(), "--address", "not an address"),
    sweep_case("address-port-out-of-range", spec(), "--address", "127.0.0.1:99999"),
    case("sweep-out-is-a-file", SWEEP, files={"s.yaml": spec(), "res": "x"}),
    case("sweep-out-under-a-file", ["sweep", "s.yaml", "--out", "f/res"], files={"s.yaml": spec(), "f": "x"}),
    case("sweep-out-empty", ["sweep", "s.yaml", "--out", ""], files={"s.yaml": spec()}),
    case("sweep-spec-is-a-directory", SWEEP, dirs=("s.yaml",)),
    case("sweep-spec-missing", ["sweep", "nosuch.yaml"]),
    # -- run --------------------------------------------------------------------------------------------------
    case("run-seed-negative", RUN + ["--seed", "-1"]),
    case("run-seed-2**64", RUN + ["--seed", str(2**64)]),
    case("run-seed-nan", RUN + ["--seed", "nan"]),
    case("run-steps-0", RUN + ["--steps", "0"]),
    case("run-steps-1e29", RUN + ["--steps", "1e29"]),
    case("run-eval-every-0", RUN + ["--eval-every", "0"]),
    case("run-eval-episodes-negative", RUN + ["--eval-episodes", "-3"]),
    case("run-threads-0", RUN + ["--threads", "0"]),
    case("run-threads-negative", RUN + ["--threads", "-1"]),
    case("run-method-empty", ["run", "--method", "", "--task", "fetch-slippery-push"]),
    case("run-method-path-escape", ["run", "--method", "../outside", "--task", "fetch-slippery-push"]),
    case("run-task-unknown", ["run", "--method", "ppo", "--task", "nosuch"]),
    case("run-set-no-equals", RUN + ["--set", "n_steps"]),
    case("run-set-twice", RUN + ["--set", "n_steps=64", "--set", "n_steps=128"]),
    case("run-set-n_steps-negative", RUN + ["--set", "n_steps=-500"]),
    case("run-set-batch_size-0", RUN + ["--set", "batch_size=0"]),
    case("run-set-lr-inf", RUN + ["--set", "learning_rate=inf"]),
    case("run-set-n_steps-bool", RUN + ["--set", "n_steps=true"]),
    case("run-set-unknown", RUN + ["--set", "nope=1"]),
    case("run-artifacts-unknown", RUN + ["--artifacts", "huge"]),
    case("run-out-is-a-file", RUN, files={"r": "x"}),
    case("run-out-under-a-file", RUN[:-1] + ["f/r"], files={"f": "x"}),
    case("run-out-empty", RUN[:-1] + [""]),
    case("run-out-holds-another-config", RUN, files={"r/config.json": json.dumps({"hash": "0" * 16})}),
    case("run-unknown-flag", RUN + ["--stepz", "3"]),
    # -- collect ----------------------------------------------------------------------------------------------
    case("collect-episodes-0", COLLECT[:-1] + ["0"]),
    case("collect-episodes-2**64", COLLECT[:-1] + [str(2**64)]),
    case("collect-seed-negative", COLLECT + ["--seed", "-1"]),
    case("collect-workers-0", COLLECT + ["--workers", "0"]),
    case("collect-noise-nan", COLLECT + ["--noise", "nan"]),
    case("collect-noise-period-0", COLLECT + ["--noise-period", "0"]),
    case("collect-task-without-demonstrators", ["collect", "fetch-push-stock", "--episodes", "2"]),
    case("collect-out-is-a-directory", COLLECT + ["--out", "d"], dirs=("d",)),
    case("collect-out-under-a-file", COLLECT + ["--out", "f/d.hdf5"], files={"f": "x"}),
    case("collect-out-empty-file", COLLECT + ["--out", "d.hdf5"], files={"d.hdf5": ""}),
    case("collect-cache-is-a-file", COLLECT + ["--cache", "c"], files={"c": "x"}),
    # -- train-skills -----------------------------------------------------------------------------------------
    case("train-dataset-missing", ["train-skills", "nope.hdf5"]),
    case("train-dataset-empty-file", ["train-skills", "e.hdf5"], files={"e.hdf5": ""}),
    case("train-dataset-garbage", ["train-skills", "e.hdf5"], files={"e.hdf5": "garbage" * 40}),
    case("train-set-lr-nan", ["train-skills", "e.hdf5", "--set", "lr=nan"], files={"e.hdf5": ""}),
    case("train-set-unknown", ["train-skills", "e.hdf5", "--set", "nope=1"], files={"e.hdf5": ""}),
    case("train-config-unknown", ["train-skills", "e.hdf5", "--config", "nosuch"], files={"e.hdf5": ""}),
    case("train-threads-0", ["train-skills", "e.hdf5", "--threads", "0"], files={"e.hdf5": ""}),
    # -- skills-eval ------------------------------------------------------------------------------------------
    case("eval-model-missing", ["skills-eval", "nope.pt", "--task", "fetch-slippery-push"]),
    case("eval-model-empty-file", ["skills-eval", "m.pt", "--task", "fetch-slippery-push"], files={"m.pt": ""}),
    case("eval-model-garbage", ["skills-eval", "m.pt", "--task", "fetch-slippery-push"], files={"m.pt": "x" * 99}),
    case("eval-object-unknown", EVAL + ["--object", "nosuch"]),
    case("eval-out-is-a-directory", EVAL + ["--out", "o"], dirs=("o",)),
    case("eval-out-under-a-file", EVAL + ["--out", "f/o.json"], files={"f": "x"}),
    case("eval-samples-0", EVAL + ["--samples", "0"]),
    case("eval-threshold-inf", EVAL + ["--threshold", "inf"]),
    case("eval-threshold-0", EVAL + ["--threshold", "0"]),
    case("eval-dataset-garbage", EVAL + ["--dataset", "g.hdf5"], files={"g.hdf5": "garbage"}),
    # -- bench, tasks, the parser itself ----------------------------------------------------------------------
    case("bench-steps-0", ["bench", "env", "--steps", "0"]),
    case("bench-steps-negative", ["bench", "env", "--steps", "-10"]),
    case("bench-rounds-0", ["bench", "env", "--rounds", "0"]),
    case("bench-task-unknown", ["bench", "env", "--task", "nosuch"]),
    case("bench-without-what", ["bench"]),
    case("tasks-suite-unknown", ["tasks", "--suite", "nosuchsuite"]),
    case("tasks-role-unknown", ["tasks", "--role", "nosuch"]),
    case("verb-unknown", ["nosuchverb"]),
]


@pytest.fixture(scope="module")
def fixtures(tmp_path_factory) -> Path:
    """An untrained skill model that fits fetch-slippery-push (skills-eval cases get past loading it)."""
    from reskill_bench.reskill.skill_config import get_config
    from reskill_bench.reskill.model import SkillModel, save_skill_model

    fix = tmp_path_factory.mktemp("fixtures")
    save_skill_model(SkillModel(get_config("paper"), 28, 4), fix / "model.pt")
    return fix


def snapshot(d: Path) -> dict[str, tuple]:
    return {str(p.relative_to(d)): (p.stat().st_size, p.stat().st_mtime_ns) for p in d.rglob("*")}


@pytest.fixture
def scratch(tmp_path, monkeypatch):
    """cwd, HOME and caches inside ``scratch/``; TMPDIR in ``tmp/`` (must stay empty); ``outside/`` must
    stay as it is. Yields a function checking both after a call."""
    root, tmp, outside = tmp_path / "scratch", tmp_path / "tmp", tmp_path / "outside"
    for d in (root, tmp, outside):
        d.mkdir()
    (outside / "keep.txt").write_text("keep\n")
    monkeypatch.chdir(root)
    for k, v in {"HOME": root, "XDG_CACHE_HOME": root / ".xdg-cache", "RESKILL_BENCH_CACHE": root / "cache",
                 "TMPDIR": tmp}.items():
        monkeypatch.setenv(k, str(v))
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.delenv("TORCHINDUCTOR_CACHE_DIR", raising=False)  # main() sets it; undone after the test
    monkeypatch.setattr(tempfile, "tempdir", None)
    before = snapshot(outside)

    def untouched() -> None:
        assert not list(tmp.iterdir()), f"created in TMPDIR: {sorted(p.name for p in tmp.iterdir())}"
        assert snapshot(outside) == before, "changed outside the scratch directory"

    yield root, untouched


@pytest.mark.parametrize("bad", CASES)
def test_malformed_input_is_one_line_and_exit_2(bad, scratch, fixtures, capsys):
    root, untouched = scratch
    for rel, content in bad["files"].items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        (p.write_bytes if isinstance(content, bytes) else p.write_text)(content)
    for rel in bad.get("dirs", ()):
        (root / rel).mkdir(parents=True)
    argv = [a.replace("{FIX}", str(fixtures)) for a in bad["argv"]]
    code = main(argv)
    out, err = capsys.readouterr()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2, (code, err[-2000:])
    assert len(lines) == 1, err[-2000:]
    assert lines[0].startswith("reskill-bench") and "error" in lines[0], lines
    assert "Traceback" not in out + err
    untouched()


def test_at_least_sixty_cases():
    assert len(CASES) >= 60


# ---------------------------------------------------------------------------------------------------
# the sweep lock and the CPU check (no Ray is started: every sweep here has nothing to run or fails first)
# ---------------------------------------------------------------------------------------------------
def _complete_sweep(root: Path) -> tuple[Path, Path]:
    """A spec whose every trial is already complete in ``res/``: a sweep on it runs nothing (no Ray)."""
    from reskill_bench.sweep.spec import expand, load_spec

    path = root / "s.yaml"
    path.write_text(spec())
    out = root / "res"
    for t in expand(load_spec(path)[0]):
        run = out / t.run_path
        run.mkdir(parents=True)
        (run / "config.json").write_text(json.dumps({"hash": t.config_hash}))
        (run / "summary.json").write_text(json.dumps({"status": "complete"}))
    return path, out


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_second_sweep_on_the_same_out_is_refused(scratch, capsys):
    root, untouched = scratch
    path, out = _complete_sweep(root)
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        lock = out / ".sweep.lock"
        lock.write_text(json.dumps({"pid": holder.pid, "host": socket.gethostname(), "started": "now"}))
        assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "another sweep is running" in err[0] and f"pid {holder.pid}" in err[0], err
        assert json.loads(lock.read_text())["pid"] == holder.pid  # the holder's lock is left alone
        assert not (out / "sweep.yaml").exists()  # nothing was written
    finally:
        holder.kill()
        holder.wait()
    untouched()


def test_stale_lock_is_taken_over_and_released(scratch, capsys):
    root, untouched = scratch
    path, out = _complete_sweep(root)
    lock = out / ".sweep.lock"
    lock.write_text(json.dumps({"pid": _dead_pid(), "host": socket.gethostname(), "started": "then"}))
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 0
    captured = capsys.readouterr()
    assert "taking it over" in captured.err and "1 already complete" in captured.out
    assert not lock.exists()  # released on the way out
    untouched()


def test_lock_is_released_on_error_and_interrupt(tmp_path):
    from reskill_bench.lock import sweep_lock

    for exc in (RuntimeError("boom"), KeyboardInterrupt()):
        with pytest.raises(type(exc)):
            with sweep_lock(tmp_path):
                assert json.loads((tmp_path / ".sweep.lock").read_text())["pid"] == os.getpid()
                raise exc
        assert not (tmp_path / ".sweep.lock").exists()
    assert list(tmp_path.iterdir()) == []  # no temp file left either


def test_cpus_per_trial_above_the_machine_fails_before_anything(scratch, capsys, monkeypatch):
    import reskill_bench.sweep.driver as driver

    root, untouched = scratch
    (root / "s.yaml").write_text(spec() + "resources: {cpus_per_trial: 4}\n")
    monkeypatch.setattr(driver.os, "cpu_count", lambda: 2)
    monkeypatch.setattr(driver, "_start_ray", lambda *a: pytest.fail("Ray must not start"))
    assert main(["sweep", "s.yaml", "--out", "res", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cpus_per_trial is 4" in err[0] and "has 2 CPUs" in err[0], err
    assert not (root / "res").exists()
    untouched()


def test_cpus_per_trial_above_the_cluster_fails_before_submitting(tmp_path, monkeypatch):
    """On an existing cluster the check reads ``ray.cluster_resources()``; a stub stands in for Ray."""
    import reskill_bench.sweep.driver as driver
    from reskill_bench.errors import UserError
    from reskill_bench.sweep.spec import load_spec

    class FakeRay:
        shut = False

        def cluster_resources(self):
            return {"CPU": 3.0}

        def remote(self, *a, **k):
            pytest.fail("nothing may be submitted")

        def shutdown(self):
            FakeRay.shut = True

    (tmp_path / "s.yaml").write_text(spec() + "resources: {cpus_per_trial: 8}\n")
    sweep, _ = load_spec(tmp_path / "s.yaml")
    monkeypatch.setattr(driver, "_start_ray", lambda address, threads: (FakeRay(), True))
    with pytest.raises(UserError, match=r"cpus_per_trial is 8 but the Ray cluster has 3 CPUs"):
        driver.run_sweep(sweep, tmp_path / "res", address="10.0.0.1:6379", progress=False, log=lambda m: None)
    assert FakeRay.shut and not (tmp_path / "res" / ".sweep.lock").exists()


# ---------------------------------------------------------------------------------------------------
# files: the umask, a full disk, the store's debris, one cache root, SB3's temp directories
# ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("umask", [0o022, 0o027, 0o002])
def test_written_files_and_artifacts_follow_the_umask(tmp_path, umask):
    from reskill_bench.io import atomic_write_json
    from reskill_bench.store import ArtifactStore

    old = os.umask(umask)
    try:
        atomic_write_json(tmp_path / "a.json", {"x": 1})
        art = ArtifactStore(tmp_path / "cache").build("thing", {"k": 1}, lambda d: (d / "f").write_text("y") and None)
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "a.json").stat().st_mode) == 0o666 & ~umask
    assert stat.S_IMODE(art.stat().st_mode) == 0o777 & ~umask
    assert stat.S_IMODE((art / "ARTIFACT.json").stat().st_mode) == 0o666 & ~umask


def test_full_disk_leaves_no_partial_file_and_the_old_one_intact(tmp_path, monkeypatch):
    from reskill_bench.io import atomic_write_json

    target = tmp_path / "summary.json"
    atomic_write_json(target, {"status": "complete"})

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OSError) as info:
        atomic_write_json(target, {"status": "overwritten"})
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(target)
    assert json.loads(target.read_text()) == {"status": "complete"}
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_full_disk_at_the_command_line_is_one_line(scratch, capsys, monkeypatch):
    """A sweep with nothing to run still writes sweep.yaml: on a full disk that is one line naming the
    file and ENOSPC, exit 2, no temp file, the lock released."""
    root, untouched = scratch
    path, out = _complete_sweep(root)
    real_fsync = os.fsync

    def full(fd):  # the disk fills up under --out: the data never reaches it
        if os.readlink(f"/proc/self/fd/{fd}").startswith(str(out)):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_fsync(fd)

    monkeypatch.setattr(os, "fsync", full)
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sweep.yaml" in err[0] and "ENOSPC" in err[0], err
    assert sorted(p.name for p in out.iterdir()) == ["runs"]  # no sweep.yaml, no temp file, no lock
    untouched()


def test_stale_store_temp_dirs_are_removed_when_the_store_opens(tmp_path):
    from reskill_bench.store import STALE_TMP_AGE_S, ArtifactStore

    host = socket.gethostname()
    kind = tmp_path / "dataset"
    kind.mkdir()
    dead = kind / f".abc.tmp-{_dead_pid()}@{host}-x1"  # this host, builder gone: debris
    live = kind / f".abc.tmp-{os.getpid()}@{host}-x2"  # this host, builder alive: a build in progress
    other = kind / f".abc.tmp-{_dead_pid()}@elsewhere.example-x3"  # another host: cannot tell, recent
    old = kind / f".abc.tmp-{os.getpid()}@elsewhere.example-x4"  # another host, untouched for over a week
    partial = kind / ".abc.partial"  # a resumable build's finished steps: never debris
    for d in (dead, live, other, old, partial):
        d.mkdir()
    week = STALE_TMP_AGE_S + 60
    os.utime(old, (os.stat(old).st_atime - week, os.stat(old).st_mtime - week))
    ArtifactStore(tmp_path)
    assert sorted(p.name for p in kind.iterdir()) == sorted(p.name for p in (live, other, partial))


def test_one_cache_root(monkeypatch, tmp_path):
    from reskill_bench.runner import default_cache_dir
    from reskill_bench.store import default_root

    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    for env, expected in [({"RESKILL_BENCH_CACHE": str(tmp_path / "c")}, tmp_path / "c"),
                          ({"XDG_CACHE_HOME": str(tmp_path / "x")}, tmp_path / "x" / "reskill-bench"),
                          ({"XDG_CACHE_HOME": "relative"}, tmp_path / "home" / ".cache" / "reskill-bench"),
                          ({}, tmp_path / "home" / ".cache" / "reskill-bench")]:
        monkeypatch.delenv("RESKILL_BENCH_CACHE", raising=False)
        monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
        for k, v in env.items():
            monkeypatch.setenv(k, v)
        assert default_root() == default_cache_dir() == expected


def test_sb3_learning_makes_no_temp_directory(scratch):
    from reskill_bench.runner import TrialConfig, resolve_config

    _, untouched = scratch
    trial = TrialConfig(task="fetch-slippery-push", method="ppo", env_steps=64, eval_every=64,
                        settings={"n_steps": 32, "batch_size": 32, "n_epochs": 1, "net_arch": [8]})
    task, method, config, _ = resolve_config(trial)
    agent = method.build_agent(task, config, 0, {}, task.make)
    agent.learn(64)
    assert agent.env_steps >= 64 and "loss" in agent.metrics()
    import shutil

    for d in Path(tempfile.gettempdir()).glob("torchinductor_*"):  # torch's compiler cache, not SB3's debris
        shutil.rmtree(d)
    untouched()


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads and writes whatever the mode bits say")
def test_unreadable_spec_and_unwritable_out(scratch, capsys):
    root, untouched = scratch
    (root / "s.yaml").write_text(spec())
    (root / "s.yaml").chmod(0)
    assert main(["sweep", "s.yaml", "--out", "res"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    (root / "s.yaml").chmod(0o644)
    (root / "ro").mkdir()
    (root / "ro").chmod(0o555)
    assert main(["sweep", "s.yaml", "--out", "ro/res"]) == 2
    assert "not writable" in capsys.readouterr().err
    untouched()
