"""A small, randomly initialised skill model with the interface the agents use (test double).

It has what ``reskill_bench.reskill.SkillModel`` offers the RL side: ``z_dim``, ``horizon``, ``state_dim``,
``action_dim``, ``decode(z, s)`` in [-1, 1], ``prior_to_z(g, s0)`` (an invertible, state-conditioned affine
map standing in for the flow) and optionally ``normalize(s)``.
"""

from __future__ import annotations

import torch
from torch import nn


class TinySkillModel(nn.Module):
    def __init__(self, state_dim: int = 28, action_dim: int = 4, z_dim: int = 4, horizon: int = 10,
                 seed: int = 0, with_normalizer: bool = True):
        super().__init__()
        self.state_dim, self.action_dim, self.z_dim, self.horizon = state_dim, action_dim, z_dim, horizon
        g = torch.Generator().manual_seed(seed)
        self.decoder = nn.Sequential(nn.Linear(z_dim + state_dim, 32), nn.ReLU(), nn.Linear(32, action_dim))
        self.cond = nn.Linear(state_dim, 2 * z_dim)
        with torch.no_grad():
            for p in self.parameters():
                p.copy_(torch.randn(p.shape, generator=g) * 0.3)
        if with_normalizer:
            # Rough Fetch scales: positions around 1 m, the rest near 0.
            self.register_buffer("state_mean", torch.zeros(state_dim))
            self.register_buffer("state_std", torch.full((state_dim,), 0.5))
        else:
            self.normalize = None  # type: ignore[assignment]  # no normaliser: the agent keeps running stats

    def normalize(self, s: torch.Tensor) -> torch.Tensor:  # noqa: F811 (replaced by None when disabled)
        return (s - self.state_mean) / self.state_std

    def decode(self, z: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.decoder(torch.cat([z, s], dim=-1)))

    def prior_to_z(self, g: torch.Tensor, s0: torch.Tensor) -> torch.Tensor:
        log_scale, shift = self.cond(s0).chunk(2, dim=-1)
        return g * torch.exp(0.5 * torch.tanh(log_scale)) + shift
