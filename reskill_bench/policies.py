"""A policy ready to act: a run directory's final agent, or an evaluation-only method's (``scripted``).

:func:`policy_from_run` rebuilds the agent from the run's ``config.json`` as the runner builds it and loads
the run's last checkpoint as the runner's resume path does. The runner writes a checkpoint after the last
evaluation and keeps it in the cache (named by the config hash and the run directory's absolute path), so
for a complete run it is the final policy. A run directory that was moved is matched to its checkpoint by
config hash and last evaluation row; a run trained with another cache has none here (a one-line UserError).
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from reskill_bench.errors import UserError


@dataclass
class Policy:
    """An agent ready to act, with what the video's caption and the command's summary say about it."""

    agent: Any
    task: Any
    method: str
    seed: int = 0
    env_steps: int = 0
    note: str = ""

    @property
    def label(self) -> str:
        return f"{self.task.name} / {self.method} / seed {self.seed}"


def _trial_from_config(cfg: dict[str, Any]):
    """The :class:`~reskill_bench.runner.TrialConfig` a run directory's ``config.json`` was resolved from."""
    import pydantic

    try:
        return _build_trial(cfg)
    except (pydantic.ValidationError, TypeError, ValueError) as exc:
        text = " ".join(str(exc).split())[:160]
        raise UserError(f"config.json does not describe a trial this code can rebuild ({text})") from None


def _build_trial(cfg: dict[str, Any]):
    from reskill_bench.methods import ARTIFACT_PROFILES, ArtifactSettings
    from reskill_bench.runner import TrialConfig

    artifacts: Any = cfg.get("artifacts", "default")
    if isinstance(artifacts, dict):  # the profile it names, if it is one; else the settings themselves
        text = json.dumps(artifacts, sort_keys=True)
        named = [n for n, p in ARTIFACT_PROFILES.items() if json.dumps(dataclasses.asdict(p), sort_keys=True) == text]
        if named:
            artifacts = named[0]
        else:
            overrides = tuple((k, tuple(v) if isinstance(v, list) else v)
                              for k, v in artifacts.get("skill_overrides", []))
            artifacts = ArtifactSettings(**{**artifacts, "skill_overrides": overrides})
    keys = ("task", "method", "seed", "env_steps", "eval_every", "eval_episodes")
    missing = [k for k in keys if k not in cfg]
    if missing:
        raise UserError(f"config.json lacks {', '.join(missing)}")
    return TrialConfig(**{k: cfg[k] for k in keys}, settings=cfg.get("settings") or {}, artifacts=artifacts)


def _moved_checkpoint(cache_dir: Path, config_hash: str, summary: dict[str, Any]) -> Path | None:
    """A checkpoint of this config whose last row matches the run's summary: the run directory was moved
    (checkpoints are named by the run directory's absolute path as well as the config hash)."""
    import torch

    for path in sorted((cache_dir / "checkpoints").glob("*/checkpoint.pt")):
        try:
            ckpt = torch.load(path, map_location="cpu", weights_only=True)
        except Exception:  # noqa: BLE001  (a torn or foreign file is simply not this run's)
            continue
        if not isinstance(ckpt, dict):
            continue
        rows = ckpt.get("rows") or [{}]
        if (ckpt.get("config_hash") == config_hash
                and ckpt.get("env_steps") == summary.get("env_steps")
                and rows[-1].get("success_rate") == summary.get("final_success_rate")):
            return path
    return None


def policy_from_run(run_dir: str | os.PathLike, *, store=None, cache_dir: Path | None = None) -> Policy:
    """The final policy of a run directory: its agent rebuilt from ``config.json`` and its last checkpoint
    (the final one for a complete run) loaded, as the runner's resume path does."""
    import torch

    from reskill_bench.io import read_json
    from reskill_bench.runner import (RunDir, checkpoint_path, default_cache_dir, load_checkpoint, resolve_artifacts,
                                      resolve_config, seed_everything)

    run = RunDir(Path(run_dir).expanduser())
    if not run.config.is_file():
        raise UserError(f"{run.path} is not a run directory (no config.json)")
    try:
        cfg = read_json(run.config)
    except (OSError, ValueError):
        raise UserError(f"{run.config} is unreadable") from None
    summary = read_json(run.summary) if run.summary.is_file() else {}
    trial = _trial_from_config(cfg)
    task, method, config, resolved = resolve_config(trial)
    note = ""
    if resolved["hash"] != cfg.get("hash"):
        note = (f"this code resolves the run's config to hash {resolved['hash']}, the run has {cfg.get('hash')}: "
                f"the policy is rebuilt with today's method code")
    torch.set_num_threads(1)
    from reskill_bench.store import ArtifactStore

    if store is None:
        store = ArtifactStore(cache_dir) if cache_dir else ArtifactStore()
    specs = method.artifacts(task, config, trial.artifact_settings())
    absent = [name for name, spec in specs.items() if not spec.exists(store)]
    if absent:
        raise UserError(f"{run.path} needs artifact(s) {', '.join(absent)} that are not in the store "
                        f"({store.root}); `reskill-bench run` with the run's settings builds them")
    artifacts = resolve_artifacts(specs, store)
    seed_everything(trial.seed)
    agent = method.build_agent(task, config, trial.seed, artifacts, lambda: task.make())
    if method.evaluation_only:
        return Policy(agent, task, trial.method, trial.seed, 0, note)
    cache = Path(cache_dir) if cache_dir else default_cache_dir()
    path = checkpoint_path(cfg, run.path, cache)
    if not path.is_file():
        path = _moved_checkpoint(cache, cfg.get("hash", ""), summary) or path
    if not path.is_file():
        raise UserError(f"no checkpoint of {run.path} in the cache ({cache / 'checkpoints'}): the run was trained "
                        f"on another machine, with another cache, or its checkpoint was removed; run it again "
                        f"(`reskill-bench run` with its config) to render it")
    ckpt = load_checkpoint(path)
    if ckpt.get("config_hash") != cfg.get("hash"):
        raise UserError(f"checkpoint {path} belongs to another config than {run.config}")
    try:
        agent.load_state_dict(ckpt["agent"])
    except (KeyError, RuntimeError, ValueError) as exc:
        raise UserError(f"checkpoint {path} does not load into today's {trial.method} agent "
                        f"({type(exc).__name__}); {note or 'the method code changed since the run'}") from None
    steps = int(ckpt.get("env_steps", 0))
    if summary.get("status") != "complete":
        note = "; ".join(filter(None, [note, f"the run is not complete: its last checkpoint, at {steps} env steps"]))
    return Policy(agent, task, trial.method, trial.seed, steps, note)


def policy_for_method(method_name: str, task_name: str, settings: dict[str, Any] | None = None,
                      seed: int = 0) -> Policy:
    """An evaluation-only method's agent (``scripted``: the task's demonstrators) on ``task_name``."""
    from reskill_bench.runner import TrialConfig, resolve_config, seed_everything

    trial = TrialConfig(task=task_name, method=method_name, seed=seed, settings=settings or {})
    task, method, config, _ = resolve_config(trial)
    if not method.evaluation_only:
        raise UserError(f"method {method_name} learns: render one of its run directories (reskill-bench render "
                        f"RUN_DIR); --method renders evaluation-only methods such as scripted")
    seed_everything(seed)
    agent = method.build_agent(task, config, seed, {}, lambda: task.make())
    return Policy(agent, task, method_name, seed)
