"""Export a demonstration dataset as a Minari dataset directory, which ``minari.load_dataset`` opens.

A harness dataset file (:mod:`reskill_bench.data.dataset`) already stores its episodes the way Minari's
HDF5 storage does (``episode_<i>`` groups with ``observations/<key>``, ``actions``, ``rewards``,
``terminations``, ``truncations``, ``infos/<key>`` and ``id``/``seed``/``total_steps`` attributes), but
Minari cannot open the file on its own: ``minari.load_dataset(ID)`` looks for the directory
``<MINARI_DATASETS_PATH>/<ID>/data/`` holding ``main_data.hdf5`` *and* a ``metadata.json`` that names
the dataset id, the storage format, the Minari version and the serialised observation and action spaces.
:func:`export_to_minari` writes that directory: the HDF5 file copied byte for byte (Minari ignores the
harness's root attributes, so the copy is also still a harness dataset) and the ``metadata.json``, with the
spaces and ``env_spec`` taken from the task the dataset was collected on.

What was checked, against Minari 0.5.3 (:data:`MINARI_VERSION`; 0.5.4 lists 0.5.3 among the dataset
versions it reads, but needs numpy >= 2, so it was not run): ``load_dataset`` opens the export, episodes
iterate with the harness loader's arrays, ``recover_environment`` rebuilds the task when reskill-bench is
installed. One difference from a dataset written by Minari's own ``DataCollector`` remains, and is stated in
``metadata.json``'s description: ``infos/success`` and ``infos/phase`` have one row per step (T), where
Minari's convention is T + 1 (the reset's info first). The collector records the info after each step and
not the reset's (the Fetch tasks' reset info is empty; Meta-World's and robosuite's hold is_success=False),
and the export copies the file unchanged: ``infos/success[t]`` is ``info["is_success"]`` after action ``t``,
``infos/phase[t]`` the demonstrator's phase when it chose action ``t``. The arrays are not chunked, so
Minari can add episodes to an export but not lengthen one ("Only chunked datasets can be resized"), and
after it adds some the harness's root attributes no longer describe the file.

Writing needs no Minari: the space serialisation follows Minari's JSON format (``{"type": "Box",
"dtype", "shape", "low", "high"}``, ``{"type": "Dict", "subspaces": {...}}``) and is checked against
Minari's reader in ``tests/test_minari_export.py`` when Minari is installed (``pip install
'reskill-bench[minari]'``).
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path
from typing import Any

import h5py

from reskill_bench.data.dataset import read_metadata, resolve_dataset_path
from reskill_bench.errors import UserError

#: the Minari release the export was checked against (written as the dataset's ``minari_version``)
MINARI_VERSION = "0.5.3"
DATA_DIR = "data"
MAIN_FILE = "main_data.hdf5"
METADATA_FILE = "metadata.json"
NAMESPACE_METADATA_FILE = "namespace_metadata.json"

# Minari 0.5's id grammar, ``(namespace/)name-v<version>``: a namespace is two or more of [-_\w/] (no
# leading or trailing slash), a name has no slash. Minari makes the version compulsory in practice
# (parse_dataset_id calls int() on it). ASCII only here: a subset of what Minari accepts.
_NAMESPACE = r"[-_\w][-_\w/]*[-_\w]+"
_DATASET_ID = re.compile(rf"(?:(?P<namespace>{_NAMESPACE})/)?(?P<name>[-_\w]+?)-v(?P<version>\d+)", re.ASCII)

__all__ = ["export_to_minari", "parse_dataset_id", "minari_root", "serialize_space", "MINARI_VERSION"]


def _first_line(exc: BaseException) -> str:
    # h5py's messages run over several lines, and some carry none at all
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return lines[0] if lines else type(exc).__name__


def parse_dataset_id(dataset_id: str) -> tuple[str | None, str, int]:
    """(namespace, name, version) of a Minari dataset id such as ``reskill/fetch-place-multigoal/expert-v0``;
    a UserError for an id Minari would refuse."""
    m = _DATASET_ID.fullmatch(dataset_id)
    namespace = m.group("namespace") if m else None
    if m is None or (namespace is not None and "" in namespace.split("/")):
        raise UserError(f"bad Minari dataset id {dataset_id!r}: it must be (namespace/)name-v<version>, e.g. "
                        "reskill/fetch-place-multigoal/expert-v0 (ASCII letters, digits, '-' and '_'; a "
                        "namespace of two or more characters, '/' only between its parts)")
    return namespace, m.group("name"), int(m.group("version"))


def minari_root(root: str | os.PathLike | None = None) -> Path:
    """Where Minari keeps local datasets: ``root``, else ``$MINARI_DATASETS_PATH``, else
    ``~/.minari/datasets`` (Minari's own rule)."""
    if root is not None:
        return Path(root).expanduser()
    env = os.environ.get("MINARI_DATASETS_PATH")
    return Path(env).expanduser() if env else Path.home() / ".minari" / "datasets"


def serialize_space(space: Any) -> dict[str, Any]:
    """A Gymnasium space as Minari's JSON-able description (``metadata.json`` holds it dumped to a string)."""
    from gymnasium import spaces

    if isinstance(space, spaces.Box):
        return {"type": "Box", "dtype": str(space.dtype), "shape": list(space.shape),
                "low": space.low.tolist(), "high": space.high.tolist()}
    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "dtype": "int64", "start": int(space.start), "n": int(space.n)}
    if isinstance(space, spaces.Dict):
        return {"type": "Dict", "subspaces": {k: serialize_space(s) for k, s in space.spaces.items()}}
    if isinstance(space, spaces.Tuple):
        return {"type": "Tuple", "subspaces": [serialize_space(s) for s in space.spaces]}
    raise UserError(f"cannot export a {type(space).__name__} space to Minari (Box, Discrete, Dict, Tuple only)")


def _leaf_shapes(space: Any, prefix: str = "") -> dict[str, tuple[int, ...]]:
    """``{"observations/observation": (25,), ...}``: where each array of ``space`` lives in an episode group."""
    from gymnasium import spaces

    if isinstance(space, spaces.Dict):
        out: dict[str, tuple[int, ...]] = {}
        for k, s in space.spaces.items():
            out.update(_leaf_shapes(s, f"{prefix}/{k}"))
        return out
    if isinstance(space, spaces.Tuple):
        out = {}
        for i, s in enumerate(space.spaces):
            out.update(_leaf_shapes(s, f"{prefix}/_index_{i}"))
        return out
    return {prefix: tuple(space.shape)}


def _check_episodes(path: Path, obs_space: Any, action_space: Any) -> tuple[int, int]:
    """(episodes, steps) after checking, from shapes alone, that every episode holds what Minari will read
    and that its arrays fit the task's spaces; a UserError naming the first problem otherwise."""
    want = {**_leaf_shapes(obs_space, "observations"), **_leaf_shapes(action_space, "actions")}
    try:
        with h5py.File(path, "r") as f:
            n = int(f.attrs["total_episodes"])
            steps = 0
            for i in range(n):
                g = f[f"episode_{i}"]
                T = int(g["actions"].shape[0])
                for key, shape in want.items():
                    rows = T + 1 if key.startswith("observations") else T
                    if key not in g or g[key].shape != (rows, *shape):
                        got = g[key].shape if key in g else "missing"
                        raise UserError(f"{path}: episode {i}: {key} is {got}, the task's space needs "
                                        f"{(rows, *shape)} (was the dataset collected on another version "
                                        "of the task?)")
                for key in ("rewards", "terminations", "truncations"):
                    if g[key].shape != (T,):
                        raise UserError(f"corrupt dataset file {path}: episode {i}: {key} has "
                                        f"{g[key].shape[0]} rows for {T} steps")
                steps += T
            if int(f.attrs["total_steps"]) != steps:
                raise UserError(f"corrupt dataset file {path}: total_steps says {int(f.attrs['total_steps'])}, "
                                f"the episodes hold {steps}")
    except UserError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        raise UserError(f"corrupt dataset file {path}: {type(exc).__name__}: {_first_line(exc)}") from None
    return n, steps


def _description(md: dict[str, Any]) -> str:
    mix = ", ".join(f"{k} {v:.0%}" for k, v in sorted(md.get("demonstrators", {}).items()))
    return (f"reskill-bench demonstrations of the task {md['task']} ({md.get('gym_id')}): {md.get('episodes')} "
            f"episodes from scripted demonstrators ({mix}), noise {md.get('noise')}, seed {md.get('seed')}, "
            f"success rate {md.get('success_rate', float('nan')):.3f}. Episodes end by: "
            f"{md.get('episode_end_rule', md.get('episode_end'))}. infos/success (info['is_success'] after each "
            "step) and infos/phase (the demonstrator's phase index when it chose each action) have one row per "
            "step, not Minari's T+1: the reset's info is not recorded. The collection parameters are in "
            "the 'reskill_bench' key.")


def _metadata(md: dict[str, Any], env: Any, dataset_id: str, episodes: int, steps: int,
              size_bytes: int) -> dict[str, Any]:
    """``metadata.json``'s content, with the keys Minari 0.5.3's ``DataCollector`` writes."""
    from reskill_bench import __version__

    out: dict[str, Any] = {
        "total_episodes": episodes,
        "total_steps": steps,
        "data_format": "hdf5",
        "observation_space": json.dumps(serialize_space(env.observation_space)),
        "action_space": json.dumps(serialize_space(env.action_space)),
    }
    try:
        out["env_spec"] = env.spec.to_json()
    except (AttributeError, TypeError, ValueError):
        pass  # a spec with a callable in it cannot be written; Minari then cannot recover the env, only that
    out.update({
        "dataset_size": round(size_bytes / 1e6, 1),  # MB, as Minari reports it
        "dataset_id": dataset_id,
        "algorithm_name": "scripted demonstrators: " + ", ".join(sorted(md.get("demonstrators", {}))),
        "description": _description(md),
        "minari_version": MINARI_VERSION,
        # what recover_environment() needs to rebuild the task
        "requirements": [f"reskill-bench=={md.get('harness_version', __version__)}"],
        "reskill_bench": md,
    })
    return out


def _check_root(root: Path) -> None:
    """The datasets root is, or can be made, a writable directory."""
    if root.exists() and not root.is_dir():
        raise UserError(f"Minari datasets root {root} is not a directory")
    existing = next(p for p in (root, *root.absolute().parents) if p.exists())
    if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise UserError(f"cannot write the Minari datasets root {root}: {existing} is not a writable directory")


def _check_target(root: Path, dataset_id: str, namespace: str | None) -> Path:
    target = root / dataset_id
    if target.exists() or target.is_symlink():
        raise UserError(f"a Minari dataset {dataset_id!r} already exists at {target} (Minari never overwrites "
                        "one: remove it, or give a new version, e.g. -v1)")
    for parent in ([root / p for p in _namespace_levels(namespace)]):
        if parent.exists() and not parent.is_dir():
            raise UserError(f"cannot export to {target}: {parent} is a file, not a directory")
        if (parent / DATA_DIR).is_dir():
            raise UserError(f"cannot export to {target}: {parent} is itself a Minari dataset")
    return target


def _namespace_levels(namespace: str | None) -> list[str]:
    parts = namespace.split("/") if namespace else []
    return ["/".join(parts[:i + 1]) for i in range(len(parts))]


def _fsync_dir(d: Path) -> None:
    fd = os.open(d, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def export_to_minari(dataset_path: str | os.PathLike, dataset_id: str,
                     root: str | os.PathLike | None = None) -> Path:
    """Write the harness dataset at ``dataset_path`` (a file, or a store artifact directory holding one) as the
    Minari dataset ``dataset_id`` under ``root`` (default: ``$MINARI_DATASETS_PATH``, else
    ``~/.minari/datasets``); returns ``<root>/<dataset_id>``.

    The source is never modified. The directory appears complete or not at all (built in a hidden staging
    directory, then renamed); namespace directories get Minari's empty ``namespace_metadata.json`` where they
    lack one. A missing, corrupt or foreign dataset, a bad id, or an existing target is a UserError.
    """
    from reskill_bench.tasks import get_task

    namespace, name, version = parse_dataset_id(dataset_id)
    if not str(dataset_path).strip():
        raise UserError("no dataset given")
    src = resolve_dataset_path(dataset_path)
    md = read_metadata(src)  # refuses a missing, corrupt or foreign file
    root = minari_root(root)
    _check_root(root)
    target = _check_target(root, dataset_id, namespace)
    if "task" not in md:
        raise UserError(f"corrupt dataset file {src}: its metadata names no task")
    env = get_task(md["task"]).make()
    try:
        episodes, steps = _check_episodes(src, env.observation_space, env.action_space)
        metadata = _metadata(md, env, dataset_id, episodes, steps, src.stat().st_size)
    finally:
        env.close()

    target.parent.mkdir(parents=True, exist_ok=True)
    staging = target.parent / f".{name}-v{version}.export-{os.getpid()}"
    try:
        data = staging / DATA_DIR
        data.mkdir(parents=True)
        shutil.copyfile(src, data / MAIN_FILE)
        with open(data / METADATA_FILE, "w") as fh:
            json.dump(metadata, fh)
        for p in (data / MAIN_FILE, data / METADATA_FILE):
            with open(p, "rb+") as fh:
                os.fsync(fh.fileno())
        _fsync_dir(data)
        if target.exists():  # another exporter got there first
            raise UserError(f"a Minari dataset {dataset_id!r} already exists at {target}")
        os.rename(staging, target)
        _fsync_dir(target.parent)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    for level in _namespace_levels(namespace):
        marker = root / level / NAMESPACE_METADATA_FILE
        if not marker.exists():
            marker.write_text("{}")
    return target
