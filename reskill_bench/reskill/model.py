"""The ReSkill skill model: a beta-VAE skill embedding with a closed-loop decoder and a state-conditioned
RealNVP flow prior (Rana et al., CoRL 2022; docs/methods.md).

Shapes: ``B`` batch, ``H`` skill horizon, ``ds`` skill-state size, ``da`` action size, ``dz`` skill size.
Every public method takes *raw* skill states (as ``env.unwrapped.skill_state(obs)`` returns them); the
normalisation fitted on the training windows is applied inside and stored with the weights.

The flow f maps a skill z to the base space g given the start state s_0: g = f(z; s_0), g ~ N(0, I). A
high-level policy acts in g and the skill executed is z = f^-1(g; s_0) (:meth:`SkillModel.prior_to_z`).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import torch
import zuko
from torch import Tensor, nn

from reskill_bench.agents.nets import mlp as _mlp
from reskill_bench.errors import UserError
from reskill_bench.io import atomic_torch_save, load_checkpoint
from reskill_bench.reskill.skill_config import SkillConfig

CHECKPOINT_FORMAT = "reskill-bench/skill-model"
CHECKPOINT_VERSION = 1
_LOG_STD_RANGE = (-10.0, 4.0)  # keeps exp(log_std) finite when beta is tiny and the posterior collapses
_MIN_STD = 1e-4  # state dims whose spread is below this are constant in the data: shift them, do not scale


class SkillModel(nn.Module):
    """Encoder q(z | s, a), closed-loop decoder pi(a | z, s_t) and flow prior p(z | s_0)."""

    def __init__(self, config: SkillConfig, state_dim: int, action_dim: int,
                 velocity_dims: tuple[int, ...] | list[int] = ()) -> None:
        super().__init__()
        #: the skill state's velocity features (hidden from the decoder unless ``config.decoder_velocities``)
        self.velocity_dims = tuple(int(d) for d in velocity_dims)
        self.config = config
        self.z_dim = int(config.z_dim)
        self.horizon = int(config.horizon)
        self.state_dim = int(state_dim)
        self.action_dim = int(action_dim)
        ds, da, dz = self.state_dim, self.action_dim, self.z_dim
        self.register_buffer("state_mean", torch.zeros(ds))
        self.register_buffer("state_std", torch.ones(ds))
        self.encoder_lstm = nn.LSTM(ds + da, config.encoder_hidden, batch_first=True)
        self.encoder_head = _mlp([config.encoder_hidden, *config.encoder_mlp, 2 * dz])
        drop = set(config.decoder_drop_dims) | (set() if config.decoder_velocities else set(self.velocity_dims))
        if any(d >= ds for d in drop):
            raise UserError(f"decoder state dimensions {sorted(drop)} reach outside a {ds}-d skill state")
        keep = [i for i in range(ds) if i not in drop]
        self.register_buffer("decoder_index", torch.tensor(keep, dtype=torch.long), persistent=False)
        self.decoder = _mlp([dz + len(keep), *config.decoder_hidden, da], config.decoder_activation,
                            config.decoder_batchnorm)
        # zuko's RealNVP: affine couplings with alternating masks; each conditioner sees (z_a ++ s_0).
        self.prior = zuko.flows.RealNVP(dz, context=ds, transforms=config.flow_layers,
                                        hidden_features=tuple(config.flow_hidden))

    # ------------------------------------------------------------------------------------------------
    # Normalisation
    # ------------------------------------------------------------------------------------------------
    @torch.no_grad()
    def fit_normalizer(self, states: Tensor) -> None:
        """Set the state normalisation from training states ``(..., ds)`` (identity if disabled)."""
        if not self.config.normalize_states:
            return
        flat = states.reshape(-1, self.state_dim).double()
        mean, std = flat.mean(0), flat.std(0)
        std = torch.where(std < _MIN_STD, torch.ones_like(std), std)
        self.state_mean.copy_(mean.float())
        self.state_std.copy_(std.float())

    def normalize(self, s: Tensor) -> Tensor:
        x = (s - self.state_mean) / self.state_std
        clip = float(self.config.state_clip)
        return x.clamp(-clip, clip) if clip > 0 else x

    # ------------------------------------------------------------------------------------------------
    # Embedding
    # ------------------------------------------------------------------------------------------------
    def encode(self, states: Tensor, actions: Tensor) -> tuple[Tensor, Tensor]:
        """Posterior (mean, log-std), each ``[B, dz]``, of windows ``states [B,H,ds]``, ``actions [B,H,da]``."""
        x = torch.cat([self.normalize(states), actions], dim=-1)
        _, (h, _) = self.encoder_lstm(x)
        mu, log_std = self.encoder_head(h[-1]).chunk(2, dim=-1)
        return mu, log_std.clamp(*_LOG_STD_RANGE)

    def decode(self, z: Tensor, s: Tensor) -> Tensor:
        """Closed-loop action ``[B, da]`` in [-1, 1] for skill ``z [B,dz]`` in skill state ``s [B,ds]``."""
        s_n = self.normalize(s)
        if len(self.decoder_index) != self.state_dim:
            s_n = s_n[..., self.decoder_index]
        return torch.tanh(self.decoder(torch.cat([z, s_n], dim=-1)))

    def decode_window(self, z: Tensor, states: Tensor) -> Tensor:
        """Actions ``[B,H,da]`` for every step of windows ``states [B,H,ds]`` under skills ``z [B,dz]``."""
        b, h, _ = states.shape
        za = z.unsqueeze(1).expand(b, h, self.z_dim).reshape(b * h, self.z_dim)
        return self.decode(za, states.reshape(b * h, self.state_dim)).reshape(b, h, self.action_dim)

    # ------------------------------------------------------------------------------------------------
    # Prior
    # ------------------------------------------------------------------------------------------------
    def prior_dist(self, s0: Tensor):
        """The flow prior p(z | s_0) as a distribution (``log_prob``, ``rsample``, ``transform``)."""
        return self.prior(self.normalize(s0))

    def prior_log_prob(self, z: Tensor, s0: Tensor) -> Tensor:
        """log p(z | s_0), ``[B]``."""
        return self.prior_dist(s0).log_prob(z)

    def z_to_prior(self, z: Tensor, s0: Tensor) -> Tensor:
        """g = f(z; s_0): a skill mapped into the flow's base space."""
        return self.prior_dist(s0).transform(z)

    def prior_to_z(self, g: Tensor, s0: Tensor) -> Tensor:
        """z = f^-1(g; s_0): the skill a base-space point ``g [B,dz]`` stands for in state ``s0 [B,ds]``."""
        return self.prior_dist(s0).transform.inv(g)

    def sample_prior(self, s0: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """z ~ p(z | s_0), ``[B, dz]``; pass ``generator`` for reproducible draws."""
        g = torch.randn(s0.shape[0], self.z_dim, generator=generator, dtype=s0.dtype, device=s0.device)
        return self.prior_to_z(g, s0)

    # ------------------------------------------------------------------------------------------------
    # Training objective
    # ------------------------------------------------------------------------------------------------
    def losses(self, states: Tensor, actions: Tensor, generator: torch.Generator | None = None,
               sample: bool = True) -> dict[str, Tensor]:
        """The joint objective on a batch of windows.

        ``loss = recon + beta * kl + flow_nll``: MSE reconstruction of the window's actions by the
        closed-loop decoder, KL(q(z|s,a) || N(0, I)), and the flow prior's negative log-likelihood of the
        posterior sample *detached*, so the prior fits the embedding without shaping it. ``sample=False``
        decodes the posterior mean (validation).
        """
        mu, log_std = self.encode(states, actions)
        if sample:
            eps = torch.randn(mu.shape, generator=generator, dtype=mu.dtype, device=mu.device)
            z = mu + log_std.exp() * eps
        else:
            z = mu
        recon = torch.mean((self.decode_window(z, states) - actions) ** 2)
        kl_per = 0.5 * torch.sum(mu**2 + torch.exp(2 * log_std) - 1.0 - 2 * log_std, dim=-1)
        kl = kl_per.sum() if self.config.kl_reduction == "sum" else kl_per.mean()
        flow_nll = -self.prior_log_prob(z.detach(), states[:, 0]).mean()
        total = recon + self.config.beta * kl + flow_nll
        return {"loss": total, "recon": recon, "kl": kl_per.mean(), "flow_nll": flow_nll}


# ----------------------------------------------------------------------------------------------------
# Checkpoints
# ----------------------------------------------------------------------------------------------------
def save_skill_model(model: SkillModel, path: str | os.PathLike, meta: dict[str, Any] | None = None) -> Path:
    """Write a checkpoint (state dict, config, dims, ``meta``) atomically; loads with weights_only=True.

    ``meta`` holds plain values only (str, int, float, bool, lists, dicts of those): e.g. the dataset it
    was trained on and the final validation figures.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "model": "reskill",
        "config": model.config.to_dict(),
        "state_dim": model.state_dim,
        "action_dim": model.action_dim,
        "velocity_dims": list(model.velocity_dims),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "meta": dict(meta or {}),
    }
    atomic_torch_save(payload, path)
    return path


def read_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """The raw checkpoint dict, validated; any unreadable or foreign file is a one-line UserError."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"skill model {str(path)!r} does not exist")
    payload = load_checkpoint(path, CHECKPOINT_FORMAT, "skill-model checkpoint")
    if payload.get("version") != CHECKPOINT_VERSION:
        raise UserError(f"{str(path)!r}: checkpoint version {payload.get('version')!r} is not supported "
                        f"(this harness reads version {CHECKPOINT_VERSION})")
    return payload


def load_skill_model(path: str | os.PathLike) -> SkillModel:
    """Load a checkpoint written by :func:`save_skill_model`: frozen, in eval mode, on the CPU.

    The checkpoint's ``meta`` is attached as ``model.meta``.
    """
    payload = read_checkpoint(path)
    try:
        config = SkillConfig.from_dict(payload["config"])
        model = SkillModel(config, int(payload["state_dim"]), int(payload["action_dim"]),
                           velocity_dims=[int(d) for d in payload.get("velocity_dims", [])])
        model.load_state_dict(payload["state_dict"])
    except (KeyError, TypeError, RuntimeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UserError(f"{str(path)!r}: skill-model checkpoint does not match this harness ({first})") from None
    model.meta = dict(payload.get("meta") or {})
    model.eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model


def gaussian_log_prob(x: Tensor) -> Tensor:
    """log N(x; 0, I) summed over the last axis (used to check change-of-variables consistency)."""
    return -0.5 * (x**2).sum(-1) - 0.5 * x.shape[-1] * math.log(2 * math.pi)
