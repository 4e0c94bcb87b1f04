"""Small network builders shared by the learners and skill models."""

from __future__ import annotations

from torch import nn


def mlp(sizes: list[int], activation: str = "relu", batchnorm: bool = False) -> nn.Sequential:
    """Linear layers of ``sizes`` with an activation (and optionally BatchNorm) between them, none after."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            if batchnorm:
                layers.append(nn.BatchNorm1d(b))
            layers.append(nn.LeakyReLU(0.01) if activation == "leaky_relu" else nn.ReLU())
    return nn.Sequential(*layers)
