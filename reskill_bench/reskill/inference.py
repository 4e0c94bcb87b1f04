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


def _numpy_mlp(seq: torch.nn.Module) -> list[tuple[np.ndarray, np.ndarray]] | None:
    """(W^T, b) per layer of a Linear / ReLU / Linear ... stack with ReLU between all layers, else None."""
    if not isinstance(seq, torch.nn.Sequential):
        return None
    layers, expect_linear = [], True
    for m in seq:
        weight, bias = getattr(m, "weight", None), getattr(m, "bias", None)
        if expect_linear and isinstance(weight, torch.Tensor) and weight.dim() == 2 and isinstance(bias, torch.Tensor):
            layers.append((weight.detach().numpy().T.copy(), bias.detach().numpy().copy()))
        elif not expect_linear and isinstance(m, torch.nn.ReLU):
            pass
        else:
            return None
        expect_linear = not expect_linear
    return layers if layers and not expect_linear else None


def numpy_prior_inverse(model: torch.nn.Module, normalize) -> Callable[[np.ndarray, np.ndarray], np.ndarray] | None:
    """A NumPy copy of ``model.prior_to_z`` for the harness's skill model: the inverse of its zuko RealNVP
    (affine couplings whose conditioner is a ReLU MLP of the kept half ++ the normalised state).

    Why: the high level maps every skill it picks through the flow's inverse, at batch 1, where zuko's lazy
    transforms cost ~3 ms a call against ~0.1 ms of arithmetic. Each coupling inverts
    ``x_b = (y_b - shift) / exp(log_scale)``, with ``(shift, a)`` interleaved in the conditioner's output and
    ``log_scale = a / (1 + |a / log(slope)|)`` (zuko's bounded affine). Checked against ``model.prior_to_z``
    on random inputs when built; any other flow (or a mismatch) gets None and the agent calls the model.
    """
    prior = getattr(model, "prior", None)
    transforms = getattr(getattr(prior, "transform", None), "transforms", None)
    if normalize is None or transforms is None or len(transforms) == 0:
        return None
    try:
        from zuko.transforms import MonotonicAffineTransform
    except ImportError:
        return None
    slope = MonotonicAffineTransform.__init__.__defaults__[0]  # the minimum slope zuko bounds the scale by
    couplings = []
    for t in transforms:
        mask = getattr(t, "mask", None)
        mlp = _numpy_mlp(getattr(t, "hyper", None))
        if (mlp is None or not isinstance(mask, torch.Tensor) or getattr(t, "univariate", None)
                is not MonotonicAffineTransform or tuple(getattr(t, "shapes", ())) != ((), ())):
            return None
        m = mask.numpy().astype(bool)
        couplings.append((np.flatnonzero(m), np.flatnonzero(~m), mlp))
    log_slope = float(np.log(slope))

    def prior_to_z(g: np.ndarray, s0: np.ndarray) -> np.ndarray:
        c = normalize(s0).astype(np.float32)
        y = np.array(g, dtype=np.float32)
        for idx_a, idx_b, mlp in reversed(couplings):  # the composed flow, inverted: last coupling first
            h = np.concatenate([y[..., idx_a], c], axis=-1)
            for i, (w, b) in enumerate(mlp):
                h = h @ w + b
                if i < len(mlp) - 1:
                    h = np.maximum(h, 0.0)
            shift, a = h[..., 0::2], h[..., 1::2]
            log_scale = a / (1.0 + np.abs(a / log_slope))
            y[..., idx_b] = (y[..., idx_b] - shift) / np.exp(log_scale)
        return y

    rng = np.random.default_rng(2)
    gs = rng.normal(size=(16, int(model.z_dim))).astype(np.float32)
    ss = (rng.normal(size=(16, int(model.state_dim))) * model.state_std.numpy() + model.state_mean.numpy())
    ss = ss.astype(np.float32)
    try:
        with torch.no_grad():
            ref = model.prior_to_z(torch.from_numpy(gs), torch.from_numpy(ss)).numpy()
        ok = ref.shape == gs.shape and np.allclose(prior_to_z(gs, ss), ref, atol=1e-5, rtol=1e-5)
    except (ValueError, RuntimeError):  # shapes that do not chain: not the flow assumed here
        ok = False
    return prior_to_z if ok else None
