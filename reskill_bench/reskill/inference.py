"""Fast inference copies for the ReSkill agent's per-step calls, and a running normaliser.

Why: the agent decodes and normalises one state per env step, at batch 1, where torch's per-operation
dispatch costs more than the arithmetic. These NumPy copies of the harness's skill model's normaliser and
decoder are checked against the model on random inputs when built; for any other model (or a mismatch)
the builders return None and the agent calls the model itself.

Run with ``OMP_NUM_THREADS=1`` set before NumPy is imported, as the harness's trials do: a multi-threaded
OpenBLAS makes these batch-1 products several times slower on a busy machine.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch


class RunningMeanStd:
    """Running mean and variance (Chan et al.'s parallel update), for states without a fitted normaliser."""

    def __init__(self, dim: int):
        self.mean = np.zeros(dim)
        self.var = np.ones(dim)
        self.count = 1e-4

    def update(self, x: np.ndarray) -> None:
        delta = x - self.mean
        tot = self.count + 1
        self.mean = self.mean + delta / tot
        self.var = (self.var * self.count + delta**2 * self.count / tot) / tot
        self.count = tot

    def normalize(self, x: np.ndarray) -> np.ndarray:
        return (x - self.mean) / np.sqrt(self.var + 1e-8)

    def state_dict(self) -> dict[str, Any]:
        return {"mean": torch.from_numpy(self.mean.copy()), "var": torch.from_numpy(self.var.copy()),
                "count": float(self.count)}

    def load_state_dict(self, s: dict[str, Any]) -> None:
        self.mean, self.var, self.count = s["mean"].numpy().copy(), s["var"].numpy().copy(), float(s["count"])


def numpy_state_normalizer(model: torch.nn.Module) -> Callable[[np.ndarray], np.ndarray] | None:
    """A NumPy copy of ``model.normalize`` when it is the z-score of its ``state_mean``/``state_std`` buffers
    (checked against the model on random states), else None."""
    mean, std = getattr(model, "state_mean", None), getattr(model, "state_std", None)
    if not (isinstance(mean, torch.Tensor) and isinstance(std, torch.Tensor)):
        return None
    m, sd = mean.detach().numpy().astype(np.float32), std.detach().numpy().astype(np.float32)
    clip = float(getattr(getattr(model, "config", None), "state_clip", 0.0) or 0.0)

    def normalize(s: np.ndarray) -> np.ndarray:
        x = (s - m) / sd
        return np.clip(x, -clip, clip) if clip > 0 else x

    probe = np.random.default_rng(0).normal(size=(8, m.shape[0])).astype(np.float32) * 2 + m
    with torch.no_grad():
        ref = model.normalize(torch.from_numpy(probe)).numpy()
    return normalize if np.allclose(normalize(probe), ref, atol=1e-5) else None


def numpy_decoder(model: torch.nn.Module, normalize) -> Callable[[np.ndarray, np.ndarray], np.ndarray] | None:
    """A NumPy copy of ``model.decode`` for the harness's skill model, tanh(decoder(z ++ normalize(s))) with an
    ``nn.Sequential`` decoder of Linear / BatchNorm1d (eval) / ReLU / LeakyReLU layers.

    Why: decode runs every env step at batch 1, where torch's per-op dispatch costs more than the arithmetic.
    The copy is checked against ``model.decode`` on random inputs; any other model (or a mismatch) gets None
    and the agent calls ``model.decode`` itself.
    """
    seq = getattr(model, "decoder", None)
    if normalize is None or not isinstance(seq, torch.nn.Sequential):
        return None
    ops: list[tuple] = []
    for layer in seq:
        if isinstance(layer, torch.nn.Linear):
            ops.append(("affine_mm", layer.weight.detach().numpy().T.copy(), layer.bias.detach().numpy().copy()))
        elif isinstance(layer, torch.nn.BatchNorm1d) and layer.running_mean is not None:
            scale = (layer.weight.detach() / torch.sqrt(layer.running_var + layer.eps)).numpy()
            shift = (layer.bias.detach() - layer.running_mean * torch.from_numpy(scale)).numpy()
            ops.append(("scale", scale.astype(np.float32), shift.astype(np.float32)))
        elif isinstance(layer, torch.nn.ReLU):
            ops.append(("leaky", 0.0))
        elif isinstance(layer, torch.nn.LeakyReLU) and 0.0 <= layer.negative_slope <= 1.0:
            ops.append(("leaky", float(layer.negative_slope)))
        else:
            return None

    index = getattr(model, "decoder_index", None)
    keep = None if index is None or len(index) == model.state_dim else index.numpy().copy()

    def decode(z: np.ndarray, s: np.ndarray) -> np.ndarray:
        s_n = normalize(s)
        x = np.concatenate([z, s_n if keep is None else s_n[..., keep]], axis=-1)
        for op in ops:
            if op[0] == "affine_mm":
                x = x @ op[1] + op[2]
            elif op[0] == "scale":
                x = x * op[1] + op[2]
            else:
                x = np.maximum(x, op[1] * x)  # ReLU (slope 0) and LeakyReLU (0 < slope < 1) alike
        return np.tanh(x).astype(np.float32)

    rng = np.random.default_rng(1)
    zs = rng.normal(size=(16, int(model.z_dim))).astype(np.float32)
    ss = (rng.normal(size=(16, int(model.state_dim))) * model.state_std.numpy() + model.state_mean.numpy())
    ss = ss.astype(np.float32)
    with torch.no_grad():
        ref = model.decode(torch.from_numpy(zs), torch.from_numpy(ss)).numpy()
    try:
        ok = ref.shape == (16, int(model.action_dim)) and np.allclose(decode(zs, ss), ref, atol=1e-5)
    except ValueError:  # shapes that do not chain: not the decode formula assumed here
        ok = False
    return decode if ok else None
