"""Skill models as artifacts: trained once per (dataset content, config), then reused.

An artifact directory holds ``model.pt`` (the checkpoint), ``metrics.csv`` (one row per epoch),
``config.json`` and ``tb/`` (TensorBoard event files of the same curves). While one trains, the store's
partial directory for its key holds the training state after every epoch (``resume.pt``), so a build cut
off (Ctrl-C, a session's end) continues from its last finished epoch when asked for again.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path
from typing import Any

from reskill_bench.errors import UserError
from reskill_bench.io import atomic_write_csv, atomic_write_json
from reskill_bench.reskill.skill_config import SkillConfig

KIND = "skill-model"
#: bump when the training recipe's output changes for the same (dataset, config)
#: (2: the decoder leaves the task's velocity features out unless the config's decoder_velocities)
RECIPE_VERSION = 2
MODEL_FILE = "model.pt"
#: the training state of an unfinished build, in the store's partial directory for its key
RESUME_FILE = "resume.pt"


def dataset_hash(path: str | os.PathLike) -> str:
    """sha256 of a dataset file's bytes (given the file or the store artifact directory holding it)."""
    from reskill_bench.data.dataset import resolve_dataset_path

    path = resolve_dataset_path(path)
    if not path.is_file():
        raise UserError(f"dataset not found: {path}")
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def artifact_params(model: str, data_hash: str, config: SkillConfig) -> dict[str, Any]:
    """What a skill-model artifact's key is the hash of."""
    return {"model": model, "dataset_sha256": data_hash, "config": config.to_dict()}


def train_into(out_dir: Path, dataset_path: Path, config: SkillConfig, *, data_hash: str,
               progress: bool = True, resume_file: Path | None = None) -> dict[str, Any]:
    """Load the dataset, train, and write the artifact's files into ``out_dir``; returns manifest extras.
    ``resume_file`` keeps the training state between epochs (see :func:`train_skill_model`)."""
    from reskill_bench.data import load_dataset, windows_from_dataset
    from reskill_bench.reskill.model import save_skill_model
    from reskill_bench.reskill.train import train_skill_model

    ds = load_dataset(dataset_path)
    velocity_dims = _velocity_dims(ds.metadata)
    train, val = windows_from_dataset(ds, horizon=config.horizon, val_fraction=config.val_fraction,
                                      seed=config.seed)
    rows: list[dict[str, Any]] = []
    writer = None
    try:
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(log_dir=str(out_dir / "tb"))
    except ImportError:  # tensorboard is a declared dependency; without it only the CSV is written
        writer = None

    def on_epoch(row: dict[str, Any]) -> None:
        rows.append(row)
        atomic_write_csv(out_dir / "metrics.csv", rows, first=["epoch"])
        if writer is not None:
            for k, v in row.items():
                if k != "epoch":
                    split, _, name = k.partition("_")
                    writer.add_scalar(f"{name}/{split}" if name else k, v, row["epoch"])
            writer.flush()

    atomic_write_json(out_dir / "config.json", config.to_dict())
    try:
        model, history = train_skill_model(train, val, config, progress=progress, on_epoch=on_epoch,
                                           velocity_dims=velocity_dims, resume_file=resume_file)
    finally:
        if writer is not None:
            writer.close()
    wall = float(history[-1]["wall_s"])  # the loop's own clock, summed over the runs a resumed build took
    final = {k: v for k, v in history[-1].items()}
    meta = {
        "dataset_path": str(Path(dataset_path).expanduser().resolve()), "dataset_sha256": data_hash,
        "train_windows": len(train), "val_windows": len(val), "train_episodes": int(len(set(train.episodes.tolist()))),
        "final": final, "train_wall_s": wall,
    }
    save_skill_model(model, out_dir / MODEL_FILE, meta=meta)
    return {"final": final, "train_windows": len(train), "val_windows": len(val), "train_wall_s": wall,
            "s_per_epoch": wall / max(len(history), 1), "dataset_path": meta["dataset_path"]}


def _velocity_dims(metadata: dict[str, Any]) -> tuple[int, ...]:
    """The velocity features of the dataset's skill state, from its task's registration (none if unknown)."""
    from reskill_bench.tasks import get_task

    try:
        return tuple(get_task(str(metadata.get("task"))).skill_state_velocity_dims)
    except UserError:
        return ()


def find_skill_model(store, dataset_file: Path | None, dataset_key: str | None, config: SkillConfig, *,
                     model: str = "reskill") -> Path | None:
    """The stored skill model for ``config`` on a dataset, found without building anything; None if absent.

    With the dataset file here, its content hash gives the key, exactly as :func:`build_skill_model` computes
    it. Without it (a fresh machine that imported a shipped skill model), the store's skill models are
    searched for one trained with ``config`` on the dataset of store key ``dataset_key``, as its manifest's
    ``dataset_path`` records: the dataset's key fixes everything it is built from, and the model found is the
    very one the shipped results were trained with, so the dataset need not be rebuilt to use it.
    """
    from reskill_bench.store import canonical_json

    if dataset_file is not None:
        key = store.key(KIND, artifact_params(model, dataset_hash(dataset_file), config), RECIPE_VERSION)
        return store.path(KIND, key) if store.exists(KIND, key) else None
    if dataset_key is None:
        return None
    want = canonical_json({"model": model, "config": config.to_dict()})
    for key in store.list(KIND):
        manifest = store.manifest(KIND, key)
        params = manifest.get("params") or {}
        if (manifest.get("version") == RECIPE_VERSION and trained_on_dataset_key(manifest) == dataset_key
                and canonical_json({"model": params.get("model"), "config": params.get("config")}) == want):
            return store.path(KIND, key)
    return None


def trained_on_dataset_key(manifest: dict[str, Any]) -> str | None:
    """The store key of the dataset a skill model was trained on, read from its manifest's ``dataset_path``
    (``<store>/dataset/<key>/data.hdf5``); None when that dataset was not a store artifact."""
    from reskill_bench.data.collect import DATASET_KIND

    path = Path(str(manifest.get("dataset_path") or ""))
    return path.parent.name if path.parent.parent.name == DATASET_KIND else None


def build_skill_model(dataset_path: str | os.PathLike, config: SkillConfig, *, model: str = "reskill",
                      store=None, progress: bool = True) -> tuple[Path, bool]:
    """The skill-model artifact for (dataset content, config): ``(directory, trained_now)``."""
    from reskill_bench.data.dataset import resolve_dataset_path
    from reskill_bench.store import ArtifactStore

    store = store or ArtifactStore()
    dataset_path = resolve_dataset_path(dataset_path)
    data_hash = dataset_hash(dataset_path)
    params = artifact_params(model, data_hash, config)
    key = store.key(KIND, params, RECIPE_VERSION)
    if store.exists(KIND, key):
        return store.path(KIND, key), False
    # The training state outlives an interrupted build: a rerun continues from the last finished epoch.
    partial = store.partial_dir(KIND, key)
    partial.mkdir(parents=True, exist_ok=True)
    path = store.build(KIND, params, lambda tmp: train_into(tmp, dataset_path, config, data_hash=data_hash,
                                                             progress=progress, resume_file=partial / RESUME_FILE),
                       RECIPE_VERSION)
    shutil.rmtree(partial, ignore_errors=True)
    return path, True
