"""The ReSkill agent (Rana et al., CoRL 2022; docs/methods.md): skills from a frozen skill model, a high-level PPO
policy choosing them, and a residual PPO policy correcting their actions, gated in over training.

Per skill (every H env steps, or fewer when the episode ends first):
  - the high level sees s_0 (the normalised skill state) and samples g ~ pi_HL(. | s_0) in the flow's
    *base* space; the skill is z = f^-1(g; s_0) (``prior: flow``) or z = g (``prior: none``);
  - its transition is (s_0, g) with the skill's *summed* reward, discounted by its own ``hl.gamma``.
Per env step t of the skill:
  - the decoder gives a'_t = decode(z, s_t);
  - the residual sees x_t = s_t ++ z ++ a'_t and samples da_t ~ pi_delta(. | x_t);
  - the env executes a_t = clip(a'_t + w * da_t, -1, 1), w the gate (:func:`~reskill_bench.reskill.config.gate_weight`);
  - the residual's transition is (x_t, da_t) with the step reward.
Gate: w = 0 (and the residual neither acts nor learns) for the first ``warmup_steps`` env steps; then
w(x) = 1 / (1 + exp(-k (x - C))), x = env steps since the warm-up ended. ``residual: false`` keeps w = 0 and
executes a'_t unchanged throughout (the no-residual ablation).

Both levels update together every ``rollout_steps`` env steps, at the first skill boundary past it (so both
buffers end on complete transitions); ``hl_time_limit``/``res_time_limit`` say whether a time-limit cut ends
a level's return or is bootstrapped (:mod:`reskill_bench.reskill.config`).

Reproducibility and resume (:class:`~reskill_bench.agents.skill_agent.SkillAgent`): every random draw comes
from the two learners' ``torch.Generator``s and training episodes reset with seeds derived from (seed,
episode index); a checkpoint holds the nets, optimisers, generators, counters, partial rollouts, the open
skill and the episode's executed actions, replayed on load. So ``learn(a); save; load; learn(b)`` equals
``learn(a + b)``.

Speed: per-step acting runs on NumPy copies of the policy weights and of the skill model's normaliser and
decoder (:mod:`reskill_bench.reskill.inference`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from reskill_bench.agents.ppo import PPO, RolloutBuffer
from reskill_bench.agents.skill_agent import OpenSkill, SkillAgent
from reskill_bench.reskill.config import ReSkillConfig, gate_weight
from reskill_bench.reskill.inference import (RunningMeanStd, numpy_decoder, numpy_prior_inverse,
                                             numpy_state_normalizer)

_OBS_CLIP = 10.0  # normalised policy inputs are clipped to +-10 (a shifted task can leave the data's range)


@dataclass
class ReSkillSkill(OpenSkill):
    """The open skill: the high level's draw g (with its value and log-probability), the env step it started
    at, and, within the first ``meaningful_steps``, how far it has moved the object so far."""

    g: np.ndarray | None = None
    g_v: float = 0.0
    g_logp: float = 0.0
    start: int = 0
    track: bool = False
    obj_start: np.ndarray | None = None
    obj_moved: float = 0.0


def _episode_end(terminated: bool, cut: bool, time_limit: str) -> tuple[bool, bool]:
    """(terminated, truncated) as a level's buffer records them: under ``finite`` a time-limit cut ends the
    return like a termination; under ``bootstrap`` it stays a truncation, bootstrapped from V(s')."""
    bootstrap = cut and time_limit == "bootstrap"
    return terminated or (cut and not bootstrap), bootstrap


class ReSkillAgent(SkillAgent):
    """ReSkill on one training env; implements :class:`reskill_bench.agents.base.Agent`."""

    AGENT_NAME = "ReSkill agent"
    STATE_FORMAT = "reskill-bench/reskill-agent"
    STATE_VERSION = 2
    EPISODE_SALT = 0x5E5
    COUNTERS = ("env_steps", "episodes", "updates", "_steps_since_update", "_meaningful", "_skills_counted")
    SKILL_CLASS = ReSkillSkill
    skill: ReSkillSkill

    def __init__(self, env_fn: Callable[[], Any], skill_model: torch.nn.Module, config: ReSkillConfig, seed: int):
        self.config, self.seed = config, int(seed)
        self.env = env_fn()
        self.skill_model = skill_model.eval()
        for p in self.skill_model.parameters():
            p.requires_grad_(False)
        self.H = int(skill_model.horizon)
        self.ds, self.dz, self.da = int(skill_model.state_dim), int(skill_model.z_dim), int(skill_model.action_dim)
        act_shape = self.env.action_space.shape
        if act_shape != (self.da,):
            raise ValueError(f"the skill model decodes {self.da}-d actions but the env's action space is {act_shape}")

        if config.normalize_obs == "auto":
            self._norm_kind = "model" if callable(getattr(skill_model, "normalize", None)) else "running"
        else:
            self._norm_kind = config.normalize_obs
        self._rms = RunningMeanStd(self.ds)
        # NumPy fast paths for the per-step calls into the skill model (None: call the model itself)
        np_normalize = numpy_state_normalizer(skill_model)  # the model's own normaliser, which decode applies
        self._np_normalize = np_normalize if self._norm_kind == "model" else None
        self._np_decode = numpy_decoder(skill_model, np_normalize)
        self._np_prior_to_z = numpy_prior_inverse(skill_model, np_normalize) if config.prior == "flow" else None

        hl_seed, res_seed = (int(s) for s in np.random.SeedSequence([self.seed, 0xA6E47]).generate_state(2))
        self.hl = PPO(self.ds, self.dz, config.hl, seed=hl_seed % 2**31)
        self.res = PPO(self.ds + self.dz + self.da, self.da, config.res, seed=res_seed % 2**31)
        self.hl_buffer = RolloutBuffer(self.ds, self.dz, config.rollout_steps + 1)
        self.res_buffer = RolloutBuffer(self.ds + self.dz + self.da, self.da, config.rollout_steps + self.H)
        self._eval_generator = torch.Generator().manual_seed(self.seed + 7)

        self.updates = 0
        self._steps_since_update = 0
        # meaningful-skill bookkeeping over the first config.meaningful_steps env steps
        self._meaningful = 0
        self._skills_counted = 0
        self._last_stats: dict[str, float] = {}
        self._target_peak: dict[str, float] = {}
        self._init_episodes()

    # -- observation handling ----------------------------------------------------------------------
    def skill_state(self, obs: dict) -> np.ndarray:
        """The skill model's state for an observation of this task."""
        return np.asarray(self.env.unwrapped.skill_state(obs), dtype=np.float32)

    def normalize_state(self, s: np.ndarray) -> np.ndarray:
        """The policies' view of a skill state: normalised (model stats or running), clipped to +-10."""
        if self._norm_kind == "model":
            if self._np_normalize is not None:
                out = self._np_normalize(s)
            else:
                with torch.no_grad():
                    out = self.skill_model.normalize(torch.from_numpy(s)).numpy()
        elif self._norm_kind == "running":
            out = self._rms.normalize(s)
        else:
            return s.astype(np.float32)
        return np.clip(out, -_OBS_CLIP, _OBS_CLIP).astype(np.float32)

    def residual_input(self, s_norm: np.ndarray, z: np.ndarray, a_dec: np.ndarray) -> np.ndarray:
        """The residual policy's input: normalised skill state ++ skill z (clipped) ++ decoded action a'."""
        c = self.config.residual_z_clip
        return np.concatenate([s_norm, np.clip(z, -c, c), a_dec]).astype(np.float32)

    def _observe(self, obs: dict) -> None:
        self._s = self.skill_state(obs)
        if self._norm_kind == "running":
            self._rms.update(self._s.astype(np.float64))
        self._s_in = self.normalize_state(self._s)

    def _view(self, obs: dict) -> None:
        # The running normaliser already holds a restored episode's states: do not update it again.
        self._s = self.skill_state(obs)
        self._s_in = self.normalize_state(self._s)

    @torch.no_grad()
    def _decode(self, z: np.ndarray, s: np.ndarray) -> np.ndarray:
        if self._np_decode is not None:
            return self._np_decode(z, s)
        return self.skill_model.decode(torch.from_numpy(z).unsqueeze(0), torch.from_numpy(s).unsqueeze(0))[0].numpy()

    @torch.no_grad()
    def _to_z(self, g: np.ndarray, s0: np.ndarray) -> np.ndarray:
        if self.config.prior == "none":
            return g.astype(np.float32)
        if self._np_prior_to_z is not None:
            return self._np_prior_to_z(g, s0)
        z = self.skill_model.prior_to_z(torch.from_numpy(g).unsqueeze(0), torch.from_numpy(s0).unsqueeze(0))
        return z[0].numpy().astype(np.float32)

    def _residual_on(self) -> bool:
        return self.config.residual and self.env_steps >= self.config.warmup_steps

    # -- training ----------------------------------------------------------------------------------
    def _begin_skill(self) -> None:
        g, v, logp = self.hl.act(self._s_in)
        g = g.astype(np.float32)
        track = self.env_steps < self.config.meaningful_steps
        self.skill = ReSkillSkill(s0_in=self._s_in, z=self._to_z(g, self._s), g=g, g_v=v, g_logp=logp,
                                  start=self.env_steps, track=track)
        if track:
            self.skill.obj_start = self.env.unwrapped.object_position(self.config.object_name)

    def _step(self) -> None:
        cfg = self.config
        if self.skill.t == 0:
            self._begin_skill()
        sk = self.skill
        z = sk.z
        a_dec = self._decode(z, self._s)
        residual_on = self._residual_on()
        if residual_on:
            x = self.residual_input(self._s_in, z, a_dec)
            da, v_res, logp_res = self.res.act(x)
            w = gate_weight(self.env_steps, cfg)
            action = np.clip(a_dec + w * da, -1.0, 1.0).astype(np.float32)
        else:
            action = a_dec  # exactly the skill's action: no residual arithmetic at all

        obs, reward, terminated, truncated, info = self._env_step(action)
        self._steps_since_update += 1
        sk.t += 1
        sk.reward += reward
        self._observe(obs)
        if sk.track:
            d = self.env.unwrapped.object_position(cfg.object_name) - sk.obj_start
            moved = math.sqrt(float(d @ d))
            sk.obj_moved = max(sk.obj_moved, moved)

        cut = truncated and not terminated  # the time limit: bootstrap it, or end the finite-horizon return
        if residual_on:
            ends = _episode_end(terminated, cut, cfg.res_time_limit)
            boot = self.res.value(self._res_next_input(z)) if ends[1] else 0.0
            self.res_buffer.add(x, da, logp_res, v_res, reward, *ends, boot)

        episode_end = terminated or truncated
        if not (episode_end or sk.t >= self.H):
            return
        # -- the skill ended
        ends = _episode_end(terminated, cut, cfg.hl_time_limit)
        boot = self.hl.value(self._s_in) if ends[1] else 0.0
        self.hl_buffer.add(sk.s0_in, sk.g, sk.g_logp, sk.g_v, sk.reward, *ends, boot)
        if sk.track:
            self._skills_counted += 1
            self._meaningful += int(sk.obj_moved > cfg.meaningful_threshold)
        self.skill = ReSkillSkill()
        if episode_end:
            self._end_episode(info)
        if self._steps_since_update >= cfg.rollout_steps:
            self._update(z, episode_end)

    def _res_next_input(self, z: np.ndarray) -> np.ndarray:
        """Residual input at the current state under skill ``z`` (for bootstrapping)."""
        return self.residual_input(self._s_in, z, self._decode(z, self._s))

    def _update(self, z_prev: np.ndarray, episode_ended: bool) -> None:
        # The buffers' last transitions continue into the current state unless the episode just ended
        # (then they are marked done and last_value is unused).
        hl_last = 0.0 if episode_ended else self.hl.value(self._s_in)
        stats = {f"hl/{k}": v for k, v in self.hl.update(self.hl_buffer, hl_last).items()}
        self.hl_buffer.reset()
        if len(self.res_buffer):
            res_last = 0.0 if episode_ended else self.res.value(self._res_next_input(z_prev))
            stats.update({f"res/{k}": v for k, v in self.res.update(self.res_buffer, res_last).items()})
            self.res_buffer.reset()
        for level in ("hl", "res"):  # the largest value target of any update so far, per level
            top = stats.get(f"{level}/return_target_max")
            if top is not None:
                key = f"{level}/return_target_peak"
                self._target_peak[key] = max(self._target_peak.get(key, -math.inf), top)
        stats.update(self._target_peak)
        self._last_stats = stats
        self._steps_since_update = 0
        self.updates += 1

    # -- evaluation ----------------------------------------------------------------------------------
    @torch.no_grad()
    def act(self, obs: dict, deterministic: bool = True) -> np.ndarray:
        """One action on an evaluation env (own skill clock; never touches the training RNG streams)."""
        s = self.skill_state(obs)
        s_in = self.normalize_state(s)
        gen = None if deterministic else self._eval_generator
        if self._eval_t % self.H == 0 or self._eval_z is None:
            g, _, _ = self.hl.act(s_in, deterministic=deterministic, generator=gen)
            self._eval_z = self._to_z(g.astype(np.float32), s)
        self._eval_t += 1
        a_dec = self._decode(self._eval_z, s)
        if not self._residual_on():
            return a_dec
        da, _, _ = self.res.act(self.residual_input(s_in, self._eval_z, a_dec), deterministic=deterministic,
                                generator=gen)
        return np.clip(a_dec + gate_weight(self.env_steps, self.config) * da, -1.0, 1.0).astype(np.float32)

    # -- reporting -------------------------------------------------------------------------------------
    def meaningful_skill_ratio(self) -> float:
        return self._meaningful / self._skills_counted if self._skills_counted else float("nan")

    def metrics(self) -> dict[str, float]:
        recent = self.recent_metrics()
        out = {
            "env_steps": recent["env_steps"], "episodes": recent["episodes"], "updates": float(self.updates),
            "gate_weight": gate_weight(self.env_steps, self.config), "steps_per_s": recent["steps_per_s"],
            "meaningful_skill_ratio": self.meaningful_skill_ratio(),
            "meaningful_skills_counted": float(self._skills_counted),
            "train_return_mean": recent["train_return_mean"], "train_success_rate": recent["train_success_rate"],
        }
        out.update(self._last_stats)
        return out

    # -- checkpointing ---------------------------------------------------------------------------------
    def _learner_state(self) -> dict[str, Any]:
        return {"hl": self.hl.state_dict(), "res": self.res.state_dict(),
                "hl_buffer": self.hl_buffer.state_dict(), "res_buffer": self.res_buffer.state_dict(),
                "rms": self._rms.state_dict(), "last_stats": dict(self._last_stats)}

    def _load_learner_state(self, state: dict[str, Any]) -> None:
        self.hl.load_state_dict(state["hl"])
        self.res.load_state_dict(state["res"])
        self.hl_buffer.load_state_dict(state["hl_buffer"])
        self.res_buffer.load_state_dict(state["res_buffer"])
        self._rms.load_state_dict(state["rms"])
        self._last_stats = {k: float(v) for k, v in state["last_stats"].items()}
        self._target_peak = {k: v for k, v in self._last_stats.items() if k.endswith("/return_target_peak")}
