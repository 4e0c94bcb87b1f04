"""Collect demonstration datasets from a task's scripted demonstrators, in parallel and resumably.

What a dataset is made of:

* Episode ``i`` (``i = 0, 1, 2, ...``) draws everything from ``SeedSequence([seed, i])``: the env reset
  seed, which demonstrator runs (uniformly among the task's ``demonstrators``), and its noise path. So the
  data depend only on (task, seed, N, noise), never on the number of workers or on how work was split.
* ``episode_end="horizon"`` (the default): every episode runs to the task's horizon (``truncations``),
  the controllers holding the block at the goal after they succeed. Episodes are judged at their last
  step, so skills must learn to *hold* as well as to reach; a dataset that stops at success never shows
  that (measured: skills reached the goal in 70-90 % of oracle-driven episodes but held it to the last
  step in 3-27 %). ``episode_end="success"`` is the released ReSkill collector's rule (``collect_demos.py``
  breaks at the controller's success): an episode ends when the task succeeds while the demonstrator is
  in its final phase (``terminations`` true at that step), else at the horizon.
  Failed episodes are kept, flagged by ``infos/success``, so the recorded success rate is honest;
  :func:`~reskill_bench.data.dataset.windows_from_dataset` uses the successful ones by default.
* ``noise_period`` is the base period (steps) of the demonstrators' smooth noise: 25 by default (the path
  bends within an episode); the released collector reads Perlin noise at ``step / 1000``, nearly a constant
  offset per episode, which ``noise_period=1000`` reproduces. :data:`RELEASED_RECIPE` names both.
* Episodes of ``min_steps`` (11) steps or fewer are dropped (too short for one 10-step skill). ``episodes``
  counts *kept* episodes: the dataset holds the first N kept episodes in index order.

One episode's rollout and one chunk's worker are in :mod:`reskill_bench.data.rollout`; this module runs a
whole collection: its parameters (the store key), the chunks, the final file, and the store recipe.

Interruption safety: work is done in fixed chunks of episode indices; each finished chunk is written
atomically into a ``.partial`` directory next to the destination (``PATH.partial`` for ``--out PATH``,
``<store>/dataset/.<key>.partial`` in the store) together with the parameters it belongs to. The final
file appears only by an atomic rename once complete. Ctrl-C or ``kill -9`` therefore leaves no dataset,
only the ``.partial`` directory; running the same command again resumes from it, and a different command
aimed at the same destination is refused with a clear message.
"""

from __future__ import annotations

import fcntl
import multiprocessing as mp
import os
import shutil
import sys
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

import numpy as np

from reskill_bench import __version__
from reskill_bench.data.dataset import DATA_FILE, Episode, read_metadata, write_dataset
from reskill_bench.data.rollout import (
    chunk_counts, chunk_path, chunk_size, episode_rng, read_chunk, run_chunk, run_episode, worker_init,
)
from reskill_bench.errors import UserError
from reskill_bench.store import ArtifactStore, canonical_json
from reskill_bench.tasks import demonstrators as demos
from reskill_bench.tasks import get_task

#: episodes of this many steps or fewer are dropped (docs/tasks.md)
MIN_STEPS = 11
#: bump when the collection recipe changes what a given set of parameters produces
#: (2: goal-first released sampling of the Fetch tasks, the episode-end rule and noise period as parameters)
RECIPE_VERSION = 2
EPISODE_ENDS = ("horizon", "success")
DEFAULT_NOISE_PERIOD = 25.0
#: the released ReSkill collector's recipe: stop at success, noise read at step/1000 (near-constant)
RELEASED_RECIPE = {"episode_end": "success", "noise_period": 1000.0}
DATASET_KIND = "dataset"
#: figures of this process's last collection (for the throughput benchmark): CPU seconds the chunks used
LAST_RUN: dict[str, Any] = {"chunk_cpu_s": 0.0, "workers": 0}

__all__ = ["collect_dataset", "dataset_params", "run_episode", "episode_rng", "throughput_benchmark",
           "MIN_STEPS", "RECIPE_VERSION"]


# -------------------------------------------------------------------------------------------------
# A whole collection
# -------------------------------------------------------------------------------------------------
def dataset_params(task: str, episodes: int, seed: int = 0, noise: float | None = None,
                   episode_end: str = "horizon", noise_period: float = DEFAULT_NOISE_PERIOD) -> dict[str, Any]:
    """Everything that determines a dataset (its content address), validated."""
    spec = get_task(task)
    if not spec.demonstrators:
        raise UserError(f"task {task!r} has no scripted demonstrators to collect from")
    if episodes < 1:
        raise UserError(f"--episodes must be >= 1, got {episodes}")
    noise = demos.DEFAULT_NOISE if noise is None else float(noise)
    if not 0.0 <= noise <= 1.0:
        raise UserError(f"--noise must be in [0, 1] (action units), got {noise}")
    if episode_end not in EPISODE_ENDS:
        raise UserError(f"episode end {episode_end!r} is not one of {', '.join(EPISODE_ENDS)}")
    noise_period = float(noise_period)
    if not 1.0 <= noise_period <= 1e6:
        raise UserError(f"--noise-period must be in [1, 1e6] steps, got {noise_period:g}")
    for name in spec.demonstrators:
        demos.get_demonstrator(name)  # unknown names fail here, with close matches
    return {
        "task": task, "episodes": int(episodes), "seed": int(seed), "noise": noise,
        "episode_end": episode_end, "noise_period": noise_period,
        "demonstrators": list(spec.demonstrators), "min_steps": MIN_STEPS,
        "recipe_version": RECIPE_VERSION, "demonstrator_version": demos.version(spec.demonstrators),
    }


def _lock(partial: Path):
    partial.mkdir(parents=True, exist_ok=True)
    fh = open(partial / "LOCK", "w")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.close()
        raise UserError(f"another collection is writing {partial} right now; wait for it or stop it") from None
    fh.write(str(os.getpid()))
    fh.flush()
    return fh


def _check_partial(partial: Path, params: dict) -> None:
    """Refuse to resume a partial collection made with other parameters; record ours otherwise."""
    pfile = partial / "params.json"
    mine = canonical_json(params)
    if pfile.exists():
        theirs = pfile.read_text().strip()
        if theirs != mine:
            raise UserError(
                f"{partial} holds a partial collection with other parameters ({theirs}); "
                f"remove it or choose another destination")
    else:
        tmp = pfile.with_name(f".params.json.tmp-{os.getpid()}")
        tmp.write_text(mine + "\n")
        os.replace(tmp, pfile)


def _collect_chunks(params: dict, partial: Path, workers: int, progress: bool) -> tuple[list[int], int]:
    """Run chunks until the first N kept episodes (in index order) are all on disk.

    Returns (chunk ids in order, kept episodes in them). Chunks already in ``partial`` are reused.
    """
    from tqdm import tqdm

    n = params["episodes"]
    size = chunk_size(n)
    LAST_RUN.update(chunk_cpu_s=0.0, workers=workers)
    done: dict[int, int] = {}
    for p in partial.glob("chunk-*.npz"):
        try:
            done[int(p.stem.split("-")[1])] = chunk_counts(p)[0]
        except Exception:  # an unreadable chunk (torn by a crash of the filesystem): redo it
            p.unlink(missing_ok=True)

    def prefix() -> tuple[int, int]:
        """(number of leading complete chunks, kept episodes in them)."""
        c = kept = 0
        while c in done and kept < n:
            kept += done[c]
            c += 1
        return c, kept

    bar = tqdm(total=n, unit="ep", desc=f"collect {params['task']}", disable=not progress, smoothing=0.05,
               dynamic_ncols=True, file=sys.stderr)
    bar.update(min(n, sum(done.values())))
    if prefix()[1] >= n:
        bar.close()
        return list(range(prefix()[0])), prefix()[1]

    in_flight: set[int] = set()

    def lowest_missing() -> int:
        c = 0
        while c in done or c in in_flight:
            c += 1
        return c

    def want_more() -> bool:
        # Estimate: every running chunk keeps all its episodes. Dropped ones are made up afterwards.
        return n - sum(done.values()) - size * len(in_flight) > 0

    def finish(c: int, k: int, cpu: float) -> None:
        LAST_RUN["chunk_cpu_s"] += cpu
        done[c] = k
        bar.update(max(0, min(k, n - bar.n)))
        if k == 0 and len(done) > 20 and sum(done.values()) == 0:
            raise RuntimeError(f"every episode of {params['task']} is {params['min_steps']} steps or fewer")

    job = lambda c: (params, str(partial), c, size)  # noqa: E731
    try:
        if workers <= 1:
            while prefix()[1] < n:
                finish(*run_chunk(job(lowest_missing())))
        else:
            ctx = mp.get_context("forkserver")
            ctx.set_forkserver_preload(["reskill_bench.data.rollout", "reskill_bench.tasks.fetch.tasks"])
            # ProcessPoolExecutor, not Pool: a worker that dies (OOM, kill -9) raises BrokenProcessPool
            # here instead of hanging the collection forever.
            pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=worker_init,
                                       initargs=(os.getpid(),))
            try:
                pending: dict[int, Any] = {}
                while prefix()[1] < n:
                    while len(pending) < 2 * workers and (want_more() or not pending):
                        c = lowest_missing()
                        pending[c] = pool.submit(run_chunk, job(c))
                        in_flight.add(c)
                    finished, _ = wait(pending.values(), return_when=FIRST_COMPLETED)
                    for c in [c for c, f in pending.items() if f in finished]:
                        result = pending.pop(c).result()
                        in_flight.discard(c)
                        finish(*result)
            finally:
                # Chunks past the prefix are not needed, and on Ctrl-C nothing is: stop the workers now
                # (every chunk already on disk is complete; a half-done one is simply redone).
                procs = list(getattr(pool, "_processes", {}).values())
                pool.shutdown(wait=False, cancel_futures=True)
                for proc in procs:
                    proc.terminate()
                for proc in procs:
                    proc.join(timeout=5)
    finally:
        bar.close()
    c, kept = prefix()
    return list(range(c)), kept


def _assemble(params: dict, partial: Path, chunks: list[int], dest: Path) -> dict[str, Any]:
    """Write the first N kept episodes of ``chunks`` to ``dest``; returns the metadata."""
    n, names = params["episodes"], params["demonstrators"]
    episodes: list[Episode] = []
    drops = []
    for c in chunks:
        episodes += read_chunk(chunk_path(partial, c), names)
        with np.load(chunk_path(partial, c)) as z:
            drops.append(z["dropped"])
    episodes = episodes[:n]
    last_index = episodes[-1].attrs["source_index"]
    dropped = int(np.sum(np.concatenate(drops) < last_index))
    spec = get_task(params["task"])
    per_demo = {}
    for name in names:
        mine = [e for e in episodes if e.attrs["demonstrator"] == name]
        per_demo[name] = {"episodes": len(mine),
                          "success_rate": float(np.mean([e.succeeded for e in mine])) if mine else None,
                          "phases": list(demos.get_demonstrator(name).phases)}
    metadata = {
        **{k: params[k] for k in ("task", "seed", "noise", "noise_period", "episode_end", "min_steps",
                                  "recipe_version", "demonstrator_version")},
        "gym_id": spec.gym_id, "horizon": spec.horizon, "obs_dim": spec.obs_dim, "action_dim": spec.action_dim,
        "skill_state_dim": spec.skill_state_dim,
        "demonstrators": {name: 1.0 / len(names) for name in names}, "per_demonstrator": per_demo,
        "episodes_requested": n, "episodes": len(episodes), "episodes_dropped": dropped,
        "attempts": last_index + 1, "total_steps": int(sum(len(e) for e in episodes)),
        "success_rate": float(np.mean([e.succeeded for e in episodes])) if episodes else 0.0,
        "harness_version": __version__, "params_key": ArtifactStore.key(DATASET_KIND, params, RECIPE_VERSION),
        "seeding": "episode i: numpy SeedSequence([seed, i]) -> env reset seed, demonstrator choice, noise path",
        "episode_end_rule": ("task success while the demonstrator is in its final phase (terminations), else "
                             "the task horizon (truncations)") if params["episode_end"] == "success" else
                            "the task horizon (truncations); controllers hold the block after success",
    }
    dest.parent.mkdir(parents=True, exist_ok=True)
    write_dataset(dest, episodes, metadata)
    return metadata


def _collect_to(params: dict, dest: Path, partial: Path, workers: int, progress: bool,
                cleanup: bool = True) -> dict[str, Any]:
    lock = _lock(partial)
    try:
        _check_partial(partial, params)
        try:
            chunks, kept = _collect_chunks(params, partial, workers, progress)
        except KeyboardInterrupt:
            print(f"collection interrupted: finished chunks are kept in {partial}; run the same command "
                  f"again to resume", file=sys.stderr)
            raise
        metadata = _assemble(params, partial, chunks, dest)
    finally:
        lock.close()
    if cleanup:
        shutil.rmtree(partial, ignore_errors=True)
    return metadata


def collect_dataset(
    task: str,
    episodes: int,
    seed: int = 0,
    workers: int = 1,
    noise: float | None = None,
    store: ArtifactStore | None = None,
    out: str | os.PathLike | None = None,
    progress: bool = True,
    episode_end: str = "horizon",
    noise_period: float = DEFAULT_NOISE_PERIOD,
) -> Path:
    """Collect ``episodes`` kept demonstration episodes of ``task``; returns the dataset file's path.

    Without ``out`` the dataset is an artifact of ``store`` (default :class:`ArtifactStore`), addressed by
    :func:`dataset_params`: an existing complete one is reused without collecting. With ``out`` it is
    written to that file; an existing file there is reused if it holds the same parameters and refused
    otherwise. ``workers`` changes only the speed, never the data. ``noise`` is the exploration amplitude in
    action units (default the demonstrators' 0.5; 0 for noise-free demonstrations); ``episode_end`` and
    ``noise_period`` are described in the module docstring.
    """
    params = dataset_params(task, episodes, seed, noise, episode_end, noise_period)
    if workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    if out is None:
        return dataset_spec(params, workers, progress).build_in(store or ArtifactStore(), {})
    dest = Path(out).expanduser()
    key = ArtifactStore.key(DATASET_KIND, params, RECIPE_VERSION)
    if dest.is_dir():
        raise UserError(f"--out {dest} is a directory; give a file path such as {dest / 'demos.hdf5'}")
    if dest.exists():
        try:
            existing = read_metadata(dest).get("params_key")
        except UserError as exc:
            raise UserError(f"--out {dest} already exists and is not a readable dataset ({exc}); remove it or "
                            f"choose another path") from None
        if existing == key:
            return dest  # the same parameters: the dataset is already there
        raise UserError(f"--out {dest} already exists and holds a different dataset; remove it or choose "
                        f"another path")
    _collect_to(params, dest, Path(f"{dest}.partial"), workers, progress)
    return dest


# -------------------------------------------------------------------------------------------------
# Throughput benchmark (called by benchmarks/collect_throughput.py and usable from `bench`)
# -------------------------------------------------------------------------------------------------
def throughput_benchmark(
    task: str = "fetch-place-multigoal",
    episodes: int = 1000,
    workers: tuple[int, ...] = (1, 2),
    seed: int = 0,
    repeats: int = 1,
    root: str | os.PathLike | None = None,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Collect the same dataset with each worker count, side by side in one run, and report episodes/s.

    Each run writes into a fresh temporary directory (nothing is reused between them); the figures are
    kept episodes per second over the whole collection, start-up and the final file included. With
    ``repeats > 1`` the worker counts alternate and each keeps its best run (on a shared machine the best
    run is the one least disturbed by other load). Returns ``{"runs": [...every run...], "best": {workers:
    eps_per_s}, "ratio": best(last) / best(first)}``.
    """
    import tempfile

    runs = []
    with tempfile.TemporaryDirectory(dir=root) as tmp:
        for r in range(repeats):
            order = workers if r % 2 == 0 else tuple(reversed(workers))
            for w in order:
                out = Path(tmp) / f"w{w}-{r}.hdf5"
                t0 = time.perf_counter()
                collect_dataset(task, episodes, seed=seed, workers=w, out=out, progress=False)
                dt = time.perf_counter() - t0
                steps = read_metadata(out)["total_steps"]
                out.unlink()
                cpu = LAST_RUN["chunk_cpu_s"]
                # CPU share: chunk CPU time over (wall time x workers). Well under 1 means other load on
                # the machine took the cores, not that the collection waited on itself.
                share = cpu / (dt * w)
                runs.append({"workers": w, "seconds": dt, "eps_per_s": episodes / dt, "steps_per_s": steps / dt,
                             "chunk_cpu_s": cpu, "cpu_share": share})
                log(f"{task}: {episodes} episodes, {w} worker(s): {dt:.1f} s, {episodes / dt:.1f} episodes/s, "
                    f"{steps / dt:.0f} env steps/s, {cpu / episodes * 1000:.1f} CPU ms/episode, "
                    f"CPU share {share:.0%}")
    best = {w: max(r["eps_per_s"] for r in runs if r["workers"] == w) for w in workers}
    ratio = best[workers[-1]] / best[workers[0]]
    log(f"speed-up {workers[-1]} vs {workers[0]} worker(s): {ratio:.2f}x")
    return {"task": task, "episodes": episodes, "runs": runs, "best": best, "ratio": ratio}


# -------------------------------------------------------------------------------------------------
# The dataset as a method's artifact
# -------------------------------------------------------------------------------------------------
def dataset_spec(params: dict[str, Any], workers: int = 1, progress: bool = False):
    """The :class:`~reskill_bench.methods.ArtifactSpec` of the store dataset with these :func:`dataset_params`:
    what ``collect`` without ``--out`` and every method's demonstrations build, so they share one entry.
    Resumable: finished chunks stay in the store's partial directory until the dataset is complete."""
    from reskill_bench.methods import ArtifactSpec

    def build(out: Path, deps, scratch: Path) -> dict[str, Any]:
        md = _collect_to(params, out / DATA_FILE, scratch, workers, progress, cleanup=False)
        return {"episodes": md["episodes"], "success_rate": md["success_rate"], "total_steps": md["total_steps"],
                "harness_version": __version__}

    return ArtifactSpec(kind=DATASET_KIND, params=params, build=build, version=params["recipe_version"],
                        file=DATA_FILE, resumable=True)


def _demonstrator_order(metadata: dict[str, Any]) -> list[str]:
    """The dataset's demonstrators in its task's order (episode i's demonstrator is drawn by position; the
    metadata's mapping of them is written with sorted keys)."""
    names = list(metadata["demonstrators"])
    try:
        order = list(get_task(metadata["task"]).demonstrators)
    except UserError:
        return names
    return order if sorted(order) == sorted(names) else names


def dataset_file_spec(path: str | os.PathLike):
    """The :func:`dataset_spec` of a dataset file (``collect``'s, in the store or written with ``--out``), from
    the parameters its metadata records; checked against the key it records, so a file is never taken for
    another dataset. A file that cannot say what it holds is a UserError."""
    from reskill_bench.data.dataset import resolve_dataset_path

    path = resolve_dataset_path(path)
    md = read_metadata(path)
    try:
        params = {"task": md["task"], "episodes": int(md["episodes_requested"]), "seed": md["seed"],
                  "noise": md["noise"], "episode_end": md["episode_end"], "noise_period": md["noise_period"],
                  "demonstrators": _demonstrator_order(md), "min_steps": md["min_steps"],
                  "recipe_version": md["recipe_version"], "demonstrator_version": md["demonstrator_version"]}
        recorded = md["params_key"]
    except (KeyError, TypeError, ValueError) as exc:
        raise UserError(f"dataset {path} does not record the parameters it was collected with ({exc!r} missing): "
                        f"collect it again with reskill-bench collect") from None
    spec = dataset_spec(params)
    if spec.store_key() != recorded:
        raise UserError(f"dataset {path} records the key {recorded}, but its parameters give {spec.store_key()}: "
                        f"its metadata has been changed; collect it again")
    return spec


def demonstration_dataset(task, settings, *, purpose: str = "learn skills from"):
    """The :class:`~reskill_bench.methods.ArtifactSpec` of the demonstrations of ``task.skills_from`` (of the
    task itself when it is a demonstration task: BC evaluated where it was cloned).

    Every method that learns from demonstrations (ReSkill, SPiRL, PARROT, BC) asks for this one spec, so
    one dataset per (demonstration task, size, seed) serves them all, and ``reskill-bench collect`` with the
    same parameters fills the same store entry.
    """
    source = task.name if task.role == "demonstration" else task.skills_from
    if source is None:
        raise UserError(f"task {task.name} names no demonstration task to {purpose}")
    params = dataset_params(source, settings.dataset_episodes, settings.seed, episode_end=settings.episode_end,
                            noise_period=settings.noise_period)
    return dataset_spec(params, settings.dataset_workers)
