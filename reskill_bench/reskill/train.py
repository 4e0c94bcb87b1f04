"""One joint training loop for the ReSkill skill model: embedding, decoder and flow prior together."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from reskill_bench.data.windows import Windows
from reskill_bench.errors import UserError
from reskill_bench.io import atomic_torch_save, load_checkpoint
from reskill_bench.reskill.skill_config import SkillConfig
from reskill_bench.reskill.model import SkillModel

_EVAL_CHUNK = 4096
RESUME_FORMAT = "reskill-bench/skill-training-resume"


def _tensors(w: Windows) -> tuple[torch.Tensor, torch.Tensor]:
    return (torch.as_tensor(np.asarray(w.states, dtype=np.float32)),
            torch.as_tensor(np.asarray(w.actions, dtype=np.float32)))


@torch.no_grad()
def evaluate(model: SkillModel, windows: Windows) -> dict[str, float]:
    """Validation figures on ``windows``, decoding the posterior mean: ``recon`` (action MSE), ``kl``
    (per window), ``flow_nll`` (of the posterior mean under the prior) and ``at_bounds`` (fraction of
    decoded action components with |a| > 0.99)."""
    was_training = model.training
    model.eval()
    states, actions = _tensors(windows)
    sums = {"recon": 0.0, "kl": 0.0, "flow_nll": 0.0, "at_bounds": 0.0}
    n = len(windows)
    for i in range(0, n, _EVAL_CHUNK):
        s, a = states[i:i + _EVAL_CHUNK], actions[i:i + _EVAL_CHUNK]
        out = model.losses(s, a, sample=False)
        for k in ("recon", "kl", "flow_nll"):
            sums[k] += float(out[k]) * len(s)
        mu, _ = model.encode(s, a)
        sums["at_bounds"] += float((model.decode_window(mu, s).abs() > 0.99).float().mean()) * len(s)
    model.train(was_training)
    return {k: v / max(n, 1) for k, v in sums.items()}


def train_skill_model(
    train: Windows,
    val: Windows,
    config: SkillConfig,
    *,
    progress: bool = True,
    on_epoch: Callable[[dict[str, Any]], None] | None = None,
    velocity_dims: tuple[int, ...] = (),
    resume_file: str | os.PathLike | None = None,
) -> tuple[SkillModel, list[dict[str, Any]]]:
    """Train a :class:`SkillModel` on ``train`` windows, validating on ``val`` after every epoch.

    One Adam optimiser with two parameter groups (embedding at ``lr``, flow at ``flow_lr``) steps the sum
    of the three losses; the flow's NLL reaches only the flow because z is detached. ``on_epoch`` gets
    each epoch's row (``epoch``, ``train_*``, ``val_*``, ``wall_s``) as it is made, for CSV/TensorBoard.
    ``velocity_dims`` are the skill state's velocity features (the task's ``skill_state_velocity_dims``).
    Returns the model in eval mode and the rows.

    With ``resume_file``, the whole training state (weights, optimiser, random generators, rows) is written
    there after every epoch, and a run that finds one continues after its last epoch, first handing the
    restored rows to ``on_epoch``: an interrupted run resumed gives the same model as one never interrupted
    (a 200-epoch model outlasts one working session). The caller removes the file once the model is kept.
    """
    if len(train) == 0 or len(val) == 0:
        raise UserError(f"need training and validation windows (got {len(train)} and {len(val)})")
    if train.horizon != config.horizon or val.horizon != config.horizon:
        raise UserError(f"windows have horizon {train.horizon}, the skill config expects {config.horizon}")
    torch.manual_seed(config.seed)
    gen = torch.Generator().manual_seed(config.seed)
    model = SkillModel(config, train.state_dim, train.action_dim, velocity_dims=velocity_dims)
    states, actions = _tensors(train)
    model.fit_normalizer(states)
    embedding = [p for n, p in model.named_parameters() if not n.startswith("prior.")]
    optim = torch.optim.Adam([
        {"params": embedding, "lr": config.lr},
        {"params": list(model.prior.parameters()), "lr": config.flow_lr},
    ])
    n = len(train)
    bs = min(config.batch_size, n)
    batches = max(1, n // bs) if n % bs == 1 else -(-n // bs)  # never a batch of one (BatchNorm)
    history = _restore(resume_file, config, model, optim, gen) if resume_file is not None else []
    for row in history:
        if on_epoch is not None:
            on_epoch(row)
    start = time.perf_counter() - (history[-1]["wall_s"] if history else 0.0)
    bar = tqdm(total=config.epochs * batches, initial=len(history) * batches, disable=not progress,
               unit="batch", desc="train-skills", dynamic_ncols=True)
    try:
        for epoch in range(len(history) + 1, config.epochs + 1):
            model.train()
            order = torch.randperm(n, generator=gen)
            sums = {"loss": 0.0, "recon": 0.0, "kl": 0.0, "flow_nll": 0.0}
            for b in range(batches):
                idx = order[b * bs:(b + 1) * bs]
                out = model.losses(states[idx], actions[idx], generator=gen)
                optim.zero_grad(set_to_none=True)
                out["loss"].backward()
                optim.step()
                for k in sums:
                    sums[k] += float(out[k].detach())
                bar.update(1)
            row: dict[str, Any] = {"epoch": epoch}
            row.update({f"train_{k}": v / batches for k, v in sums.items()})
            row.update({f"val_{k}": v for k, v in evaluate(model, val).items()})
            row["wall_s"] = time.perf_counter() - start
            history.append(row)
            bar.set_postfix(recon=f"{row['train_recon']:.4f}", val_recon=f"{row['val_recon']:.4f}",
                            nll=f"{row['train_flow_nll']:.2f}")
            if resume_file is not None:
                atomic_torch_save({"format": RESUME_FORMAT, "config": config.to_dict(), "history": history,
                                   "model": model.state_dict(), "optim": optim.state_dict(),
                                   "generator": gen.get_state(), "torch_rng": torch.get_rng_state()},
                                  resume_file)
            if on_epoch is not None:
                on_epoch(row)
    finally:
        bar.close()
    model.eval()
    return model, history


def _restore(path: str | os.PathLike, config: SkillConfig, model: SkillModel, optim: torch.optim.Optimizer,
             gen: torch.Generator) -> list[dict[str, Any]]:
    """Load the training state of ``path`` into ``model``, ``optim`` and ``gen``; its rows (none if absent)."""
    path = Path(path)
    if not path.is_file():
        return []
    hint = "; remove it to train from the first epoch"
    state = load_checkpoint(path, RESUME_FORMAT, "skill-training resume file", hint)
    if state.get("config") != config.to_dict():
        raise UserError(f"{str(path)!r} was written by a training run with another skill config{hint}")
    try:
        model.load_state_dict(state["model"])
        optim.load_state_dict(state["optim"])
        gen.set_state(state["generator"])
        torch.set_rng_state(state["torch_rng"])
        history = [dict(row) for row in state["history"]]
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise UserError(f"{str(path)!r} does not match this training run ({type(exc).__name__}){hint}") from None
    if len(history) > config.epochs:
        raise UserError(f"{str(path)!r} holds {len(history)} epochs, more than the config's {config.epochs}{hint}")
    return history
