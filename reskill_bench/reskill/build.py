"""Skill models as artifacts: trained once per (dataset, config), then reused.

An artifact directory holds ``model.pt`` (the checkpoint), ``metrics.csv`` (one row per epoch),
``config.json`` and ``tb/`` (TensorBoard event files of the same curves). While one trains, the store's
partial directory for its key holds the training state after every epoch (``resume.pt``), so a build cut
off (Ctrl-C, a session's end) continues from its last finished epoch when asked for again.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path
from typing import Any

from reskill_bench.errors import UserError
from reskill_bench.io import atomic_write_csv, atomic_write_json
from reskill_bench.reskill.skill_config import SkillConfig

KIND = "skill-model"
#: bump when the training recipe's output changes for the same (dataset, config)
#: (2: the decoder leaves the task's velocity features out unless the config's decoder_velocities;
#: 3: the same training, keyed by the dataset's store key instead of its bytes' sha256)
RECIPE_VERSION = 3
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


def train_into(out_dir: Path, dataset_path: Path, config: SkillConfig, *, progress: bool = True,
               resume_file: Path | None = None) -> dict[str, Any]:
    """Load the dataset, train, and write the artifact's files into ``out_dir``; returns manifest extras.
    ``resume_file`` keeps the training state between epochs (see :func:`train_skill_model`)."""
    from reskill_bench.data import load_dataset, windows_from_dataset
    from reskill_bench.data.dataset import resolve_dataset_path
    from reskill_bench.reskill.model import save_skill_model
    from reskill_bench.reskill.train import train_skill_model

    data_hash = dataset_hash(dataset_path)
    dataset_path = resolve_dataset_path(dataset_path)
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


def skill_model_spec(dataset, config: SkillConfig, *, model: str = "reskill", progress: bool = False):
    """The :class:`~reskill_bench.methods.ArtifactSpec` of the skill model trained with ``config`` on the
    dataset of spec ``dataset``: what ``train-skills`` and every ReSkill trial build, so they share one entry.

    Keyed by the dataset's key, not its bytes (a dataset's bytes follow from its key), so a store holding the
    model is used without the dataset. Resumable (see :func:`~reskill_bench.reskill.train.train_skill_model`).
    """
    from reskill_bench.methods import ArtifactSpec

    def build(out: Path, deps, scratch: Path) -> dict[str, Any]:
        # The store builds next to the target: ``out``'s parent holds this kind's artifacts.
        twin = _version2_twin(out.parent, dataset.store_key(), model, config)
        if twin is not None:
            return _adopt(twin, out)
        return train_into(out, Path(deps["dataset"]), config, progress=progress, resume_file=scratch / RESUME_FILE)

    return ArtifactSpec(kind=KIND, params={"model": model, "config": config.to_dict()}, deps={"dataset": dataset},
                        build=build, version=RECIPE_VERSION, resumable=True)


def build_skill_model(dataset_path: str | os.PathLike, config: SkillConfig, *, model: str = "reskill",
                      store=None, progress: bool = True) -> tuple[Path, bool]:
    """The skill-model artifact for (the dataset file's parameters, config): ``(directory, trained_now)``."""
    from reskill_bench.data.collect import dataset_file_spec
    from reskill_bench.data.dataset import resolve_dataset_path
    from reskill_bench.store import ArtifactStore

    store = store or ArtifactStore()
    dataset_path = resolve_dataset_path(dataset_path)
    spec = skill_model_spec(dataset_file_spec(dataset_path), config, model=model, progress=progress)
    if spec.exists(store):
        return spec.path(store), False
    return spec.build_in(store, {"dataset": dataset_path}), True


# ----------------------------------------------------------------------------------------------------
# Models of recipe version 2, keyed by their dataset's bytes
# ----------------------------------------------------------------------------------------------------
#: the recipe versions whose models are the ones this recipe trains, keyed otherwise (2: by the dataset's sha256)
SAME_TRAINING_AS = (2,)


def _version2_twin(kind_dir: Path, dataset_key: str, model: str, config: SkillConfig) -> Path | None:
    """A model of version 2 among the store's skill models (``kind_dir``) trained with ``config`` on the
    dataset of store key ``dataset_key`` (its manifest's ``dataset_path``: ``<store>/dataset/<key>/data.hdf5``),
    or None."""
    from reskill_bench.data.collect import DATASET_KIND
    from reskill_bench.store import MANIFEST, canonical_json

    want = canonical_json({"model": model, "config": config.to_dict()})
    for manifest_file in sorted(kind_dir.glob(f"*/{MANIFEST}")):
        try:
            manifest = json.loads(manifest_file.read_text())
        except (OSError, ValueError):
            continue
        params = manifest.get("params") or {}
        used = Path(str(manifest.get("dataset_path") or ""))
        if (manifest.get("version") in SAME_TRAINING_AS and used.parent.name == dataset_key
                and used.parent.parent.name == DATASET_KIND
                and canonical_json({"model": params.get("model"), "config": params.get("config")}) == want):
            return manifest_file.parent
    return None


def _adopt(twin: Path, out: Path) -> dict[str, Any]:
    """Copy a version-2 model's files into ``out`` (the same training, so the same model); its manifest extras."""
    from reskill_bench.store import MANIFEST

    manifest = json.loads((twin / MANIFEST).read_text())
    for name in (MODEL_FILE, "metrics.csv", "config.json"):
        shutil.copy2(twin / name, out / name)
    kept = {k: v for k, v in manifest.items() if k not in ("kind", "key", "version", "params", "created", "files")}
    return {**kept, "adopted_from": f"{KIND}/{twin.name} (version {manifest.get('version')})"}
