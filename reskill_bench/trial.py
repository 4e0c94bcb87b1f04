"""One trial, from its config to a ready agent: the one place that builds a trial.

A trial is (task, method, seed, budget, method settings, artifact settings): a :class:`TrialConfig`.
:func:`resolve` validates it into a :class:`ResolvedTrial` (the task, the method, the method's config, and
the resolved dict whose content hash names the trial: ``config.json``); :meth:`ResolvedTrial.artifacts`
gives the offline prerequisites it needs; :func:`build` resolves those through the artifact store
(building what is missing), seeds everything and builds the agent. The runner (training), the policies
(rendering, ``policy_from_run``) and the sweep's expansion all go through these functions, so a trial is
built the same way wherever it is used. Checkpoints (:meth:`ResolvedTrial.checkpoint_path`,
:func:`load_checkpoint`) live here too: the runner writes them, the policies read them.
"""

from __future__ import annotations

import dataclasses
import json
import random
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pydantic

from reskill_bench.checks import EpisodesInt, SeedInt, StepsInt, bounded_int
from reskill_bench.errors import UserError, first_line
from reskill_bench.methods import ArtifactSettings, ArtifactSpec, Method, artifact_settings, get_method
from reskill_bench.settings import config_identity
from reskill_bench.store import digest
from reskill_bench.tasks import TaskSpec, get_task

CheckpointInt = bounded_int(1, 10**6)


class TrialConfig(pydantic.BaseModel):
    """Everything that determines a trial's result (its hash names its checkpoint)."""

    model_config = pydantic.ConfigDict(extra="forbid", frozen=True)

    task: str
    method: str
    seed: SeedInt = 0
    env_steps: StepsInt = 100_000
    eval_every: StepsInt = 10_000
    eval_episodes: EpisodesInt = 20
    #: write a checkpoint after every k-th evaluation
    checkpoint_every: CheckpointInt = 1
    #: method settings (``--set key=value``), validated against the method's config class
    settings: dict[str, Any] = pydantic.Field(default_factory=dict)
    artifacts: str | ArtifactSettings = "default"

    def artifact_settings(self) -> ArtifactSettings:
        return artifact_settings(self.artifacts)


def content_hash(obj: Any) -> str:
    """A trial's hash: :func:`reskill_bench.store.digest` of its resolved config (sorted-key JSON)."""
    return digest(obj, plain=False)


@dataclass(frozen=True)
class ResolvedTrial:
    """A validated trial: its config, task, method and the method's config, and ``resolved``, the dict
    ``config.json`` holds (its ``hash`` names the trial)."""

    config: TrialConfig
    task: TaskSpec
    method: Method
    method_config: Any
    resolved: dict[str, Any]

    @property
    def hash(self) -> str:
        return self.resolved["hash"]

    def artifacts(self) -> dict[str, ArtifactSpec]:
        """The offline prerequisites the trial needs, by name (from its method)."""
        return self.method.artifacts(self.task, self.method_config, self.config.artifact_settings())

    def checkpoint_path(self, run_dir: Path, cache_dir: Path | None = None) -> Path:
        return checkpoint_path(self.resolved, run_dir, cache_dir)


def resolve(config: TrialConfig) -> ResolvedTrial:
    """Validate names and settings into a :class:`ResolvedTrial` (a UserError names what is wrong)."""
    task = get_task(config.task)
    method = get_method(config.method)
    method_config = method.make_config(config.settings, task=task.name)
    method.check_config(method_config, task)
    resolved = {
        "task": task.name, "method": config.method,
        "method_class": f"{type(method).__module__}:{type(method).__name__}",
        "seed": config.seed, "env_steps": config.env_steps, "eval_every": config.eval_every,
        "eval_episodes": config.eval_episodes, "settings": dict(config.settings),
        "method_config": config_identity(method_config),
        "artifacts": dataclasses.asdict(config.artifact_settings()),
    }
    resolved["hash"] = content_hash(resolved)
    return ResolvedTrial(config, task, method, method_config, resolved)


def resolve_config(config: TrialConfig) -> tuple[TaskSpec, Method, Any, dict[str, Any]]:
    """:func:`resolve` as a tuple: (task, method, method config, resolved dict)."""
    t = resolve(config)
    return t.task, t.method, t.method_config, t.resolved


def config_from_run(cfg: Mapping[str, Any]) -> TrialConfig:
    """The :class:`TrialConfig` a run directory's ``config.json`` was resolved from (a UserError when this
    code cannot rebuild it)."""
    from reskill_bench.methods import ARTIFACT_PROFILES

    keys = ("task", "method", "seed", "env_steps", "eval_every", "eval_episodes")
    missing = [k for k in keys if k not in cfg]
    if missing:
        raise UserError(f"config.json lacks {', '.join(missing)}")
    artifacts: Any = cfg.get("artifacts", "default")
    try:
        if isinstance(artifacts, dict):  # the profile it names, if it is one; else the settings themselves
            text = json.dumps(artifacts, sort_keys=True)
            named = [n for n, p in ARTIFACT_PROFILES.items()
                     if json.dumps(dataclasses.asdict(p), sort_keys=True) == text]
            if named:
                artifacts = named[0]
            else:
                overrides = tuple((k, tuple(v) if isinstance(v, list) else v)
                                  for k, v in artifacts.get("skill_overrides", []))
                artifacts = ArtifactSettings(**{**artifacts, "skill_overrides": overrides})
        return TrialConfig(**{k: cfg[k] for k in keys}, settings=cfg.get("settings") or {}, artifacts=artifacts)
    except (pydantic.ValidationError, TypeError, ValueError) as exc:
        text = " ".join(str(exc).split())[:160]
        raise UserError(f"config.json does not describe a trial this code can rebuild ({text})") from None


# -------------------------------------------------------------------------------------------------
# Artifacts and the agent
# -------------------------------------------------------------------------------------------------
def resolve_artifacts(specs: Mapping[str, ArtifactSpec], store=None) -> dict[str, Path]:
    """Built paths of the given artifacts, building what the store lacks and what that needs: an artifact
    already in the store is used as it is, without its dependencies; a record-only entry gets the path it
    has or would have in the store (see :attr:`ArtifactSpec.record_only`)."""
    if not specs:
        return {}
    from reskill_bench.store import ArtifactStore

    store = store or ArtifactStore()

    def resolve_one(spec: ArtifactSpec) -> Path:
        if spec.exists(store):  # complete: its dependencies are not needed (a shipped prior, no dataset)
            return spec.path(store)
        return spec.build_in(store, {name: resolve_one(d) for name, d in spec.deps.items()})

    return {name: spec.path(store) if spec.record_only else resolve_one(spec) for name, spec in specs.items()}


def seed_everything(seed: int) -> None:
    import torch

    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


@dataclass
class Built:
    """A built trial: its agent and the artifact paths it was built with."""

    trial: ResolvedTrial
    agent: Any
    artifacts: dict[str, Path]


def build(trial: ResolvedTrial, store=None, *, require_built: bool = False, what: str = "") -> Built:
    """The trial's agent, ready to learn or to load a checkpoint: its artifacts resolved through ``store``
    (built where missing, unless ``require_built``: then a missing one is a UserError that starts with
    ``what``), the seeds set, the method's agent built."""
    specs = trial.artifacts()
    if require_built and specs:
        from reskill_bench.store import ArtifactStore

        store = store or ArtifactStore()
        absent = [name for name, spec in specs.items() if not spec.record_only and not spec.exists(store)]
        if absent:
            raise UserError(f"{what or 'the trial'} needs artifact(s) {', '.join(absent)} that are not in the "
                            f"store ({store.root}); `reskill-bench artifacts import` the ones shipped with the "
                            f"results, or `reskill-bench run` with the run's settings builds them")
    artifacts = resolve_artifacts(specs, store)
    seed_everything(trial.config.seed)
    task = trial.task
    try:
        agent = trial.method.build_agent(task, trial.method_config, trial.config.seed, artifacts,
                                         lambda: task.make())
    except AssertionError as exc:  # learners (SB3) assert on their hyperparameters
        raise UserError(f"method {trial.config.method}: its learner refuses these settings: "
                        f"{first_line(exc)}") from None
    return Built(trial, agent, artifacts)


# -------------------------------------------------------------------------------------------------
# Checkpoints
# -------------------------------------------------------------------------------------------------
def default_cache_dir() -> Path:
    """The cache root (checkpoints and artifacts): :func:`reskill_bench.store.default_root`, the one rule
    every command uses (on a cluster: shared storage)."""
    from reskill_bench.store import default_root

    return default_root()


def checkpoint_path(resolved: Mapping[str, Any], out_dir: Path, cache_dir: Path | None = None) -> Path:
    """Checkpoints live in the cache, named by the config hash and the run directory they belong to."""
    key = content_hash({"config": resolved["hash"], "out": str(Path(out_dir).resolve())})
    return (cache_dir or default_cache_dir()) / "checkpoints" / key / "checkpoint.pt"


def load_checkpoint(path: Path, config_hash: str | None = None) -> dict[str, Any]:
    """A trial checkpoint's contents (:func:`reskill_bench.io.load_checkpoint`); a corrupt file, or one of
    another config than ``config_hash``, is a UserError naming it (the file is left in place)."""
    from reskill_bench.io import load_checkpoint as load

    ckpt = load(path, None, "checkpoint", hint="; it is corrupt or foreign: move it away to start over")
    if config_hash is not None and ckpt.get("config_hash") != config_hash:
        raise UserError(f"checkpoint {path} belongs to another config; move it away to start over")
    return ckpt


__all__ = ["Built", "ResolvedTrial", "TrialConfig", "build", "checkpoint_path", "config_from_run", "content_hash",
           "default_cache_dir", "load_checkpoint", "resolve", "resolve_artifacts", "resolve_config",
           "seed_everything"]
