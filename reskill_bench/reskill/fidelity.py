"""Skill fidelity: how much of its demonstrators' success a skill model can reproduce, closed loop.

No high-level policy can do better with a skill model than an *oracle* high level that always picks the
skill the demonstrator would have executed. That ceiling is measured here:

* at every skill boundary (every H steps) the simulator state is copied, the demonstrator (a copy of it,
  phase and all) acts for H steps from there, and the copy is rewound: those H (skill state, action) pairs
  are the demonstrator's next skill;
* the window is encoded (posterior mean), and the decoded skill is executed closed loop on the real
  episode for H steps;
* the live demonstrator watches every executed step (so its phase follows what really happens) and its
  action there is compared with the decoded one: the per-step action error along the oracle rollout.

Success is judged like every evaluation of the harness, at the episode's last step, and also at any step
(the skills may reach the goal but fail to hold it). The demonstrator's own success on the same seeds,
noise-free, is the reference: ``ratio = oracle_success / demonstrator_success``.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import torch

from reskill_bench.analysis.stats import fraction_ci
from reskill_bench.errors import UserError
from reskill_bench.reskill.model import SkillModel

__all__ = ["OracleEpisode", "oracle_episode", "demonstrator_episode", "measure_fidelity"]


@dataclass
class OracleEpisode:
    """One oracle-driven episode: success at the last step, at any step, and per-step squared action errors
    ``(T, action_dim)`` of the decoded actions against the demonstrator's at the same states."""

    success: bool
    success_any_step: bool
    sq_errors: np.ndarray


class _SimState:
    """Run a look-ahead on a copy of a MuJoCo gymnasium env's ``MjData``, leaving the original untouched.

    A copy of the whole data, not a saved integration state: after ``mj_step`` the derived quantities
    (body poses, which Fetch's mocap control reads) lag the state by a substep, and recomputing them with
    ``mj_forward`` on restore would hand the episode slightly different inputs than it had.
    """

    def __init__(self, env) -> None:
        u = env.unwrapped
        if not (isinstance(getattr(u, "model", None), mujoco.MjModel) and isinstance(getattr(u, "data", None),
                                                                                    mujoco.MjData)):
            raise UserError(f"skill fidelity needs a MuJoCo env exposing model and data; {type(u).__name__} "
                            f"does not")
        self.env = u

    def save(self) -> mujoco.MjData:
        """Point the env at a copy of its data; returns the original."""
        original = self.env.data
        self.env.data = copy.copy(original)
        return original

    def restore(self, original: mujoco.MjData) -> None:
        self.env.data = original


def _skill_state(env, obs) -> np.ndarray:
    return np.asarray(env.unwrapped.skill_state(obs), dtype=np.float32)


def _lookahead(env, demonstrator, obs, horizon: int, sim: _SimState) -> tuple[np.ndarray, np.ndarray]:
    """The demonstrator's next ``horizon`` (skill states, actions) from ``obs``, the simulator rewound after."""
    u = env.unwrapped
    saved = sim.save()
    demo = copy.deepcopy(demonstrator)
    states, actions = [], []
    o = obs
    for _ in range(horizon):
        states.append(_skill_state(env, o))
        a = np.asarray(demo.act(o), dtype=np.float32)
        actions.append(a)
        o, *_ = u.step(a)  # the unwrapped env: the time limit does not count look-ahead steps
    sim.restore(saved)
    return np.asarray(states), np.asarray(actions)


@torch.no_grad()
def oracle_episode(model: SkillModel, env, demonstrator, seed: int) -> OracleEpisode:
    """Run one episode of ``env`` (reset with ``seed``) with skills chosen by the demonstrator oracle."""
    sim = _SimState(env)
    demonstrator.reset(np.random.default_rng(seed))
    obs, _ = env.reset(seed=seed)
    h = model.horizon
    errors, successes = [], []
    t, z = 0, None
    while True:
        if t % h == 0:
            states, actions = _lookahead(env, demonstrator, obs, h, sim)
            z, _ = model.encode(torch.as_tensor(states)[None], torch.as_tensor(actions)[None])
        s = _skill_state(env, obs)
        a = model.decode(z, torch.as_tensor(s)[None])[0].numpy()
        expert = np.asarray(demonstrator.act(obs), dtype=np.float32)  # the live demonstrator follows the episode
        errors.append((a - expert) ** 2)
        obs, _, terminated, truncated, info = env.step(a)
        successes.append(bool(info["is_success"]))
        t += 1
        if terminated or truncated:
            break
    return OracleEpisode(successes[-1], any(successes), np.asarray(errors))


def demonstrator_episode(env, demonstrator, seed: int) -> tuple[bool, bool]:
    """(success at the last step, at any step) of the demonstrator itself on the episode of ``seed``."""
    demonstrator.reset(np.random.default_rng(seed))
    obs, _ = env.reset(seed=seed)
    successes = []
    while True:
        obs, _, terminated, truncated, info = env.step(demonstrator.act(obs))
        successes.append(bool(info["is_success"]))
        if terminated or truncated:
            return successes[-1], any(successes)


def _ratio_ci(oracle: np.ndarray, demo: np.ndarray, seed: int, n_boot: int = 5000) -> tuple[float, float]:
    """Percentile-bootstrap 95 % CI of mean(oracle) / mean(demo), resampling paired episodes."""
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(oracle), size=(n_boot, len(oracle)))
    num, den = oracle[idx].mean(1), demo[idx].mean(1)
    r = np.where(den > 0, num / np.maximum(den, 1e-12), np.nan)
    lo, hi = np.nanquantile(r, [0.025, 0.975])
    return float(lo), float(hi)


def measure_fidelity(model: SkillModel, task: str, *, episodes: int = 100, seed: int = 0,
                     demonstrators: Sequence[str] | None = None, progress=None) -> dict[str, Any]:
    """Oracle and demonstrator success of ``model`` on ``task``, per demonstrator and pooled.

    Each demonstrator (default: the task's own, noise-free) runs ``episodes`` episodes on the reset seeds
    ``seed, seed+1, ...``, once by itself and once as the oracle of the skill model. ``ci`` is the seeded
    bootstrap 95 % CI of the pooled last-step oracle success; ``ratio_ci`` that of the ratio.
    """
    from reskill_bench.tasks import get_task
    from reskill_bench.tasks.demonstrators import get_demonstrator

    if episodes < 1:
        raise UserError(f"fidelity episodes must be >= 1, got {episodes}")
    spec = get_task(task)
    if spec.skill_state_dim != model.state_dim or spec.action_dim != model.action_dim:
        raise UserError(f"task {task!r} has skill state {spec.skill_state_dim} / action {spec.action_dim}, the "
                        f"model expects {model.state_dim} / {model.action_dim}")
    names = list(demonstrators or spec.demonstrators)
    if not names:
        raise UserError(f"task {task!r} has no scripted demonstrator to act as the oracle")
    env = spec.make()
    per: dict[str, Any] = {}
    pooled = {"oracle": [], "oracle_any": [], "demo": [], "demo_any": [], "errors": []}
    try:
        for name in names:
            o_last, o_any, d_last, d_any, errs = [], [], [], [], []
            for i in range(episodes):
                ep = oracle_episode(model, env, get_demonstrator(name, noise=0.0), seed + i)
                dl, da = demonstrator_episode(env, get_demonstrator(name, noise=0.0), seed + i)
                o_last.append(ep.success)
                o_any.append(ep.success_any_step)
                d_last.append(dl)
                d_any.append(da)
                errs.append(ep.sq_errors)
                if progress is not None:
                    progress.update(1)
            per[name] = _summary(o_last, o_any, d_last, d_any, errs, seed)
            for k, v in zip(("oracle", "oracle_any", "demo", "demo_any", "errors"), (o_last, o_any, d_last, d_any,
                                                                                     errs)):
                pooled[k] += v
    finally:
        env.close()
    out = _summary(pooled["oracle"], pooled["oracle_any"], pooled["demo"], pooled["demo_any"], pooled["errors"], seed)
    out["demonstrators"] = names
    out["per_demonstrator"] = per
    return out


def _summary(o_last, o_any, d_last, d_any, errors, seed) -> dict[str, Any]:
    o, d = np.asarray(o_last, float), np.asarray(d_last, float)
    ci = fraction_ci(o, seed=seed)
    # Per step of the episode (episodes of one task share a horizon; ragged ones are padded with NaN).
    steps = max(len(e) for e in errors)
    by_step = np.full((len(errors), steps), np.nan)
    for i, e in enumerate(errors):
        by_step[i, :len(e)] = e.mean(1)
    flat = np.concatenate(errors)
    ratio = float(o.mean() / d.mean()) if d.mean() > 0 else float("nan")
    rlo, rhi = _ratio_ci(o, d, seed) if d.mean() > 0 else (float("nan"), float("nan"))
    return {
        "oracle_success": ci.value, "oracle_success_any_step": float(np.mean(o_any)),
        "demonstrator_success": float(d.mean()), "demonstrator_success_any_step": float(np.mean(d_any)),
        "episodes": int(len(o)), "ci": [ci.lo, ci.hi], "ratio": ratio, "ratio_ci": [rlo, rhi],
        "action_mse": float(flat.mean()), "action_mse_xyz": float(flat[:, :3].mean()),
        "action_mse_gripper": float(flat[:, 3:].mean()) if flat.shape[1] > 3 else float("nan"),
        "action_mse_by_step": [round(float(x), 6) for x in np.nanmean(by_step, 0)],
    }
