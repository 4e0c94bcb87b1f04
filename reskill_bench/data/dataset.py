"""The demonstration dataset format: one HDF5 file with Minari-style episode groups, plus its loader.

Layout (``h5py``; every array is one episode's, T = its number of steps)::

    /                                   attrs: format="reskill-bench/demonstrations", format_version=1,
                                               total_episodes, total_steps, metadata (JSON, see below)
    /episode_<i>/                       attrs: id, total_steps, seed, demonstrator, success, source_index
        observations/observation        float64 (T+1, obs_dim)   the env's obs['observation'], first and last included
        observations/achieved_goal      float64 (T+1, 3)
        observations/desired_goal       float64 (T+1, 3)
        actions                         float32 (T, 4)
        rewards                         float64 (T,)
        terminations                    bool (T,)                true at the step where the episode succeeded
        truncations                     bool (T,)                true at the horizon of an episode that did not
        infos/success                   bool (T,)                info['is_success'] after each step
        infos/phase                     int8 (T,)                the demonstrator's state-machine phase index

The episode groups, their ``observations`` sub-group for a dict observation space and the
``actions/rewards/terminations/truncations/infos`` names are those of Minari's HDF5 storage
(``main_data.hdf5``), so plain-h5py tools read the episodes directly. The file is self-contained: the
dataset metadata lives in the root's ``metadata`` attribute (JSON). Minari itself cannot open it:
``minari.load_dataset`` needs a dataset directory with a ``metadata.json`` (id, format, Minari version,
serialised spaces) beside ``main_data.hdf5``, which :mod:`reskill_bench.data.minari_export` writes
(``reskill-bench export-minari``). ``infos`` hold T rows, not Minari's T+1 (the reset's info is not recorded).

``metadata`` holds: task, gym_id, horizon, demonstrators (the controller mix and its probabilities),
noise, seed, episodes_requested, episodes (kept), episodes_dropped (11 steps or fewer), attempts,
success_rate (over kept episodes), per-demonstrator counts and success rates, min_steps, harness_version,
the parameter hash, and the ending rule.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from reskill_bench.data.windows import Windows
from reskill_bench.errors import UserError, first_line

FORMAT = "reskill-bench/demonstrations"
FORMAT_VERSION = 1
#: the dataset file's name inside a store artifact directory
DATA_FILE = "data.hdf5"


@dataclass
class Episode:
    """One demonstration episode (arrays as in the file layout)."""

    observation: np.ndarray
    achieved_goal: np.ndarray
    desired_goal: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    success: np.ndarray
    phase: np.ndarray
    attrs: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.actions.shape[0])

    @property
    def succeeded(self) -> bool:
        return bool(self.success[-1]) if len(self.success) else False

    def skill_states(self) -> np.ndarray:
        """(T+1, obs_dim + 3): observation ++ desired_goal at every step, the skill state of a
        demonstration task."""
        return np.concatenate([self.observation, self.desired_goal], axis=1)


@dataclass
class Dataset:
    """A loaded demonstration dataset: its metadata and its episodes (all in memory)."""

    path: Path
    metadata: dict[str, Any]
    episodes: list[Episode]

    def __len__(self) -> int:
        return len(self.episodes)

    def __iter__(self) -> Iterator[Episode]:
        return iter(self.episodes)

    @property
    def total_steps(self) -> int:
        return sum(len(e) for e in self.episodes)

    @property
    def success_rate(self) -> float:
        return float(np.mean([e.succeeded for e in self.episodes])) if self.episodes else 0.0


def _check_room(path: Path, episodes: list[Episode]) -> None:
    """Refuse (``OSError`` ENOSPC, naming ``path``) a dataset the disk has no room for, before writing it:
    HDF5 fails late on a full disk, at close, and h5py may then crash the process instead of raising.
    The estimate is the arrays' bytes plus 8 KB of HDF5 metadata per episode (measured: about 6.3 KB)."""
    import errno
    import shutil

    need = 65536 + sum(8192 + sum(getattr(ep, name).nbytes for name in ("observation", "achieved_goal",
                       "desired_goal", "actions", "rewards", "terminations", "truncations", "success", "phase"))
                       for ep in episodes)
    try:
        free = shutil.disk_usage(path.parent).free
    except OSError:
        return  # the write itself will say what is wrong
    if free < need:
        raise OSError(errno.ENOSPC, f"No space left on device (the dataset needs about {need / 1e6:.1f} MB, "
                                    f"{free / 1e6:.1f} MB are free)", str(path))


def write_dataset(path: str | os.PathLike, episodes: list[Episode], metadata: dict[str, Any]) -> Path:
    """Write ``episodes`` and ``metadata`` to ``path`` atomically (temp file, fsync, ``os.replace``)."""
    path = Path(path)
    _check_room(path, episodes)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = FORMAT
            f.attrs["format_version"] = FORMAT_VERSION
            f.attrs["total_episodes"] = len(episodes)
            f.attrs["total_steps"] = int(sum(len(e) for e in episodes))
            f.attrs["metadata"] = json.dumps(metadata, sort_keys=True)
            for i, ep in enumerate(episodes):
                g = f.create_group(f"episode_{i}")
                g.attrs["id"] = i
                g.attrs["total_steps"] = len(ep)
                for k, v in ep.attrs.items():
                    g.attrs[k] = v
                o = g.create_group("observations")
                o.create_dataset("observation", data=ep.observation)
                o.create_dataset("achieved_goal", data=ep.achieved_goal)
                o.create_dataset("desired_goal", data=ep.desired_goal)
                g.create_dataset("actions", data=ep.actions.astype(np.float32))
                g.create_dataset("rewards", data=ep.rewards)
                g.create_dataset("terminations", data=ep.terminations.astype(bool))
                g.create_dataset("truncations", data=ep.truncations.astype(bool))
                info = g.create_group("infos")
                info.create_dataset("success", data=ep.success.astype(bool))
                info.create_dataset("phase", data=ep.phase.astype(np.int8))
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def resolve_dataset_path(path: str | os.PathLike) -> Path:
    """A dataset file, given the file or a store artifact directory that holds one."""
    p = Path(path).expanduser()
    if p.is_dir():
        p = p / DATA_FILE
    return p


def _open(p: Path) -> h5py.File:
    if not p.exists():
        hint = " (an interrupted collection leaves only a .partial directory)" if Path(
            f"{p}.partial").exists() else ""
        raise UserError(f"dataset not found: {p}{hint}")
    try:
        f = h5py.File(p, "r")
    except OSError as exc:
        raise UserError(f"corrupt dataset file {p}: {first_line(exc)}") from None
    if f.attrs.get("format") != FORMAT:
        f.close()
        raise UserError(f"{p} is not a reskill-bench demonstration dataset (no format={FORMAT!r})")
    return f


def read_metadata(path: str | os.PathLike) -> dict[str, Any]:
    """Only the dataset's metadata (fast: no episode is read). Same errors as :func:`load_dataset`."""
    p = resolve_dataset_path(path)
    try:
        with _open(p) as f:
            return json.loads(f.attrs["metadata"])
    except UserError:
        raise
    except (OSError, KeyError, ValueError) as exc:
        raise UserError(f"corrupt dataset file {p}: {type(exc).__name__}: {first_line(exc)}") from None


_FIELDS = (("observation", b"observations/observation"), ("achieved_goal", b"observations/achieved_goal"),
           ("desired_goal", b"observations/desired_goal"), ("actions", b"actions"), ("rewards", b"rewards"),
           ("terminations", b"terminations"), ("truncations", b"truncations"), ("success", b"infos/success"),
           ("phase", b"infos/phase"))


def _read(fid, name: bytes) -> np.ndarray:
    # h5py's low-level API: a third less time per dataset than f[name][()], which matters at 9 datasets
    # per episode and tens of thousands of episodes (about 2 ms per episode in all).
    d = h5py.h5d.open(fid, name)
    out = np.empty(d.shape, dtype=d.dtype)
    if out.size:
        d.read(h5py.h5s.ALL, h5py.h5s.ALL, out)
    return out


def load_dataset(path: str | os.PathLike) -> Dataset:
    """Load a dataset file (or a store artifact directory holding ``data.hdf5``) into memory.

    A missing, truncated, corrupt or foreign file is a :class:`~reskill_bench.errors.UserError` with one
    line that names the path (``reskill-bench`` prints it and exits with status 2). Loading costs about
    2 ms per episode (HDF5's per-dataset overhead): ~20 s for 10,000 episodes.
    """
    p = resolve_dataset_path(path)
    try:
        with _open(p) as f:
            metadata = json.loads(f.attrs["metadata"])
            n = int(f.attrs["total_episodes"])
            episodes = []
            for i in range(n):
                g = f[f"episode_{i}"]
                prefix = f"episode_{i}/".encode()
                arrays = {k: _read(f.id, prefix + name) for k, name in _FIELDS}
                episodes.append(Episode(**arrays, attrs={k: _attr(v) for k, v in g.attrs.items()}))
    except UserError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        raise UserError(f"corrupt dataset file {p}: {type(exc).__name__}: {first_line(exc)}") from None
    for ep in episodes:
        if ep.observation.shape[0] != len(ep) + 1:
            raise UserError(f"corrupt dataset file {p}: episode {ep.attrs.get('id')} has inconsistent lengths")
    return Dataset(path=p, metadata=metadata, episodes=episodes)


def _attr(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, bytes):
        return v.decode()
    return v


def split_episodes(n: int, val_fraction: float = 0.1, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Episode indices (train, val): a seeded permutation, at least one validation episode when
    ``val_fraction > 0`` and there are two or more episodes."""
    if not 0.0 <= val_fraction < 1.0:
        raise UserError(f"val_fraction must be in [0, 1), got {val_fraction}")
    perm = np.random.default_rng(seed).permutation(n)
    n_val = int(round(n * val_fraction))
    if val_fraction > 0 and n >= 2:
        n_val = max(1, n_val)
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])


def _windows(episodes: list[Episode], ids: np.ndarray, horizon: int, stride: int) -> Windows:
    states, actions, owners = [], [], []
    for i in ids:
        ep = episodes[int(i)]
        T = len(ep)
        if T < horizon:
            continue
        s = ep.skill_states()[:T].astype(np.float32)  # state at step t, before action t
        a = ep.actions.astype(np.float32)
        starts = np.arange(0, T - horizon + 1, stride)
        idx = starts[:, None] + np.arange(horizon)[None, :]
        states.append(s[idx])
        actions.append(a[idx])
        owners.append(np.full(len(starts), int(i), dtype=np.int64))
    if not states:
        ds = episodes[0].observation.shape[1] + 3 if episodes else 0
        da = episodes[0].actions.shape[1] if episodes else 0
        return Windows(np.zeros((0, horizon, ds), np.float32), np.zeros((0, horizon, da), np.float32),
                       np.zeros((0,), np.int64))
    return Windows(np.concatenate(states), np.concatenate(actions), np.concatenate(owners))


def windows_from_dataset(
    dataset: Dataset | str | os.PathLike,
    horizon: int = 10,
    val_fraction: float = 0.1,
    seed: int = 0,
    *,
    stride: int = 1,
    successful_only: bool = True,
) -> tuple[Windows, Windows]:
    """H-step (skill state, action) windows, split into (train, val) by episode.

    The skill state at step t is ``observation[t] ++ desired_goal[t]`` (what the skill model and the
    state-conditioned prior see); the window holds the H actions taken from there. Every start
    ``0, stride, 2*stride, ...`` with a full window inside the episode gives one window. By default only
    successful episodes are used: skills are learned from demonstrations that worked (the dataset keeps the
    failures so its success rate is honest). ``Windows.episodes`` holds the dataset episode index.
    """
    if horizon < 1:
        raise UserError(f"horizon must be >= 1, got {horizon}")
    if stride < 1:
        raise UserError(f"stride must be >= 1, got {stride}")
    ds = dataset if isinstance(dataset, Dataset) else load_dataset(dataset)
    keep = np.array([i for i, e in enumerate(ds.episodes) if e.succeeded or not successful_only], dtype=np.int64)
    tr, va = split_episodes(len(keep), val_fraction, seed)
    return _windows(ds.episodes, keep[tr], horizon, stride), _windows(ds.episodes, keep[va], horizon, stride)
