"""Skill-model configurations: the ReSkill paper's values and the released code's values.

docs/methods.md gives both where they differ. ``paper`` is the default; ``released`` is selectable by name. Any
field can be overridden from the command line with ``--set key=value``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from collections.abc import Mapping
from typing import Any

from reskill_bench.errors import UserError, unknown_name
from reskill_bench.settings import apply_settings


@dataclass(frozen=True)
class SkillConfig:
    """Everything that determines a trained ReSkill skill model (and so its artifact key).

    Architecture: an LSTM encoder over the window's (state ++ action), then an MLP to (mean, log-std) of
    q(z | s, a); a closed-loop decoder MLP (z ++ s_t) -> action with a tanh output; a RealNVP flow prior
    p(z | s_0) of ``flow_layers`` affine couplings conditioned on the window's first state.
    """

    name: str = "paper"
    # -- data
    horizon: int = 10  # H: steps per skill
    val_fraction: float = 0.1  # validation windows, split by episode
    normalize_states: bool = True  # z-score the skill state (stats stored in the checkpoint)
    #: clip z-scored states to +-this (0: no clip). The object's euler angles wrap at +-pi and reach 40-49
    #: sigma in 4-13 % of steps; unclipped, those steps drive the decoder far outside what it was fitted on.
    state_clip: float = 5.0
    # -- embedding
    z_dim: int = 4
    encoder_hidden: int = 128  # LSTM hidden size
    encoder_mlp: tuple[int, ...] = (64,)  # LSTM hidden -> these -> 2 * z_dim
    decoder_hidden: tuple[int, ...] = (128, 64)
    decoder_activation: str = "relu"  # relu | leaky_relu
    decoder_batchnorm: bool = False
    #: whether the decoder sees the skill state's velocities (the task's ``skill_state_velocity_dims``; the
    #: encoder and the prior always do). They echo the previous action, so a decoder that sees them can copy
    #: its own last action: lower teacher-forced error, more drift in closed loop. Measured on
    #: fetch-place-multigoal (2,000 episodes, 20 epochs): oracle success 63 % with them, 68 % without, action
    #: error along the oracle rollouts 0.11 -> 0.07. The paper's decoder sees the whole state; so does
    #: the ``released`` config.
    decoder_velocities: bool = False
    #: further skill-state dimensions hidden from the decoder
    decoder_drop_dims: tuple[int, ...] = ()
    # -- loss
    beta: float = 1e-4
    kl_reduction: str = "mean"  # mean: summed over z, averaged over the batch; sum: summed over both
    # -- prior
    flow_layers: int = 4
    flow_hidden: tuple[int, ...] = (64, 64)  # hidden layers of each coupling's conditioner
    # -- optimisation
    batch_size: int = 128
    lr: float = 1e-4  # Adam, encoder and decoder
    flow_lr: float = 1e-4  # Adam, flow prior
    epochs: int = 200
    seed: int = 0

    def __post_init__(self) -> None:
        problems = []
        if self.horizon < 1:
            problems.append("horizon must be >= 1")
        if not 0.0 < self.val_fraction < 1.0:
            problems.append("val_fraction must lie in (0, 1)")
        if self.z_dim < 2:
            problems.append("z_dim must be >= 2 (a coupling layer needs two halves)")
        if self.decoder_activation not in ("relu", "leaky_relu"):
            problems.append("decoder_activation must be relu or leaky_relu")
        if self.kl_reduction not in ("mean", "sum"):
            problems.append("kl_reduction must be mean or sum")
        if self.state_clip < 0:
            problems.append("state_clip must be >= 0 (0: no clip)")
        if self.beta < 0:
            problems.append("beta must be >= 0")
        if self.flow_layers < 1:
            problems.append("flow_layers must be >= 1")
        for f in ("batch_size", "epochs", "encoder_hidden"):
            if getattr(self, f) < 1:
                problems.append(f"{f} must be >= 1")
        for f in ("lr", "flow_lr"):
            if getattr(self, f) <= 0:
                problems.append(f"{f} must be > 0")
        drop = self.decoder_drop_dims
        if any(d < 0 for d in drop) or len(set(drop)) != len(drop):
            problems.append("decoder_drop_dims must be distinct indices >= 0")
        if any(h < 1 for h in (*self.encoder_mlp, *self.decoder_hidden, *self.flow_hidden)):
            problems.append("hidden layer sizes must be >= 1")
        if problems:
            raise UserError(f"skill config {self.name!r}: " + "; ".join(problems))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON/torch-safe values (tuples become lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SkillConfig:
        names = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - set(names))
        if unknown:
            raise UserError(f"unknown skill config field(s): {', '.join(unknown)}")
        kw = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
        return cls(**kw)


#: The ReSkill paper's text: batch 128, Adam lr 1e-4 for everything, 200 epochs, d_z 4, 128 -> 64 decoder.
#: The paper's text does not give beta here; 1e-4 on a per-sample KL is this harness's choice.
PAPER = SkillConfig(name="paper")

#: The released code's values: a 128 -> 64 -> 32 decoder with BatchNorm and LeakyReLU, beta 1e-8 on a summed
#: KL, and the flow trained at lr 1e-3.
RELEASED = SkillConfig(
    name="released",
    decoder_hidden=(128, 64, 32),
    decoder_activation="leaky_relu",
    decoder_batchnorm=True,
    decoder_velocities=True,
    beta=1e-8,
    kl_reduction="sum",
    flow_lr=1e-3,
)

CONFIGS: dict[str, SkillConfig] = {c.name: c for c in (PAPER, RELEASED)}


def get_config(name: str = "paper", overrides: Mapping[str, Any] | None = None) -> SkillConfig:
    """A named configuration with ``key=value`` overrides applied (:func:`reskill_bench.settings.apply_settings`)."""
    if name not in CONFIGS:
        raise unknown_name("skill config", name, CONFIGS)
    base = CONFIGS[name]
    if not overrides:
        return base
    return apply_settings("reskill (skill model)", SkillConfig, overrides, base=base, frozen=("name",))
