"""SPiRL's offline skill model (Pertsch et al., CoRL 2020; the method is :mod:`reskill_bench.baselines.spirl`).

Artifact kind ``spirl-model``, trained once per (dataset, skill config) and shared by every seed and task that
learns skills from the same demonstrations (the dataset is the same artifact ReSkill uses):

- a skill VAE over H-step windows: an LSTM encoder over (s ++ a) -> q(z | s, a), a closed-loop MLP decoder
  (z ++ s_t) -> a_t with a tanh output (the harness's actions live in [-1, 1]), loss
  MSE + beta KL(q || N(0, I)) with beta = 5e-4;
- a **Gaussian state-conditioned prior** p(z | s_0): a 6 x 128 MLP to (mean, log-std), trained by
  KL(q(z | s, a) || p(z | s_0)) with q *detached* (no gradient into the encoder).
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from reskill_bench.agents.nets import ModelConfig, fit_state_normalizer, load_model, save_model
from reskill_bench.agents.nets import mlp as _mlp
from reskill_bench.errors import UserError

MODEL_KIND = "spirl-model"
MODEL_FILE = "model.pt"
#: bump when the skill-model recipe's output changes for the same (dataset, config)
RECIPE_VERSION = 1
CHECKPOINT_FORMAT = "reskill-bench/spirl-model"
_LOG_STD_RANGE = (-10.0, 2.0)
_OBS_CLIP = 10.0  # normalised inputs clipped (a shifted downstream task may leave the data's range)


@dataclass(frozen=True)
class SpirlSkillConfig(ModelConfig):
    """Everything that determines a trained SPiRL skill model (its artifact key)."""

    horizon: int = 10
    z_dim: int = 4
    encoder_hidden: int = 128
    encoder_mlp: tuple[int, ...] = (64,)
    decoder_hidden: tuple[int, ...] = (128, 64)
    prior_layers: int = 6
    prior_hidden: int = 128
    beta: float = 5e-4
    batch_size: int = 128
    lr: float = 1e-3
    epochs: int = 200
    val_fraction: float = 0.1
    seed: int = 0


# -------------------------------------------------------------------------------------------------
# The skill model
# -------------------------------------------------------------------------------------------------
def gaussian_kl(mu1: Tensor, log_std1: Tensor, mu2: Tensor, log_std2: Tensor) -> Tensor:
    """KL(N(mu1, std1^2) || N(mu2, std2^2)) of diagonal Gaussians, summed over the last axis."""
    var1, var2 = torch.exp(2 * log_std1), torch.exp(2 * log_std2)
    return torch.sum(log_std2 - log_std1 + (var1 + (mu1 - mu2) ** 2) / (2 * var2) - 0.5, dim=-1)


class GaussianHead(nn.Module):
    """An MLP from a (normalised) state to a diagonal Gaussian's (mean, log-std): the prior and the policy."""

    def __init__(self, in_dim: int, out_dim: int, layers: int, hidden: int):
        super().__init__()
        self.net = _mlp([in_dim, *([hidden] * layers), 2 * out_dim])

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        mu, log_std = self.net(x).chunk(2, dim=-1)
        return mu, log_std.clamp(*_LOG_STD_RANGE)


class SpirlModel(nn.Module):
    """Encoder q(z | s, a), closed-loop decoder a_t = pi(z, s_t), Gaussian prior p(z | s_0).

    Public methods take raw skill states; the normalisation fitted on the training windows is applied inside.
    """

    def __init__(self, config: SpirlSkillConfig, state_dim: int, action_dim: int):
        super().__init__()
        self.config = config
        self.horizon, self.z_dim = int(config.horizon), int(config.z_dim)
        self.state_dim, self.action_dim = int(state_dim), int(action_dim)
        ds, da, dz = self.state_dim, self.action_dim, self.z_dim
        self.register_buffer("state_mean", torch.zeros(ds))
        self.register_buffer("state_std", torch.ones(ds))
        self.encoder_lstm = nn.LSTM(ds + da, config.encoder_hidden, batch_first=True)
        self.encoder_head = _mlp([config.encoder_hidden, *config.encoder_mlp, 2 * dz])
        self.decoder = _mlp([dz + ds, *config.decoder_hidden, da])
        self.prior = GaussianHead(ds, dz, config.prior_layers, config.prior_hidden)

    def fit_normalizer(self, states: Tensor) -> None:
        fit_state_normalizer(self, states)

    def normalize(self, s: Tensor) -> Tensor:
        return ((s - self.state_mean) / self.state_std).clamp(-_OBS_CLIP, _OBS_CLIP)

    def encode(self, states: Tensor, actions: Tensor) -> tuple[Tensor, Tensor]:
        _, (h, _) = self.encoder_lstm(torch.cat([self.normalize(states), actions], dim=-1))
        mu, log_std = self.encoder_head(h[-1]).chunk(2, dim=-1)
        return mu, log_std.clamp(*_LOG_STD_RANGE)

    def decode_normalized(self, z: Tensor, s_norm: Tensor) -> Tensor:
        return torch.tanh(self.decoder(torch.cat([z, s_norm], dim=-1)))

    def decode(self, z: Tensor, s: Tensor) -> Tensor:
        """Closed-loop action ``[B, da]`` for skill ``z`` in raw skill state ``s``."""
        return self.decode_normalized(z, self.normalize(s))

    def prior_dist(self, s0: Tensor) -> tuple[Tensor, Tensor]:
        """(mean, log-std) of p(z | s_0) for raw start states ``[B, ds]``."""
        return self.prior(self.normalize(s0))

    def losses(self, states: Tensor, actions: Tensor, generator: torch.Generator | None = None,
               sample: bool = True) -> dict[str, Tensor]:
        """recon + beta KL(q || N(0, I)) + KL(sg(q) || p(z | s_0)) on windows ``[B, H, .]``."""
        mu, log_std = self.encode(states, actions)
        z = mu + log_std.exp() * torch.randn(mu.shape, generator=generator) if sample else mu
        b, h, _ = states.shape
        zs = z.unsqueeze(1).expand(b, h, self.z_dim)
        recon = torch.mean((self.decode(zs.reshape(b * h, -1), states.reshape(b * h, -1)).reshape(b, h, -1)
                            - actions) ** 2)
        kl = gaussian_kl(mu, log_std, torch.zeros_like(mu), torch.zeros_like(log_std)).mean()
        p_mu, p_log_std = self.prior_dist(states[:, 0])
        prior_kl = gaussian_kl(mu.detach(), log_std.detach(), p_mu, p_log_std).mean()
        return {"loss": recon + self.config.beta * kl + prior_kl, "recon": recon, "kl": kl, "prior_kl": prior_kl}


def save_spirl_model(model: SpirlModel, path: Path, meta: Mapping[str, Any] | None = None) -> None:
    """Atomic, tensor-only checkpoint (loads with ``weights_only=True``)."""
    save_model(model, path, CHECKPOINT_FORMAT, RECIPE_VERSION, meta)


def load_spirl_model(path: str | os.PathLike) -> SpirlModel:
    """A frozen :class:`SpirlModel` in eval mode from a checkpoint file or its artifact directory."""
    return load_model(path, SpirlModel, SpirlSkillConfig, CHECKPOINT_FORMAT, "SPiRL model", MODEL_FILE)


@torch.no_grad()
def evaluate_spirl_model(model: SpirlModel, states: Tensor, actions: Tensor, chunk: int = 4096) -> dict[str, float]:
    """Validation figures (posterior mean decoded): recon, kl, prior_kl, averaged over windows."""
    sums = {"recon": 0.0, "kl": 0.0, "prior_kl": 0.0}
    for i in range(0, len(states), chunk):
        out = model.losses(states[i:i + chunk], actions[i:i + chunk], sample=False)
        for k in sums:
            sums[k] += float(out[k]) * len(states[i:i + chunk])
    return {k: v / max(len(states), 1) for k, v in sums.items()}


def train_spirl_model(dataset_path: Path, config: SpirlSkillConfig, out_dir: Path | None = None,
                      progress: bool = False) -> tuple[SpirlModel, list[dict[str, float]]]:
    """Train the skill VAE and its prior jointly (one Adam) on the dataset's successful episodes' windows.

    The prior's KL reaches only the prior (q is detached inside the loss). With ``out_dir``, one row per epoch
    goes to ``out_dir/metrics.csv``.
    """
    from tqdm.auto import tqdm

    from reskill_bench.data import load_dataset, windows_from_dataset
    from reskill_bench.io import atomic_write_csv

    train, val = windows_from_dataset(load_dataset(dataset_path), horizon=config.horizon,
                                      val_fraction=config.val_fraction, seed=config.seed)
    if len(train) == 0 or len(val) == 0:
        raise UserError(f"need training and validation windows (got {len(train)} and {len(val)})")
    torch.manual_seed(config.seed)
    gen = torch.Generator().manual_seed(config.seed)
    states, actions = torch.as_tensor(train.states), torch.as_tensor(train.actions)
    vs, va = torch.as_tensor(val.states), torch.as_tensor(val.actions)
    model = SpirlModel(config, train.state_dim, train.action_dim)
    model.fit_normalizer(states)
    optim = torch.optim.Adam(model.parameters(), lr=config.lr)
    n, bs = len(train), min(config.batch_size, len(train))
    rows: list[dict[str, float]] = []
    start = time.perf_counter()
    for epoch in tqdm(range(1, config.epochs + 1), disable=not progress, desc="spirl-model"):
        model.train()
        order = torch.randperm(n, generator=gen)
        sums = {"loss": 0.0, "recon": 0.0, "kl": 0.0, "prior_kl": 0.0}
        batches = 0
        for i in range(0, n, bs):
            out = model.losses(states[order[i:i + bs]], actions[order[i:i + bs]], generator=gen)
            optim.zero_grad(set_to_none=True)
            out["loss"].backward()
            optim.step()
            batches += 1
            for k in sums:
                sums[k] += float(out[k].detach())
        model.eval()
        row = {"epoch": epoch, **{f"train_{k}": v / batches for k, v in sums.items()},
               **{f"val_{k}": v for k, v in evaluate_spirl_model(model, vs, va).items()},
               "wall_s": time.perf_counter() - start}
        rows.append(row)
        if out_dir is not None:
            atomic_write_csv(out_dir / "metrics.csv", rows, first=["epoch"])
    return model, rows


def build_spirl_model(out_dir: Path, deps: Mapping[str, Path], config: SpirlSkillConfig) -> dict[str, Any]:
    model, rows = train_spirl_model(Path(deps["dataset"]), config, out_dir)
    final = rows[-1]
    save_spirl_model(model, out_dir / MODEL_FILE, meta={"final": final})
    return {"final": final, "train_wall_s": final["wall_s"]}
