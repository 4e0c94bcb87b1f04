"""Small network pieces shared by the learners and the offline models: the one MLP builder (:func:`mlp`), and
for an offline model with a config, a state and an action size (SPiRL's skill model, PARROT's flow) its state
normalisation (:func:`fit_state_normalizer`) and its one checkpoint format (:class:`ModelConfig`,
:func:`save_model`, :func:`load_model`)."""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from reskill_bench.io import atomic_torch_save, load_checkpoint

#: the activations an MLP may have between its layers (LeakyReLU with torch's default slope, 0.01)
ACTIVATIONS: dict[str, Callable[[], nn.Module]] = {
    "relu": nn.ReLU, "leaky_relu": lambda: nn.LeakyReLU(0.01), "tanh": nn.Tanh,
}


def mlp(sizes: list[int], activation: str = "relu", batchnorm: bool = False,
        out_gain: float | None = None) -> nn.Sequential:
    """Linear layers of ``sizes`` with an activation (and optionally BatchNorm) between them, none after.

    ``out_gain`` None keeps PyTorch's default initialisation. A number gives the CleanRL recipe instead: each
    layer, as soon as it is made, gets an orthogonal weight (gain sqrt 2 in hidden layers, ``out_gain`` in the
    last) and zero biases, so a net draws its parameters in the same order as one built layer by layer.
    """
    make_activation = ACTIVATIONS[activation]
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        last = i == len(sizes) - 2
        lin = nn.Linear(a, b)
        if out_gain is not None:
            nn.init.orthogonal_(lin.weight, gain=out_gain if last else math.sqrt(2.0))
            nn.init.zeros_(lin.bias)
        layers.append(lin)
        if not last:
            if batchnorm:
                layers.append(nn.BatchNorm1d(b))
            layers.append(make_activation())
    return nn.Sequential(*layers)


#: a state dimension whose std is below this (constant in the data) is shifted by its mean, not scaled
MIN_STD = 1e-4


@torch.no_grad()
def fit_state_normalizer(model: nn.Module, states: Tensor) -> None:
    """Set ``model``'s ``state_mean`` and ``state_std`` buffers from training states ``(..., model.state_dim)``
    (per dimension, computed in float64)."""
    flat = states.reshape(-1, model.state_dim).double()
    std = flat.std(0)
    model.state_mean.copy_(flat.mean(0).float())
    model.state_std.copy_(torch.where(std < MIN_STD, torch.ones_like(std), std).float())


class ModelConfig:
    """Base of a (frozen) dataclass config that a :func:`save_model` checkpoint and an artifact key hold: its
    fields as plain values, tuples as lists (:meth:`to_dict`), and back (:meth:`from_dict`)."""

    def to_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Any:
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


def frozen(model: nn.Module) -> nn.Module:
    """``model`` in eval mode with no parameter requiring a gradient."""
    model.eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model


def save_model(model: nn.Module, path: str | os.PathLike, fmt: str, version: int,
               meta: Mapping[str, Any] | None = None) -> None:
    """Atomic, tensor-only checkpoint (loads with ``weights_only=True``) of a model with ``config`` (whose
    ``to_dict()`` is stored), ``state_dim`` and ``action_dim``, under the checkpoint format name ``fmt``."""
    payload = {"format": fmt, "version": version, "config": model.config.to_dict(),
               "state_dim": model.state_dim, "action_dim": model.action_dim,
               "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()}, "meta": dict(meta or {})}
    atomic_torch_save(payload, path)


def load_model(path: str | os.PathLike, model_class: Callable[..., nn.Module], config_class: Any, fmt: str,
               what: str, filename: str) -> Any:
    """A frozen model (:func:`frozen`) from a :func:`save_model` checkpoint file or the artifact directory holding
    it as ``filename``: ``model_class(config_class.from_dict(config), state_dim, action_dim)`` with the saved
    weights and ``meta``. A torn or foreign file is a UserError naming ``what`` it should be."""
    path = Path(path)
    if path.is_dir():
        path = path / filename
    payload = load_checkpoint(path, fmt, what)
    model = model_class(config_class.from_dict(payload["config"]), payload["state_dim"], payload["action_dim"])
    model.load_state_dict(payload["state_dict"])
    model.meta = dict(payload.get("meta") or {})
    return frozen(model)
