"""One demonstration episode, and one chunk of episodes: the work a collection worker does.

:func:`run_episode` rolls a scripted demonstrator out on a task; :func:`episode_rng` gives episode ``i`` of
a collection its env reset seed and the generator of its demonstrator choice and noise path. A collection
(:mod:`reskill_bench.data.collect`) splits its episode indices into fixed chunks; :func:`run_chunk` collects
one of them in a worker process and writes it, atomically, as one ``.npz`` file of the collection's
``.partial`` directory, which :func:`read_chunk` and :func:`chunk_counts` read back.
"""

from __future__ import annotations

import io
import math
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np

from reskill_bench.data.dataset import Episode
from reskill_bench.io import atomic_write_bytes
from reskill_bench.tasks import get_task
from reskill_bench.tasks.demonstrators import get_demonstrator

__all__ = ["episode_rng", "run_episode", "run_chunk", "read_chunk", "chunk_counts", "chunk_path", "chunk_size",
           "worker_init"]


# -------------------------------------------------------------------------------------------------
# One episode
# -------------------------------------------------------------------------------------------------
def episode_rng(seed: int, index: int) -> tuple[int, np.random.Generator]:
    """(env reset seed, generator for demonstrator choice and noise) of episode ``index``."""
    ss = np.random.SeedSequence([int(seed), int(index)])
    env_seed = int(ss.generate_state(1)[0])
    return env_seed, np.random.default_rng(ss.spawn(1)[0])


def run_episode(env, demonstrator, env_seed: int, rng: np.random.Generator, *,
                stop_at_success: bool = False) -> Episode:
    """Roll out one episode of ``demonstrator`` on ``env`` (a goal-env with a time limit): to the horizon,
    or until the task succeeds in the demonstrator's final phase with ``stop_at_success``."""
    demonstrator.reset(rng)
    obs, _ = env.reset(seed=env_seed)
    observation, achieved, desired = [obs["observation"]], [obs["achieved_goal"]], [obs["desired_goal"]]
    actions, rewards, terms, truncs, succ, phase = [], [], [], [], [], []
    while True:
        action = demonstrator.act(obs)
        phase.append(demonstrator.phase_index)
        obs, reward, terminated, truncated, info = env.step(action)
        success = bool(info["is_success"])
        done = stop_at_success and success and demonstrator.in_final_phase
        observation.append(obs["observation"])
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        actions.append(action)
        rewards.append(reward)
        succ.append(success)
        terms.append(bool(terminated) or done)
        truncs.append(bool(truncated) and not terms[-1])
        if terms[-1] or truncs[-1]:
            break
    return Episode(
        observation=np.asarray(observation, np.float64), achieved_goal=np.asarray(achieved, np.float64),
        desired_goal=np.asarray(desired, np.float64), actions=np.asarray(actions, np.float32),
        rewards=np.asarray(rewards, np.float64), terminations=np.asarray(terms), truncations=np.asarray(truncs),
        success=np.asarray(succ), phase=np.asarray(phase, np.int8),
        attrs={"seed": env_seed, "demonstrator": demonstrator.name, "success": bool(succ[-1])},
    )


# -------------------------------------------------------------------------------------------------
# Chunks (the unit of parallel work and of resumption)
# -------------------------------------------------------------------------------------------------
_WORKER_ENVS: dict[str, Any] = {}


def chunk_size(episodes: int) -> int:
    # A function of N only (so a resumed run finds the same chunks): small enough that two workers
    # share a small job, large enough that per-chunk overhead stays negligible.
    return max(1, min(25, math.ceil(episodes / 16)))


def chunk_path(partial: Path, c: int) -> Path:
    return partial / f"chunk-{c:06d}.npz"


def worker_init(parent_pid: int) -> None:
    """A collection worker's set-up: Ctrl-C reaches the whole process group, so the parent alone handles it
    (and stops the pool); and the worker ends with the collector, even a ``kill -9``'d one
    (:func:`reskill_bench.procs.die_with_parent`: the workers are the fork server's children, and the fork
    server exits as soon as the collector does)."""
    from reskill_bench.procs import die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent_pid)


def run_chunk(job: tuple[dict, str, int, int]) -> tuple[int, int, float]:
    """Collect episodes ``[c*size, (c+1)*size)`` into ``partial``; returns (c, kept, CPU seconds used)."""
    cpu0 = time.process_time()
    params, partial, c, size = job
    task = params["task"]
    if task not in _WORKER_ENVS:
        _WORKER_ENVS[task] = get_task(task).make()
    env = _WORKER_ENVS[task]
    names = params["demonstrators"]
    kept: list[tuple[int, int, Episode]] = []
    dropped: list[int] = []
    for i in range(c * size, (c + 1) * size):
        env_seed, rng = episode_rng(params["seed"], i)
        d = int(rng.integers(len(names)))
        demo = get_demonstrator(names[d], noise=params["noise"], noise_period=params["noise_period"])
        ep = run_episode(env, demo, env_seed, rng, stop_at_success=params["episode_end"] == "success")
        if len(ep) <= params["min_steps"]:
            dropped.append(i)
        else:
            kept.append((i, d, ep))
    arrays: dict[str, np.ndarray] = {
        "index": np.array([k[0] for k in kept], np.int64), "demo": np.array([k[1] for k in kept], np.int64),
        "env_seed": np.array([k[2].attrs["seed"] for k in kept], np.int64),
        "length": np.array([len(k[2]) for k in kept], np.int64), "dropped": np.array(dropped, np.int64),
    }
    for name in ("observation", "achieved_goal", "desired_goal", "actions", "rewards", "terminations",
                 "truncations", "success", "phase"):
        parts = [getattr(k[2], name) for k in kept]
        arrays[name] = np.concatenate(parts) if parts else np.zeros((0,))
    buf = io.BytesIO()  # in memory first: a full disk then fails in one atomic write, no torn zip left
    np.savez(buf, **arrays)
    atomic_write_bytes(chunk_path(Path(partial), c), buf.getvalue())
    return c, len(kept), time.process_time() - cpu0


def read_chunk(path: Path, names: list[str]) -> list[Episode]:
    with np.load(path) as z:
        a = {k: z[k] for k in z.files}
    episodes, so, sa = [], 0, 0
    for j, T in enumerate(a["length"]):
        T = int(T)
        name = names[int(a["demo"][j])]
        ep = Episode(
            observation=a["observation"][so:so + T + 1], achieved_goal=a["achieved_goal"][so:so + T + 1],
            desired_goal=a["desired_goal"][so:so + T + 1], actions=a["actions"][sa:sa + T],
            rewards=a["rewards"][sa:sa + T], terminations=a["terminations"][sa:sa + T],
            truncations=a["truncations"][sa:sa + T], success=a["success"][sa:sa + T], phase=a["phase"][sa:sa + T],
            attrs={"seed": int(a["env_seed"][j]), "demonstrator": name,
                   "success": bool(a["success"][sa + T - 1]), "source_index": int(a["index"][j])},
        )
        episodes.append(ep)
        so += T + 1
        sa += T
    return episodes


def chunk_counts(path: Path) -> tuple[int, int]:
    with np.load(path) as z:
        return int(z["length"].shape[0]), int(z["dropped"].shape[0])
