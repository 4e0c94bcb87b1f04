"""The trial runner: one (task, method, seed) trained and evaluated into a run directory.

Method-agnostic: it builds the task, resolves the method's artifacts through the store (building what is
missing), then alternates ``agent.learn(...)`` with evaluations every ``eval_every`` env steps on a separate
env with fixed evaluation seeds and deterministic actions. It writes this run directory::

    config.json      resolved trial config and its content hash
    metrics.csv      one row per evaluation (env_steps, wall_s, success_rate, return_mean, ...)
    summary.json     status (complete/failed), final figures
    provenance.json  git commit and dirty flag, package versions, host, CPU model, start and end times
    tb/              TensorBoard logs
    .run.lock        while it runs: one run at a time on a run directory (see :mod:`reskill_bench.lock`)

A checkpoint (agent state, step count, the metrics rows so far) is written atomically after evaluations into
the cache, outside the run directory; a killed run restarted with the same arguments resumes from it and
rewrites metrics.csv from the checkpoint's rows, so no evaluation row is duplicated or missing. A completed
run invoked again does nothing.
"""

from __future__ import annotations

import io
import os
import platform
import socket
import subprocess
import sys
import time
import traceback
from collections.abc import Callable, Mapping
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import torch

from reskill_bench.errors import UserError
from reskill_bench.io import atomic_write_bytes, atomic_write_csv, atomic_write_json, atomic_write_text, read_json
# The trial's config and its building live in reskill_bench.trial; re-exported here, where callers have long
# found them.
from reskill_bench.trial import (ResolvedTrial, TrialConfig, build, checkpoint_path, content_hash,  # noqa: F401
                                 default_cache_dir, load_checkpoint, resolve, resolve_artifacts, resolve_config,
                                 seed_everything)

EVAL_SEED_BASE = 1_000_000  # evaluation episodes use seeds EVAL_SEED_BASE + i, disjoint from training seeds
METRIC_COLUMNS = ("env_steps", "wall_s", "success_rate", "return_mean", "episode_length", "eval_episodes",
                  "steps_per_s")


def evaluate(agent, env, episodes: int, seed_base: int = EVAL_SEED_BASE) -> dict[str, float]:
    """``episodes`` episodes with fixed seeds and deterministic actions; success is ``is_success`` at the last step."""
    successes, returns, lengths = [], [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed_base + i)
        agent.reset_episode()
        done, ret, n, info = False, 0.0, 0, {}
        while not done:
            obs, reward, terminated, truncated, info = env.step(agent.act(obs, deterministic=True))
            ret += float(reward)
            n += 1
            done = terminated or truncated
        successes.append(float(info.get("is_success", False)))
        returns.append(ret)
        lengths.append(n)
    return {"success_rate": float(np.mean(successes)), "return_mean": float(np.mean(returns)),
            "episode_length": float(np.mean(lengths)), "eval_episodes": episodes}


def cpu_model() -> str:
    """The CPU's model name, or ``platform.processor()`` where /proc/cpuinfo has none (not Linux, some ARM).

    Recorded because a policy network's evaluation can differ by last-bit float differences between CPUs,
    which a closed loop on contact-rich physics can turn into a different success count (docs/methods.md).
    """
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def git_state(src: Path) -> tuple[str | None, bool | None]:
    """``(commit, dirty)`` of the git checkout at ``src`` (``(None, None)`` outside one, or without git).

    Read with ``--no-optional-locks``: a plain ``git status`` refreshes the index and so takes
    ``.git/index.lock`` for a moment, which fails a concurrent run's (or the user's own) git command.
    ``dirty`` speaks of the code: tracked files under ``results/`` are a sweep's own output (resuming a
    committed sweep rewrites them, and moves a stale run to ``superseded/``), so they are left out."""
    git = ["git", "--no-optional-locks", "-C", str(src)]
    commit, dirty = None, None
    try:
        commit = subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=10).stdout.strip() or None
        if commit:
            dirty = bool(subprocess.run([*git, "status", "--porcelain", "--untracked-files=no", "--", ".",
                                         ":(exclude)results"],
                                        capture_output=True, text=True, timeout=10).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        pass
    return commit, dirty


#: the most of a dirty tree's diff that provenance.json keeps (a larger one is cut, and says so)
MAX_DIFF_CHARS = 200_000


def git_diff(src: Path) -> str:
    """The uncommitted changes to tracked code at ``src`` (``git diff HEAD``, ``results/`` left out as in
    :func:`git_state`), cut to :data:`MAX_DIFF_CHARS`; empty outside a checkout or without git."""
    try:
        diff = subprocess.run(["git", "--no-optional-locks", "-C", str(src), "diff", "HEAD", "--", ".",
                               ":(exclude)results"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        return ""
    if len(diff) > MAX_DIFF_CHARS:
        diff = diff[:MAX_DIFF_CHARS] + f"\n[... cut: the diff is {len(diff)} characters]\n"
    return diff


def warn_if_dirty(what: str, prov: Mapping[str, Any] | None = None) -> bool:
    """Say on stderr, in one line, that ``what`` runs on uncommitted code (True if it does); ``prov``: a
    :func:`provenance` already read."""
    src = Path(__file__).resolve().parent.parent
    commit, dirty = (prov["git_commit"], prov["git_dirty"]) if prov is not None else git_state(src)
    if dirty:
        print(f"reskill-bench: warning: {what} runs on uncommitted changes to {src} (at {str(commit)[:10]}): an "
              f"experiment, not a result; provenance.json records the diff", file=sys.stderr)
    return bool(dirty)


def provenance() -> dict[str, Any]:
    """Where and with what a run was produced (with the diff of a dirty tree)."""
    src = Path(__file__).resolve().parent.parent
    commit, dirty = git_state(src)
    from importlib import metadata

    versions = {}
    for pkg in ("reskill-bench", "torch", "numpy", "mujoco", "gymnasium", "gymnasium-robotics", "stable-baselines3",
                "ray", "zuko", "pandas"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    prov = {"git_commit": commit, "git_dirty": dirty, "versions": versions, "python": sys.version.split()[0],
            "host": socket.gethostname(), "platform": platform.platform(), "cpu": cpu_model(),
            "torch_threads": torch.get_num_threads()}
    if dirty:
        prov["git_diff"] = git_diff(src)
    return prov


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


class RunDir:
    """The files of one run directory."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.config = self.path / "config.json"
        self.metrics = self.path / "metrics.csv"
        self.summary = self.path / "summary.json"
        self.provenance = self.path / "provenance.json"
        self.error = self.path / "error.txt"

    def status(self) -> str | None:
        if not self.summary.exists():
            return None
        try:
            summary = read_json(self.summary)
        except (OSError, ValueError):
            return None
        return summary.get("status") if isinstance(summary, dict) else None


def run_trial(trial: TrialConfig, out_dir: str | os.PathLike, *, store=None, cache_dir: Path | None = None,
              progress: bool = True, torch_threads: int | None = 1,
              on_eval: Callable[[dict[str, Any]], None] | None = None,
              lock_owner: str | None = None) -> dict[str, Any]:
    """Train and evaluate one trial into ``out_dir``; returns its summary.

    Resumes from the trial's checkpoint if there is one; a trial already complete with the same config is
    not run again. ``out_dir`` holding a different config is a UserError (nothing is overwritten). While it
    works the run holds ``<out_dir>/.run.lock`` (:func:`reskill_bench.lock.run_lock`): a second run on the
    same directory refuses with one line (:class:`~reskill_bench.lock.LockHeld`), a lock left by a killed
    run is taken over. ``lock_owner`` is a sweep's (see :mod:`reskill_bench.lock`). A complete run is
    reported without taking the lock, so a finished, read-only run directory can be asked again.
    """
    from reskill_bench.lock import run_lock

    if torch_threads:
        torch.set_num_threads(torch_threads)
    resolved_trial = resolve(trial)
    resolved = resolved_trial.resolved
    run = RunDir(Path(out_dir))
    done = _already_complete(run, resolved, progress)
    if done is not None:
        return done
    run.path.mkdir(parents=True, exist_ok=True)
    with run_lock(run.path, owner=lock_owner):
        done = _already_complete(run, resolved, progress)  # another run may have finished it meanwhile
        if done is not None:
            return done
        atomic_write_json(run.config, resolved)

        started = _now()
        prov = provenance()
        prov["started"] = started
        atomic_write_json(run.provenance, prov)
        try:
            summary = _train(resolved_trial, run, store=store, cache_dir=cache_dir, progress=progress,
                             on_eval=on_eval)
        except (UserError, KeyboardInterrupt):
            raise
        except Exception as exc:
            _record_failed(run, exc, resolved["hash"])
            if isinstance(exc, OSError) and exc.filename is None:
                exc.filename = str(run.path)  # TensorBoard's writes fail without naming their file
            raise
        prov["ended"] = _now()
        atomic_write_json(run.provenance, prov)
    return summary


def _already_complete(run: RunDir, resolved: Mapping[str, Any], progress: bool) -> dict[str, Any] | None:
    """The summary of a complete run of this config in ``run`` (marked ``skipped``), or None when there is
    none yet; a run directory of another config (or an unreadable one) is a UserError."""
    if not run.config.exists():
        return None
    try:
        old = read_json(run.config)
    except (OSError, ValueError):
        raise UserError(f"{run.config} is unreadable; move the run directory away to start over") from None
    if not isinstance(old, dict) or old.get("hash") != resolved["hash"]:
        other = old.get("hash") if isinstance(old, dict) else None
        raise UserError(f"{run.path} holds a run of another config (hash {other}, this one "
                        f"{resolved['hash']}); choose another --out")
    if run.status() != "complete":
        return None
    summary = read_json(run.summary)
    summary["skipped"] = True
    if progress:
        print(f"{run.path}: already complete ({summary.get('final_success_rate')}); nothing to do")
    return summary


def _record_failed(run: RunDir, exc: BaseException, config_hash: str) -> None:
    """The failed run's traceback and summary, best effort: when the disk is full or read-only these writes
    fail too, and the original error is the one to report (nothing complete is touched either way)."""
    try:
        atomic_write_text(run.error, traceback.format_exc())
        atomic_write_json(run.summary, {"status": "failed", "error": f"{type(exc).__name__}: {exc}",
                                        "config_hash": config_hash})
    except OSError:
        pass


def _value_targets(row: dict[str, Any]) -> dict[str, float]:
    """The largest value targets an agent logged in a metrics row (``<level>/return_target_max|peak``)."""
    return {k: float(v) for k, v in row.items()
            if k.endswith(("return_target_max", "return_target_peak")) and isinstance(v, (int, float))}


def _train(resolved_trial: ResolvedTrial, run: RunDir, *, store, cache_dir: Path | None, progress: bool,
           on_eval: Callable[[dict[str, Any]], None] | None) -> dict[str, Any]:
    from tqdm import tqdm

    trial, task, method, resolved = (resolved_trial.config, resolved_trial.task, resolved_trial.method,
                                     resolved_trial.resolved)
    built = build(resolved_trial, store)
    agent, artifacts = built.agent, built.artifacts
    eval_env = task.make()

    ckpt_file = resolved_trial.checkpoint_path(run.path, cache_dir)
    rows: list[dict[str, Any]] = []
    steps, wall = 0, 0.0
    if ckpt_file.exists():
        ckpt = load_checkpoint(ckpt_file, resolved["hash"])
        agent.load_state_dict(ckpt["agent"])
        steps, wall, rows = int(ckpt["env_steps"]), float(ckpt["wall_s"]), list(ckpt["rows"])
        atomic_write_csv(run.metrics, rows, METRIC_COLUMNS)  # drop rows written after the checkpoint
        print(f"{run.path}: resuming at {steps} env steps from {ckpt_file}", file=sys.stderr)
    warn_if_dirty(str(run.path))  # here, once nothing refuses the trial any more: a refusal stays one line

    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(str(run.path / "tb"), purge_step=steps if steps else None)

    warned: set[str] = set()
    bound = float(task.horizon) * task.max_step_reward  # the largest achievable (undiscounted) return

    def check_targets(row: dict[str, Any]) -> None:
        for k, v in _value_targets(row).items():
            level = k.split("/")[0]
            if v > bound and level not in warned:
                warned.add(level)
                print(f"{run.path}: warning: {k} = {v:.4g} exceeds the largest achievable return of "
                      f"{task.name} ({bound:g}): the {level} critic's targets are not bounded", file=sys.stderr)

    def record(row: dict[str, Any]) -> None:
        check_targets(row)
        rows.append(row)
        atomic_write_csv(run.metrics, rows, METRIC_COLUMNS)
        for k, v in row.items():
            if k != "env_steps" and isinstance(v, (int, float)):
                writer.add_scalar(k, v, row["env_steps"])
        if on_eval:
            on_eval(row)

    def save_checkpoint() -> None:
        buf = io.BytesIO()
        torch.save({"config_hash": resolved["hash"], "env_steps": steps, "wall_s": wall, "rows": rows,
                    "agent": agent.state_dict()}, buf)
        atomic_write_bytes(ckpt_file, buf.getvalue())

    def eval_row(steps_per_s: float | None) -> dict[str, Any]:
        row = {"env_steps": steps, "wall_s": round(wall, 3), **evaluate(agent, eval_env, trial.eval_episodes)}
        row["steps_per_s"] = round(steps_per_s, 1) if steps_per_s else ""
        row.update({k: v for k, v in agent.metrics().items() if k not in row})
        return row

    if not rows:
        record(eval_row(None))
    total = 0 if method.evaluation_only else trial.env_steps
    bar = tqdm(total=trial.env_steps, initial=steps, unit="step", disable=not progress, dynamic_ncols=True,
               desc=f"{task.name}/{trial.method}/seed-{trial.seed}")
    n_evals = len(rows)
    while steps < total:
        chunk = min(trial.eval_every - steps % trial.eval_every, total - steps)
        t0 = time.perf_counter()
        done_before = steps

        def callback(total_steps: int) -> bool:  # agents report their total env steps so far
            bar.update(max(0, min(total_steps, trial.env_steps) - bar.n))
            return True

        agent.learn(chunk, callback)
        dt = time.perf_counter() - t0
        # Agents that train in whole rollouts may overshoot the chunk; they report their true count.
        steps = int(agent.env_steps)
        wall += dt
        bar.update(steps - bar.n)
        record(eval_row((steps - done_before) / dt if dt > 0 else None))
        n_evals += 1
        bar.set_postfix(success=f"{rows[-1]['success_rate']:.2f}")
        if n_evals % trial.checkpoint_every == 0 or steps >= total:
            save_checkpoint()
    bar.close()
    writer.flush()  # raises a write error of TensorBoard's background thread (close() would drop it)
    writer.close()
    last = rows[-1]
    summary = {
        "status": "complete", "config_hash": resolved["hash"], "env_steps": steps, "wall_s": round(wall, 3),
        "final_success_rate": last["success_rate"], "final_return_mean": last["return_mean"],
        "evaluations": len(rows), "artifacts": {k: str(v) for k, v in artifacts.items()},
        "artifact_versions": {k: spec.version for k, spec in resolved_trial.artifacts().items()},
    }
    for key in ("meaningful_skill_ratio",):
        if key in last:
            summary[key] = last[key]
    peaks = [v for r in rows for v in _value_targets(r).values()]
    if peaks:
        summary["value_target_peak"] = max(peaks)
        summary["max_achievable_return"] = bound
    atomic_write_json(run.summary, summary)
    return summary
