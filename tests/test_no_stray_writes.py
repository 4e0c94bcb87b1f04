"""`run`, `report` and `render` write nothing outside --out, the harness's cache and TMPDIR: each runs as a
subprocess under a fresh, empty HOME (XDG variables unset), which must stay empty; and provenance reads git
without taking its index lock."""

from __future__ import annotations

import ctypes.util
import json
import os
import pwd
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_report import make_sweep

from reskill_bench.render import keep_shader_caches_in
from reskill_bench.runner import git_state

PPO_FAST = {"n_steps": 256, "batch_size": 64, "n_epochs": 1, "net_arch": [16, 16]}


def listing(d: Path) -> list[str]:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*")) if d.is_dir() else []


@pytest.fixture
def fresh(tmp_path):
    """``(env, work, cache, check)``: an environment whose HOME is a new empty directory, the cache and TMPDIR
    in tmp_path, the cwd ``work/``; ``check()`` asserts HOME is still empty."""
    home, work, cache, tmp = (tmp_path / n for n in ("home", "work", "cache", "tmp"))
    for d in (home, work, tmp):
        d.mkdir()
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("XDG_", "MPLCONFIGDIR", "MESA_", "__GL_", "TORCHINDUCTOR_"))}
    env.update(HOME=str(home), RESKILL_BENCH_CACHE=str(cache), TMPDIR=str(tmp), OMP_NUM_THREADS="1")

    def check() -> None:
        assert listing(home) == [], f"written under HOME: {listing(home)}"

    return env, work, cache, check


def cli(env: dict, cwd: Path, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    done = subprocess.run([sys.executable, "-m", "reskill_bench.cli", *args], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stderr[-2000:]
    return done


def test_run_writes_only_its_directory_and_the_cache(fresh):
    env, work, cache, check = fresh
    argv = ["run", "--method", "ppo", "--task", "fetch-slippery-push", "--steps", "256", "--eval-every", "256",
            "--eval-episodes", "1", "--out", "r", "--quiet"]
    for k, v in PPO_FAST.items():
        argv += ["--set", f"{k}={json.dumps(v)}"]
    cli(env, work, *argv)
    check()
    assert listing(work)[0] == "r" and all(p.startswith("r") for p in listing(work))
    assert json.loads((work / "r" / "provenance.json").read_text())["git_commit"]  # git was asked
    assert (cache / "checkpoints").is_dir()


def test_report_with_plots_writes_only_its_out(fresh):
    env, work, cache, check = fresh
    sweep = make_sweep(work / "synth")
    before = set(listing(work))
    cli(env, work, "report", str(sweep), "--out", "rep", "--reps", "20")
    check()
    assert {p for p in set(listing(work)) - before if not p.startswith("rep")} == set()
    assert (work / "rep" / "plots").is_dir()
    assert (cache / "matplotlib").is_dir()  # its config and font cache, where it would use ~/.config


@pytest.mark.skipif(ctypes.util.find_library("OSMesa") is None, reason="OSMesa (libosmesa6) is not installed")
def test_render_writes_only_its_video_and_the_cache(fresh):
    """Mesa writes its shader cache under the login account's home (the password database's, not $HOME)
    unless told otherwise: it must go to the harness's cache."""
    env, work, cache, check = fresh
    login_cache = Path(pwd.getpwuid(os.getuid()).pw_dir) / ".cache" / "mesa_shader_cache"
    login_before = listing(login_cache)
    env["MUJOCO_GL"] = "osmesa"
    cli(env, work, "render", "--method", "scripted", "--task", "fetch-push-control", "--episodes", "1",
        "--size", "32", "--out", "v.gif", "--no-progress")
    check()
    assert listing(work) == ["v.gif"]
    assert listing(login_cache) == login_before
    assert listing(cache / "mesa_shader_cache")  # Mesa cached its shaders here instead


def test_shader_caches_follow_the_user_where_set(tmp_path):
    env: dict[str, str] = {}
    keep_shader_caches_in(tmp_path / "c", env)
    assert env["MESA_SHADER_CACHE_DIR"] == env["MESA_GLSL_CACHE_DIR"] == str(tmp_path / "c" / "mesa_shader_cache")
    assert env["__GL_SHADER_DISK_CACHE_PATH"] == str(tmp_path / "c" / "nvidia_shader_cache")
    assert (tmp_path / "c" / "mesa_shader_cache").is_dir()  # Mesa does not make a missing parent
    mine = {"MESA_SHADER_CACHE_DISABLE": "true", "__GL_SHADER_DISK_CACHE": "0"}
    env = dict(mine)
    keep_shader_caches_in(tmp_path / "c", env)
    assert env == mine
    blocked = tmp_path / "file"
    blocked.write_text("")
    env = {}
    keep_shader_caches_in(blocked, env)  # cannot make the directory: the caches are off instead
    assert env["MESA_SHADER_CACHE_DISABLE"] == "true" and env["__GL_SHADER_DISK_CACHE"] == "0"


def test_provenance_reads_git_without_its_index_lock(tmp_path):
    """A plain `git status` in a checkout whose files' stat data changed rewrites .git/index (taking
    .git/index.lock to do so); the runner's must leave it alone."""
    repo = tmp_path / "repo"
    repo.mkdir()
    git = ["git", "-C", str(repo), "-c", "user.email=t@t", "-c", "user.name=t"]
    for args in (["init", "-q"], ["add", "f"], ["commit", "-qm", "x"]):
        if args[0] == "add":
            (repo / "f").write_text("a\n")
        subprocess.run([*git, *args], check=True, capture_output=True)
    index = repo / ".git" / "index"
    old = time.time() - 100
    os.utime(index, (old, old))
    os.utime(repo / "f", (old + 50, old + 50))  # same content, newer stat data than the index records
    stamp = index.stat().st_mtime_ns
    commit, dirty = git_state(repo)
    assert commit and dirty is False
    assert index.stat().st_mtime_ns == stamp
    subprocess.run(["git", "-C", str(repo), "status", "--porcelain"], check=True, capture_output=True)
    assert index.stat().st_mtime_ns != stamp  # the control: without the option git writes it


def test_provenance_dirty_speaks_of_code_not_of_results(tmp_path):
    """A resumed committed sweep rewrites tracked files under results/ (and moves stale runs): that leaves
    the code clean; a changed source file does not."""
    repo = tmp_path / "repo"
    (repo / "results").mkdir(parents=True)
    (repo / "code.py").write_text("x = 1\n")
    (repo / "results" / "metrics.csv").write_text("0,0.0\n")
    git = ["git", "-C", str(repo), "-c", "user.email=t@t", "-c", "user.name=t"]
    for args in (["init", "-q"], ["add", "."], ["commit", "-qm", "x"]):
        subprocess.run([*git, *args], check=True, capture_output=True)
    (repo / "results" / "metrics.csv").unlink()
    assert git_state(repo)[1] is False
    (repo / "code.py").write_text("x = 2\n")
    assert git_state(repo)[1] is True
