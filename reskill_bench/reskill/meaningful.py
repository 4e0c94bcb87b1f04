"""The meaningful-skill analysis (docs/methods.md, "Meaningful skills").

ReSkill reports that over 45 % of the skills executed early in training are meaningful with the
state-conditioned prior, against under 1 % with z ~ N(0, I). No definition was published, so this harness
fixes one: *a skill execution is meaningful when the task object moves more than ``threshold`` (1 cm)
during its H steps*, i.e. when the object's largest distance from where it stood at the skill's start
exceeds the threshold. The same test is used here (skills from start states of a downstream task) and by
the RL agents (the skills executed in their first env steps).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from reskill_bench.analysis.stats import fraction_ci
from reskill_bench.reskill.model import SkillModel

DEFAULT_THRESHOLD = 0.01  # metres


def displacement(object_positions: np.ndarray) -> np.ndarray:
    """Largest distance of the object from its first position, over a trajectory ``(..., T+1, 3)``."""
    p = np.asarray(object_positions, dtype=np.float64)
    if p.ndim < 2 or p.shape[-1] != 3:
        raise ValueError(f"object_positions must have shape (..., T, 3), got {p.shape}")
    return np.linalg.norm(p - p[..., :1, :], axis=-1).max(axis=-1)


def meaningful(object_positions: np.ndarray, threshold: float = DEFAULT_THRESHOLD) -> np.ndarray | bool:
    """Whether each skill execution moved the object by more than ``threshold`` metres.

    ``object_positions`` is the object's position at the skill's start and after each of its steps,
    ``(T+1, 3)`` for one execution (returns a bool) or ``(N, T+1, 3)`` for N (returns a bool array).
    """
    moved = displacement(object_positions) > threshold
    return bool(moved) if np.ndim(moved) == 0 else moved


@dataclass
class SkillRollouts:
    """Executions of skills from one source: per-execution displacement, episode and decoded actions."""

    source: str
    displacement: list[float] = field(default_factory=list)
    episode: list[int] = field(default_factory=list)
    actions: list[np.ndarray] = field(default_factory=list)

    def summary(self, threshold: float, seed: int = 0) -> dict[str, float | int]:
        d = np.asarray(self.displacement)
        ok = d > threshold
        ci = fraction_ci(ok, np.asarray(self.episode), seed=seed)
        acts = np.concatenate(self.actions) if self.actions else np.zeros((0, 1))
        return {
            "executions": int(d.size),
            "meaningful": ci.value, "ci_low": ci.lo, "ci_high": ci.hi,
            "median_displacement_m": float(np.median(d)) if d.size else float("nan"),
            "actions_at_bounds": float((np.abs(acts) > 0.99).mean()) if acts.size else float("nan"),
            # sensitivity of the ratio to the (unpublished) threshold
            "meaningful_by_threshold": {f"{t:g}": float(np.mean(d > t)) if d.size else float("nan")
                                        for t in (0.005, 0.01, 0.02, 0.05)},
        }


def _skill_state(env, obs) -> np.ndarray:
    return np.asarray(env.unwrapped.skill_state(obs), dtype=np.float32)


@torch.no_grad()
def execute_skill(model: SkillModel, env, obs, z: torch.Tensor, object_name: str = "object0"):
    """Run skill ``z [dz]`` for H steps in closed loop from ``obs``.

    Returns (object positions ``(H'+1, 3)``, actions ``(H', da)``, last obs, whether the episode ended);
    H' < H only when the episode ends first.
    """
    positions = [env.unwrapped.object_position(object_name)]
    actions = []
    done = False
    for _ in range(model.horizon):
        s = torch.as_tensor(_skill_state(env, obs)).unsqueeze(0)
        a = model.decode(z.unsqueeze(0), s)[0].numpy()
        obs, _, terminated, truncated, _ = env.step(a)
        actions.append(a)
        positions.append(env.unwrapped.object_position(object_name))
        if terminated or truncated:
            done = True
            break
    return np.asarray(positions), np.asarray(actions), obs, done


def run_skill_analysis(model: SkillModel, env, *, samples: int, seed: int = 0, skills_per_episode: int = 1,
                       object_name: str = "object0", progress=None) -> dict[str, SkillRollouts]:
    """Execute skills drawn from the flow prior and from N(0, I) on ``env``.

    For each of ``samples`` episodes (reset with seed ``seed + i``, the same start state for both
    sources), chain ``skills_per_episode`` skills from each source, re-drawing z at every skill start
    (prior draws conditioned on the current skill state, as a fresh high-level policy would).
    """
    gen = torch.Generator().manual_seed(seed)
    out = {"prior": SkillRollouts("prior"), "isotropic": SkillRollouts("isotropic")}
    for i in range(samples):
        for source, rollouts in out.items():
            obs, _ = env.reset(seed=seed + i)
            for _ in range(skills_per_episode):
                if source == "prior":
                    s0 = torch.as_tensor(_skill_state(env, obs)).unsqueeze(0)
                    z = model.sample_prior(s0, generator=gen)[0]
                else:
                    z = torch.randn(model.z_dim, generator=gen)
                pos, acts, obs, done = execute_skill(model, env, obs, z, object_name)
                rollouts.displacement.append(float(displacement(pos)))
                rollouts.episode.append(i)
                rollouts.actions.append(acts)
                if done:
                    break
        if progress is not None:
            progress.update(1)
    return out


# ----------------------------------------------------------------------------------------------------
# Where N(0, I) draws fall relative to the skills the demonstrations occupy
# ----------------------------------------------------------------------------------------------------
def latent_spread(means: np.ndarray, log_stds: np.ndarray | None = None) -> dict[str, Any]:
    """How far the posterior means of demonstration windows ``[N, dz]`` spread in latent space.

    ``mean_std`` is the per-dimension standard deviation averaged over dimensions: about 1 when the
    aggregate posterior matches N(0, I) in scale, far below 1 when the skills occupy a small ball that
    N(0, I) draws mostly miss, far above 1 when they spread beyond it. ``posterior_std`` is the mean of
    exp(log-std), the width of each window's own posterior.
    """
    mu = np.asarray(means, dtype=np.float64)
    if mu.ndim != 2 or mu.shape[0] < 2:
        raise ValueError(f"means must have shape (N >= 2, dz), got {mu.shape}")
    std = mu.std(axis=0)
    out: dict[str, Any] = {"std_per_dim": std.tolist(), "mean_std": float(std.mean()),
                           "mean_norm": float(np.linalg.norm(mu, axis=1).mean())}
    if log_stds is not None:
        out["posterior_std"] = float(np.exp(np.asarray(log_stds, dtype=np.float64)).mean())
    return out


def _nearest(queries: np.ndarray, points: np.ndarray, *, exclude_self: bool = False,
             chunk: int = 1024) -> np.ndarray:
    """Euclidean distance from each query to its nearest point (to the nearest other one when the queries
    are the points themselves)."""
    out = np.empty(len(queries))
    for lo in range(0, len(queries), chunk):
        q = queries[lo:lo + chunk]
        d2 = (q * q).sum(1)[:, None] - 2.0 * q @ points.T + (points * points).sum(1)[None, :]
        if exclude_self:
            d2[np.arange(len(q)), np.arange(lo, lo + len(q))] = np.inf
        out[lo:lo + chunk] = np.sqrt(np.maximum(d2.min(axis=1), 0.0))
    return out


def outside_fraction(draws: np.ndarray, means: np.ndarray, quantile: float = 0.95) -> float:
    """The fraction of latent ``draws [M, dz]`` that fall outside the demonstrations' posterior means
    ``[N, dz]``: a draw is outside when its nearest mean is farther away than the ``quantile`` of the means'
    own nearest-neighbour distances (each mean to the nearest other). Draws from the aggregate posterior
    itself score about ``1 - quantile``; draws far from every demonstrated skill score near 1.
    """
    mu = np.asarray(means, dtype=np.float64)
    z = np.asarray(draws, dtype=np.float64)
    if mu.ndim != 2 or z.ndim != 2 or mu.shape[1] != z.shape[1] or len(mu) < 2:
        raise ValueError(f"draws {z.shape} and means {mu.shape} must be (M, dz) and (N >= 2, dz)")
    if not 0.0 < quantile < 1.0:
        raise ValueError(f"quantile must lie in (0, 1), got {quantile}")
    radius = np.quantile(_nearest(mu, mu, exclude_self=True), quantile)
    return float(np.mean(_nearest(z, mu) > radius))
