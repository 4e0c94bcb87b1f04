"""A policy ready to act: a run directory's final agent, or an evaluation-only method's (``scripted``).

:func:`policy_from_run` rebuilds the agent from the run's ``config.json`` as the runner builds it and loads
the run's last checkpoint as the runner's resume path does. The runner writes a checkpoint after the last
evaluation and keeps it in the cache (named by the config hash and the run directory's absolute path), so
for a complete run it is the final policy. A run directory that was moved is matched to its checkpoint by
config hash and last evaluation row; a run trained with another cache has none here (a one-line UserError).
"""

from __future__ import annotations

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


def _moved_checkpoint(cache_dir: Path, config_hash: str, summary: dict[str, Any]) -> Path | None:
    """A checkpoint of this config whose last row matches the run's summary: the run directory was moved
    (checkpoints are named by the run directory's absolute path as well as the config hash)."""
    from reskill_bench.trial import load_checkpoint

    for path in sorted((cache_dir / "checkpoints").glob("*/checkpoint.pt")):
        try:
            ckpt = load_checkpoint(path)
        except UserError:  # a torn or foreign file is simply not this run's
            continue
        rows = ckpt.get("rows") or [{}]
        if (ckpt.get("config_hash") == config_hash
                and ckpt.get("env_steps") == summary.get("env_steps")
                and rows[-1].get("success_rate") == summary.get("final_success_rate")):
            return path
    return None


def policy_from_run(run_dir: str | os.PathLike, *, store=None, cache_dir: Path | None = None) -> Policy:
    """The final policy of a run directory: its agent rebuilt from ``config.json`` as the runner builds it
    (:func:`reskill_bench.trial.build`) and its last checkpoint (the final one for a complete run) loaded."""
    import torch

    from reskill_bench.io import read_json
    from reskill_bench.runner import RunDir
    from reskill_bench.store import ArtifactStore
    from reskill_bench.trial import (build, checkpoint_path, config_from_run, default_cache_dir, load_checkpoint,
                                     resolve)

    run = RunDir(Path(run_dir).expanduser())
    if not run.config.is_file():
        raise UserError(f"{run.path} is not a run directory (no config.json)")
    try:
        cfg = read_json(run.config)
    except (OSError, ValueError):
        raise UserError(f"{run.config} is unreadable") from None
    summary = read_json(run.summary) if run.summary.is_file() else {}
    trial = resolve(config_from_run(cfg))
    note = ""
    if trial.hash != cfg.get("hash"):
        note = (f"this code resolves the run's config to hash {trial.hash}, the run has {cfg.get('hash')}: "
                f"the policy is rebuilt with today's method code")
    torch.set_num_threads(1)
    if store is None:
        store = ArtifactStore(cache_dir) if cache_dir else ArtifactStore()
    agent = build(trial, store, require_built=True, what=str(run.path)).agent
    name, seed = trial.config.method, trial.config.seed
    if trial.method.evaluation_only:
        return Policy(agent, trial.task, name, seed, 0, note)
    cache = Path(cache_dir) if cache_dir else default_cache_dir()
    path = checkpoint_path(cfg, run.path, cache)  # by the hash the run records, not today's resolution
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
        raise UserError(f"checkpoint {path} does not load into today's {name} agent "
                        f"({type(exc).__name__}); {note or 'the method code changed since the run'}") from None
    steps = int(ckpt.get("env_steps", 0))
    if summary.get("status") != "complete":
        note = "; ".join(filter(None, [note, f"the run is not complete: its last checkpoint, at {steps} env steps"]))
    return Policy(agent, trial.task, name, seed, steps, note)


def policy_for_method(method_name: str, task_name: str, settings: dict[str, Any] | None = None,
                      seed: int = 0) -> Policy:
    """An evaluation-only method's agent (``scripted``: the task's demonstrators) on ``task_name``."""
    from reskill_bench.trial import TrialConfig, build, resolve

    trial = resolve(TrialConfig(task=task_name, method=method_name, seed=seed, settings=settings or {}))
    if not trial.method.evaluation_only:
        raise UserError(f"method {method_name} learns: render one of its run directories (reskill-bench render "
                        f"RUN_DIR); --method renders evaluation-only methods such as scripted")
    return Policy(build(trial).agent, trial.task, method_name, seed)
