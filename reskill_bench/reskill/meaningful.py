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
