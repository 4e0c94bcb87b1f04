"""Running a sweep on Ray: artifacts first (each built once), then the trials, resumably.

Local by default (an embedded Ray started for the sweep and stopped after it, with a
:mod:`~reskill_bench.sweep.reaper` that ends its processes when the driver ends, even by ``kill -9``);
``address`` runs on an existing cluster (``ray start --head``), which is left alone. On several nodes the
results directory and the artifact cache (``$RESKILL_BENCH_CACHE``) must be on storage every node sees:
workers write there directly.

One sweep at a time holds a results directory (``<out>/.sweep.lock``, see :mod:`reskill_bench.lock`): a
second sweep on it refuses. Each trial holds its run directory's ``.run.lock`` as any run does; the
attempts of one trial pass it on (even from node to node), and a trial whose run directory another live
process holds (a ``reskill-bench run`` on it) is reported failed without being retried or written to. A
``resources.cpus_per_trial`` larger than the cluster's CPUs is refused before any trial is submitted (Ray
would otherwise wait for ever for a node that large).

What a re-run does, trial by trial: a complete trial whose config hash is unchanged is skipped; one whose
config changed, or that was trained on an artifact the current code would build differently (a BC policy
whose recipe changed, say: the trial's config does not hold it, ``summary.json`` records its key), is moved
to ``superseded/`` (nothing is deleted) and runs afresh; an incomplete one resumes
from its checkpoint. A trial that raises, or whose worker process dies, is run again up to
``resources.max_retries`` times (resuming from its checkpoint), then recorded as failed with its error.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from reskill_bench.errors import UserError
from reskill_bench.io import atomic_write_json, atomic_write_text, read_json
from reskill_bench.methods import ArtifactSpec
from reskill_bench.runner import RunDir, warn_if_dirty
from reskill_bench.trial import default_cache_dir
from reskill_bench.lock import LockHeld, owner_token, sweep_lock
from reskill_bench.sweep.spec import SweepSpec, Trial, expand, trial_artifacts


@dataclass
class SweepResult:
    """What a sweep invocation did."""

    total: int
    skipped: list[str] = field(default_factory=list)  # complete before this run
    completed: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    superseded: list[str] = field(default_factory=list)
    artifacts_built: int = 0

    @property
    def ok(self) -> bool:
        return not self.failed


# -------------------------------------------------------------------------------------------------
# Planning (no Ray needed)
# -------------------------------------------------------------------------------------------------
def classify(trials: list[Trial], out_dir: Path) -> dict[str, list[Trial]]:
    """Split trials into complete / stale (other config on disk, or a changed artifact) / pending (new or
    partial)."""
    groups: dict[str, list[Trial]] = {"complete": [], "stale": [], "pending": []}
    for t in trials:
        run = RunDir(out_dir / t.run_path)
        old_hash = None
        if run.config.exists():
            try:
                old_hash = read_json(run.config).get("hash")
            except (OSError, ValueError):
                old_hash = "unreadable"
        if old_hash is not None and old_hash != t.config_hash:
            groups["stale"].append(t)
        elif old_hash == t.config_hash and run.status() == "complete":
            groups["stale" if changed_artifacts(t, run) else "complete"].append(t)
        else:
            groups["pending"].append(t)
    return groups


def stale_reason(t: Trial, out_dir: Path) -> str:
    """Why a stale trial runs afresh, in a few words."""
    changed = changed_artifacts(t, RunDir(out_dir / t.run_path))
    return f"trained on a {', '.join(changed)} built differently today" if changed else "config changed"


def changed_artifacts(t: Trial, run: RunDir) -> list[str]:
    """The artifacts a complete trial was trained on whose key differs from what the current code builds;
    the recorded key is the path component after the artifact's kind in ``summary.json``'s ``artifacts``.

    A summary without ``artifact_versions`` predates skill models keyed by their dataset's key (recipe 2 keyed
    them by the dataset's bytes, so no key can be compared): its skill model is judged by its dataset, whose
    key is compared (the recipe 2 model trained with the trial's skill config on that dataset is the model
    recipe 3 trains, see :data:`~reskill_bench.reskill.build.SAME_TRAINING_AS`).
    """
    from reskill_bench.reskill.build import KIND as SKILL_MODEL

    try:
        summary = read_json(run.summary)
    except (OSError, ValueError):
        return []
    recorded = summary.get("artifacts") or {}
    before_versions = "artifact_versions" not in summary
    changed = []
    for name, spec in trial_artifacts(t).items():
        path = recorded.get(name)
        if not isinstance(path, str) or (before_versions and spec.kind == SKILL_MODEL):
            continue
        parts = Path(path).parts  # <store>/<kind>/<key>[/<file>]: the last <kind> with something after it
        at = [i for i, part in enumerate(parts[:-1]) if part == spec.kind]
        if at and parts[at[-1] + 1] != spec.store_key():
            changed.append(name)
    return changed


def artifact_levels(trials: list[Trial]) -> tuple[list[list[ArtifactSpec]], dict[str, list[str]]]:
    """Every distinct artifact the trials need, grouped so each level depends only on earlier ones,
    and which trials need each (by store key)."""
    specs: dict[str, ArtifactSpec] = {}
    depth: dict[str, int] = {}
    users: dict[str, list[str]] = {}

    def visit(spec: ArtifactSpec) -> int:
        ident = spec.store_key()
        if ident not in depth:
            depth[ident] = 1 + max((visit(d) for d in spec.deps.values()), default=-1)
            # a record-only entry resolves without building: keep the buildable spec, or each user builds it
            specs[ident] = replace(spec, record_only=False)  # at once (datasets collide on their lock)
        return depth[ident]

    for t in trials:
        for spec in trial_artifacts(t).values():
            visit(spec)
            users.setdefault(spec.store_key(), []).append(str(t.run_path))
    levels: list[list[ArtifactSpec]] = [[] for _ in range(max(depth.values(), default=-1) + 1)]
    for ident, d in depth.items():
        levels[d].append(specs[ident])
    return levels, users


def needed_artifacts(trials: list[Trial], store) -> set[str]:
    """Store keys of the artifacts that must be built for ``trials``: each missing one a trial uses, and what
    building it needs that is missing too. A complete artifact's dependencies are not needed (a shipped
    skill model needs no dataset), nor is a record-only entry that nothing to be built depends on."""
    needed: set[str] = set()
    seen: set[str] = set()  # trials share artifacts: ask the store once each

    def need(spec: ArtifactSpec) -> None:
        ident = spec.store_key()
        if ident in seen:
            return
        seen.add(ident)
        if spec.exists(store):
            return
        needed.add(ident)
        for dep in spec.deps.values():
            need(dep)

    for t in trials:
        for spec in trial_artifacts(t).values():
            if not spec.record_only:
                need(spec)
    return needed


def describe(spec: SweepSpec, out_dir: Path, store) -> str:
    """The dry-run listing: every trial with its state, every artifact with whether it exists."""
    trials = expand(spec)
    groups = classify(trials, out_dir)
    state = {str(t.run_path): name for name, ts in groups.items() for t in ts}
    lines = [f"sweep {spec.name}: {len(trials)} trials ({len(spec.tasks)} tasks x {len(spec.methods)} methods x "
             f"{len(spec.seed_list())} seeds), {spec.budget.env_steps} env steps each -> {out_dir}"]
    for t in trials:
        run = out_dir / t.run_path
        s = state[str(t.run_path)]
        if s == "pending" and RunDir(run).config.exists():
            s = "resume"
        why = f" ({stale_reason(t, out_dir)})" if s == "stale" else ""
        lines.append(f"  [{s:<8}] {t.task:<22} {t.label:<22} seed {t.seed:<3} config {t.config_hash}{why}")
    levels, users = artifact_levels(trials)
    n = sum(len(level) for level in levels)
    lines.append(f"artifacts: {n}")
    from reskill_bench.store import ARCHIVE_SUFFIX

    shipped = sorted((out_dir / "artifacts").glob(f"*{ARCHIVE_SUFFIX}"))
    if shipped:
        lines.append(f"  ({len(shipped)} shipped in {out_dir / 'artifacts'}: imported before anything is built)")
    needed = needed_artifacts(trials, store)
    for level in levels:
        for a in level:
            mark = "exists" if a.exists(store) else "missing"
            why = "" if mark == "exists" or a.store_key() in needed else " (not built: what needs it exists)"
            lines.append(f"  [{mark:<7}] {a.kind:<12} {_source(a):<22} needed by {len(users[a.store_key()])} "
                         f"trials{why}")
    return "\n".join(lines)


def _source(spec: ArtifactSpec) -> str:
    """The task an artifact comes from (its own, or its first dependency's), for listings."""
    return spec.params.get("task") or next((_source(d) for d in spec.deps.values()), "")


# -------------------------------------------------------------------------------------------------
# Ray tasks (run in worker processes)
# -------------------------------------------------------------------------------------------------
def _build_artifact(spec: ArtifactSpec, cache_dir: str) -> str:
    os.environ["RESKILL_BENCH_CACHE"] = cache_dir
    from reskill_bench.store import ArtifactStore
    from reskill_bench.trial import resolve_artifacts

    return str(resolve_artifacts({"a": spec}, ArtifactStore(Path(cache_dir)))["a"])


def _run_trial(config_json: str, run_dir: str, cache_dir: str, threads: int,
               lock_owner: str | None = None) -> dict[str, Any]:
    os.environ["RESKILL_BENCH_CACHE"] = cache_dir
    os.environ["OMP_NUM_THREADS"] = str(threads)
    from reskill_bench.runner import run_trial
    from reskill_bench.store import ArtifactStore
    from reskill_bench.trial import TrialConfig

    Path(run_dir).mkdir(parents=True, exist_ok=True)
    atomic_write_text(Path(run_dir) / ".worker.pid", f"{os.getpid()}\n")
    trial = TrialConfig.model_validate_json(config_json)
    return run_trial(trial, run_dir, store=ArtifactStore(Path(cache_dir)), progress=False, torch_threads=threads,
                     lock_owner=lock_owner)


# -------------------------------------------------------------------------------------------------
# The driver
# -------------------------------------------------------------------------------------------------
def _start_ray(address: str | None, threads: int):
    import ray

    if ray.is_initialized():
        return ray, False
    env = {"OMP_NUM_THREADS": str(threads), "TOKENIZERS_PARALLELISM": "false"}
    kwargs: dict[str, Any] = dict(include_dashboard=False, log_to_driver=False, logging_level="ERROR",
                                  runtime_env={"env_vars": env})
    if address:
        ray.init(address=address, **kwargs)
    else:
        ray.init(num_cpus=os.cpu_count() or 1, **kwargs)
    return ray, True


def _start_reaper(ray):
    """A :mod:`~reskill_bench.sweep.reaper` for the local Ray this driver started: it ends that Ray's
    processes when the driver ends, however it ends. Best effort: None where it cannot start."""
    from reskill_bench.sweep import reaper

    try:
        context = ray.get_runtime_context()
        return reaper.start(os.path.join(context.get_temp_dir(), context.get_session_name()),
                            context.get_node_id())
    except Exception:  # noqa: BLE001  (without it the sweep runs as well; only a kill -9 leaves debris)
        return None


def _ray_running() -> bool:
    ray = sys.modules.get("ray")
    return bool(ray is not None and getattr(ray, "is_initialized", lambda: False)())


def check_cpus(cpus_per_trial: int, available: float, where: str) -> None:
    """A trial needs ``cpus_per_trial`` CPUs on one node; more than the cluster has can never be scheduled."""
    if cpus_per_trial > available:
        raise UserError(f"resources.cpus_per_trial is {cpus_per_trial} but {where} has {available:g} CPUs; "
                        f"set cpus_per_trial to at most {int(available)}")


def _error_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[-1] if text else ''}"[:300]


def run_sweep(spec: SweepSpec, out_dir: str | os.PathLike, *, address: str | None = None,
              parallel: int | None = None, cache_dir: Path | None = None, progress: bool = True,
              spec_text: str | None = None, log: Callable[[str], None] | None = None) -> SweepResult:
    """Run every trial of ``spec`` that is not complete yet; see the module docstring."""

    log = log or (lambda msg: print(msg, file=sys.stderr))
    out_dir = Path(out_dir).resolve()
    cache = Path(cache_dir or default_cache_dir()).resolve()
    trials = expand(spec)
    if address is None and not _ray_running():  # the local Ray this sweep starts gets every core
        check_cpus(spec.resources.cpus_per_trial, os.cpu_count() or 1, "this machine")
    out_dir.mkdir(parents=True, exist_ok=True)
    with sweep_lock(out_dir, log) as lock:
        return _run_locked(SweepRun(spec, trials, out_dir, cache, address=address, parallel=parallel,
                                    progress=progress, spec_text=spec_text, log=log, owner=owner_token(lock)))


@dataclass(frozen=True)
class SweepRun:
    """What one invocation of :func:`run_sweep` works with, once resolved."""

    spec: SweepSpec
    trials: list[Trial]
    out_dir: Path
    cache: Path
    address: str | None = None
    parallel: int | None = None
    progress: bool = True
    spec_text: str | None = None
    log: Callable[[str], None] = lambda msg: print(msg, file=sys.stderr)
    owner: str | None = None  # the sweep lock's owner token (trials' run locks name it)

    @property
    def threads(self) -> int:
        return self.spec.resources.cpus_per_trial


def _run_locked(sweep: SweepRun) -> SweepResult:
    from reskill_bench.store import ArtifactStore

    spec, trials, out_dir, log = sweep.spec, sweep.trials, sweep.out_dir, sweep.log
    groups = classify(trials, out_dir)
    result = SweepResult(total=len(trials), skipped=[str(t.run_path) for t in groups["complete"]])
    _write_spec(out_dir, spec, sweep.spec_text)
    for t in groups["stale"]:  # a changed config or artifact: keep the old run, out of the way
        log(f"{t.run_path}: {stale_reason(t, out_dir)}; the old run moves to superseded/")
        src = out_dir / t.run_path
        dst = out_dir / "superseded" / t.run_path.parent / f"{t.run_path.name}-{time.strftime('%Y%m%dT%H%M%S')}"
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(src), str(dst))
        result.superseded.append(str(t.run_path))
    pending = groups["pending"] + groups["stale"]
    if result.skipped:
        log(f"{len(result.skipped)} of {len(trials)} trials already complete: not run again")
    if not pending:
        return result
    ray, started = _start_ray(sweep.address, sweep.threads)
    ours = started and sweep.address in (None, "", "local")
    reaper_proc = _start_reaper(ray) if ours else None  # a Ray of ours
    try:
        check_cpus(sweep.threads, float(ray.cluster_resources().get("CPU", 0)), "the Ray cluster")
        store = ArtifactStore(sweep.cache)
        import_shipped(out_dir, store, log)
        failed_artifacts = _build_artifacts(ray, pending, store, sweep.cache, result, log)
        warn_if_dirty(f"sweep {spec.name}")  # here, once nothing refuses the sweep: a refusal stays one line
        _run_trials(ray, sweep, pending, result, failed_artifacts)
    except KeyboardInterrupt:
        log("interrupted: running trials stopped; completed trials are kept, the rest resume on the next run")
        raise
    finally:
        if started:
            ray.shutdown()
        if reaper_proc is not None:
            from reskill_bench.sweep import reaper

            reaper.stop(reaper_proc)
    return result


def import_shipped(out_dir: Path, store, log) -> list[tuple[str, str]]:
    """Import the artifact archives committed beside the results (``<out>/artifacts/*.tar.gz``, written by
    ``reskill-bench artifacts export``) that the store lacks, so a fresh machine resumes a sweep with the very
    artifacts its committed trials used instead of rebuilding them (a skill model trained on another CPU need
    not be bit-identical). Each archive is checked as :meth:`~reskill_bench.store.ArtifactStore.import_artifact`
    says, and one without file hashes is refused: a sweep trains on no artifact whose files it cannot check."""
    from reskill_bench.store import ARCHIVE_SUFFIX

    imported = []
    for archive in sorted((out_dir / "artifacts").glob(f"*{ARCHIVE_SUFFIX}")):
        kind, key, new = store.import_artifact(archive, require_hashes=True)
        if new:
            log(f"imported {kind} {key} from {archive}")
            imported.append((kind, key))
    return imported


def _build_artifacts(ray, trials, store, cache: Path, result: SweepResult, log) -> dict[str, str]:
    """Build the missing artifacts level by level, independent ones in parallel. Returns the run paths of
    trials whose artifacts failed, with the error."""
    levels, users = artifact_levels(trials)
    needed = needed_artifacts(trials, store)
    remote = ray.remote(max_retries=0)(_build_artifact)
    failed: dict[str, str] = {}
    for level in levels:
        missing = [a for a in level if a.store_key() in needed]
        if not missing:
            continue
        log(f"building {len(missing)} artifact(s): " + ", ".join(f"{a.kind}({_source(a)})" for a in missing))
        refs = {remote.options(num_cpus=1).remote(a, str(cache)): a for a in missing}
        for ref, a in refs.items():
            try:
                ray.get(ref)
                result.artifacts_built += 1
            except Exception as exc:  # noqa: BLE001  (a failed build fails its trials, not the sweep)
                msg = f"artifact {a.kind} failed: {_error_line(exc)}"
                log(msg)
                for run_path in users[a.store_key()]:
                    failed[run_path] = msg
    return failed


def _run_trials(ray, sweep: SweepRun, pending: list[Trial], result: SweepResult,
                failed_artifacts: dict[str, str]) -> None:
    from tqdm import tqdm

    spec, out_dir, cache, threads, log = sweep.spec, sweep.out_dir, sweep.cache, sweep.threads, sweep.log
    cluster_cpus = int(ray.cluster_resources().get("CPU", 1))
    limit = max(1, cluster_cpus // threads)  # one trial per `cpus_per_trial` CPUs
    if sweep.parallel:
        limit = min(limit, sweep.parallel)
    remote = ray.remote(max_retries=0)(_run_trial)
    queue = []
    for t in pending:
        key = str(t.run_path)
        if key in failed_artifacts:
            _record_failure(out_dir / t.run_path, t, failed_artifacts[key], attempts=0)
            result.failed[key] = failed_artifacts[key]
        else:
            queue.append(t)
    attempts: dict[str, int] = {}
    running: dict[Any, Trial] = {}
    bar = tqdm(total=len(queue), unit="trial", disable=not sweep.progress, dynamic_ncols=True,
               desc=f"sweep {spec.name}")

    def submit(t: Trial) -> None:
        attempts[str(t.run_path)] = attempts.get(str(t.run_path), 0) + 1
        ref = remote.options(num_cpus=threads).remote(t.config.model_dump_json(), str(out_dir / t.run_path),
                                                      str(cache), threads, sweep.owner)
        running[ref] = t

    def status() -> None:
        bar.set_postfix(running=len(running), done=len(result.completed), failed=len(result.failed))

    try:
        while queue or running:
            while queue and len(running) < limit:
                submit(queue.pop(0))
            status()
            ref = ray.wait(list(running), num_returns=1)[0][0]  # (ready, not ready): the first ready
            t = running.pop(ref)
            key = str(t.run_path)
            try:
                ray.get(ref)
                result.completed.append(key)
                bar.update(1)
            except Exception as exc:  # noqa: BLE001  (trial errors and dead workers alike)
                held = _lock_held(exc)
                if held is not None:  # another process trains it: its files are that process's
                    result.failed[key] = str(held)[:300]
                    log(f"{key}: not run: {held}")
                    bar.update(1)
                elif attempts[key] <= spec.resources.max_retries:
                    log(f"{key}: attempt {attempts[key]} failed ({_error_line(exc)}); retrying from its checkpoint")
                    queue.insert(0, t)
                else:
                    msg = _error_line(exc)
                    _record_failure(out_dir / t.run_path, t, msg, attempts[key], exc)
                    result.failed[key] = msg
                    log(f"{key}: failed after {attempts[key]} attempts: {msg}")
                    bar.update(1)
            status()
    except KeyboardInterrupt:
        for ref in running:
            ray.cancel(ref, force=True)
        raise
    finally:
        bar.close()


def _lock_held(exc: BaseException) -> LockHeld | None:
    """The refusal, when a trial failed because another live process holds its run directory (Ray raises
    the worker's exception wrapped in a RayTaskError and keeps the original as ``cause``); else None."""
    cause = getattr(exc, "cause", exc)
    return cause if isinstance(cause, LockHeld) else None


def _record_failure(run_dir: Path, t: Trial, message: str, attempts: int, exc: BaseException | None = None):
    """A failed trial's summary and traceback, without touching its metrics or checkpoint."""
    run = RunDir(run_dir)
    run.path.mkdir(parents=True, exist_ok=True)
    if exc is not None and not (run.error.exists() and run.error.stat().st_mtime > time.time() - 60):
        atomic_write_text(run.error, "".join(traceback.format_exception(exc)))
    atomic_write_json(run.summary, {"status": "failed", "error": message, "attempts": attempts,
                                    "config_hash": t.config_hash})


def _write_spec(out_dir: Path, spec: SweepSpec, spec_text: str | None) -> None:
    """``sweep.yaml``: the resolved spec (a previous, different one is kept beside it)."""
    resolved = yaml.safe_dump(json.loads(spec.model_dump_json()), sort_keys=False)
    target = out_dir / "sweep.yaml"
    try:
        old = target.read_text() if target.exists() else resolved
    except (OSError, UnicodeDecodeError):
        old = None  # unreadable: keep it beside the new one all the same
    if old != resolved:
        shutil.copy(target, out_dir / f"sweep.{time.strftime('%Y%m%dT%H%M%S')}.yaml")
    atomic_write_text(target, resolved)
