"""ReSkill's agent configuration: the fields, the ``paper`` and ``released`` presets, the ablations' fixed
settings and the residual's gate.

How the agent uses them is in :mod:`reskill_bench.reskill.agent`. Time limits: ``hl_time_limit`` and
``res_time_limit`` say how each level treats the end of an episode at the task's horizon. ``finite`` (the
paper's objective, a finite-horizon sum of K = T/H skill rewards) ends the return there, so value targets are
bounded by the task's largest achievable return; ``bootstrap`` (the released code) bootstraps from the value
of the state the episode was cut at, so with discount 0.99 the values approach an infinite-horizon return,
~20x an episode's for the high level.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from reskill_bench.agents.ppo import PPOConfig
from reskill_bench.errors import UserError, unknown_name
from reskill_bench.settings import apply_settings

PRIORS = ("flow", "none")
TIME_LIMITS = ("finite", "bootstrap")
NORMALIZERS = ("auto", "running", "none")


@dataclass(frozen=True)
class ReSkillConfig:
    """Everything that determines a ReSkill training run (besides the skill model and the seed)."""

    name: str = "paper"
    prior: str = "flow"  # flow: the HL acts in the flow's base space; none: the HL acts in z directly
    residual: bool = True  # false: w = 0 throughout (the no-residual ablation)
    warmup_steps: int = 20_000  # env steps of high-level-only training before the gate opens
    gate_C: float = 10_000.0  # gate midpoint, env steps after the warm-up
    gate_k: float = 3e-4  # gate steepness
    rollout_steps: int = 4_000  # env steps between PPO updates of both levels
    hl_time_limit: str = "finite"  # finite | bootstrap: see the module docstring
    res_time_limit: str = "finite"
    #: the residual sees z clipped to +-this: the flow's inverse of a drifting high-level mean can return
    #: skills far outside the demonstrations' latent range, and unbounded inputs let one Adam step move the
    #: residual's policy and value arbitrarily far
    residual_z_clip: float = 5.0
    hl: PPOConfig = field(default_factory=PPOConfig)
    res: PPOConfig = field(default_factory=PPOConfig)
    #: policy-input normalisation of the skill state: auto = the skill model's own (fitted on the demonstration
    #: data) when it has one, else running mean/std; running; none.
    normalize_obs: str = "auto"
    meaningful_steps: int = 10_000  # the meaningful-skill ratio counts skills started in these first env steps
    meaningful_threshold: float = 0.01  # metres the object must move during a skill (reskill/meaningful.py)
    object_name: str = "object0"
    callback_interval: int = 1_000  # env steps between learn() callbacks

    def __post_init__(self) -> None:
        problems = []
        if self.prior not in PRIORS:
            problems.append(f"prior must be one of {', '.join(PRIORS)}")
        for f in ("hl_time_limit", "res_time_limit"):
            if getattr(self, f) not in TIME_LIMITS:
                problems.append(f"{f} must be one of {', '.join(TIME_LIMITS)}")
        if self.residual_z_clip <= 0:
            problems.append("residual_z_clip must be > 0")
        if self.normalize_obs not in NORMALIZERS:
            problems.append(f"normalize_obs must be one of {', '.join(NORMALIZERS)}")
        if self.warmup_steps < 0:
            problems.append("warmup_steps must be >= 0")
        if self.gate_k <= 0:
            problems.append("gate_k must be > 0")
        if self.rollout_steps < 1:
            problems.append("rollout_steps must be >= 1")
        if self.meaningful_steps < 0 or self.meaningful_threshold < 0:
            problems.append("meaningful_steps and meaningful_threshold must be >= 0")
        if self.callback_interval < 1:
            problems.append("callback_interval must be >= 1")
        if problems:
            raise UserError(f"reskill config {self.name!r}: " + "; ".join(problems))


#: The paper's values: PPO clip 0.2, gamma 0.99, lr 3e-4, minibatch 64, 2 x 256 ReLU nets; warm-up 20,000
#: env steps, gate C = 10,000, k = 3e-4. Values the paper does not give are this harness's choices:
#: GAE lambda 0.95, 10 epochs, grad-norm 0.5, target KL 0.015, rollouts of 4,000 env steps, a high-level
#: std of 1 at the start (so its first draws g are the flow's base N(0, I)) and a residual std of 0.1.
#: Both levels optimise the finite-horizon return (the paper's objective over K = T/H skills).
#: The residual's std was 0.6 (the released code's exp(-0.5)) until the ladder's rung 3 measured what it
#: does once the gate opens: noise of 0.6 on every action (actions are in [-1, 1]) breaks the skills'
#: execution, and Slippery Push's success fell from the no-residual 0.5-0.8 to 0.2-0.35 within 150k steps
#: (seed 0); at 0.1 it stayed with the no-residual curve (0.6, 0.6, 0.8 at 50k, 100k, 150k).
PAPER = ReSkillConfig(
    name="paper",
    hl=PPOConfig(log_std_init=0.0),
    res=PPOConfig(log_std_init=math.log(0.1)),
)

# The released code (Spinning Up PPO, 15 MPI workers): 64 x 64 tanh, clip 0.3, lambda 0.97, pi lr 1e-4,
# vf lr 1e-3, 180 full-batch policy and value iterations per update with target KL 0.3 (HL) / 0.9 (residual),
# 3,000 HL decisions (30,000 env steps) per update, std = exp(log_std) clipped to [0.2, 1.0] from an initial
# log-std of -0.5 (one Gaussian-actor class serves both levels), no gradient clipping, no entropy bonus.
# Its training script has no separate warm-up: the gate is a logistic over total env steps, C = 18,000,
# k = 0.001 (so w < 1e-7 at the start); PyramidStack: C = 45,000, k = 1.25e-4.
_RELEASED_PPO = dict(gamma=0.99, gae_lambda=0.97, clip_ratio=0.3, pi_lr=1e-4, vf_lr=1e-3, epochs=180,
                     minibatch_size=None, ent_coef=0.0, max_grad_norm=None, hidden_sizes=(64, 64),
                     activation="tanh", log_std_init=-0.5, log_std_bounds=(math.log(0.2), 0.0))
RELEASED = ReSkillConfig(
    name="released",
    hl_time_limit="bootstrap",  # the released code bootstraps V(s') at the time limit (timeout = ep_len >= max)
    res_time_limit="bootstrap",
    warmup_steps=0,
    gate_C=18_000.0,
    gate_k=1e-3,
    rollout_steps=30_000,
    hl=PPOConfig(**_RELEASED_PPO, target_kl=0.3),
    res=PPOConfig(**_RELEASED_PPO, target_kl=0.9),
)
#: Per-task gate of the released code.
RELEASED_TASK_GATES = {"fetch-pyramid-stack": (45_000.0, 1.25e-4)}

CONFIGS: dict[str, ReSkillConfig] = {c.name: c for c in (PAPER, RELEASED)}

#: The methods built on this agent, as config overrides (the runner registers them under these names).
METHOD_OVERRIDES: dict[str, dict[str, Any]] = {
    "reskill": {},
    "reskill-no-residual": {"residual": False},
    "reskill-no-prior": {"prior": "none"},
}


def get_reskill_config(name: str = "paper", task: str | None = None,
                       overrides: Mapping[str, Any] | None = None) -> ReSkillConfig:
    """A named configuration (``paper`` or ``released``), with the task's gate where the released code had
    one, then ``key=value`` overrides (dotted for the levels: ``hl.clip_ratio=0.3``), validated by
    :func:`reskill_bench.settings.apply_settings`."""
    if name not in CONFIGS:
        raise unknown_name("reskill config", name, CONFIGS)
    cfg = CONFIGS[name]
    if name == "released" and task in RELEASED_TASK_GATES:
        c, k = RELEASED_TASK_GATES[task]
        cfg = replace(cfg, gate_C=c, gate_k=k)
    if overrides:
        cfg = apply_settings("reskill", ReSkillConfig, overrides, base=cfg, frozen=("name",))
    if not cfg.residual:
        # Without a residual its settings change nothing; fixed values keep the ablation's config (and so its
        # trial hash) independent of them, so tuning the residual never invalidates no-residual results.
        cfg = replace(cfg, res=PPOConfig(), res_time_limit="finite", residual_z_clip=ReSkillConfig.residual_z_clip)
    return cfg


def gate_weight(env_steps: int, config: ReSkillConfig) -> float:
    """The residual's weight w after ``env_steps`` env steps (0 during the warm-up and without a residual)."""
    if not config.residual or env_steps < config.warmup_steps:
        return 0.0
    x = env_steps - config.warmup_steps
    e = -config.gate_k * (x - config.gate_C)
    return 0.0 if e > 700 else 1.0 / (1.0 + math.exp(e))
