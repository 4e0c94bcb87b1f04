"""The ReSkill agent (Rana et al., CoRL 2022; docs/methods.md): skills from a frozen skill model, a high-level PPO
policy choosing them, and a residual PPO policy correcting their actions, gated in over training.

Per skill (every H env steps, or fewer when the episode ends first):
  - the high level sees s_0 (the normalised skill state) and samples g ~ pi_HL(. | s_0) in the flow's
    *base* space; the skill is z = f^-1(g; s_0) (``prior: flow``) or z = g (``prior: none``);
  - its transition is (s_0, g) with the skill's *summed* reward, discounted by its own ``hl.gamma``.
Per env step t of the skill:
  - the decoder gives a'_t = decode(z, s_t);
  - the residual sees x_t = s_t ++ z ++ a'_t and samples da_t ~ pi_delta(. | x_t);
  - the env executes a_t = clip(a'_t + w * da_t, -1, 1), w the gate below;
  - the residual's transition is (x_t, da_t) with the step reward.
Gate: w = 0 (and the residual neither acts nor learns) for the first ``warmup_steps`` env steps; then
w(x) = 1 / (1 + exp(-k (x - C))), x = env steps since the warm-up ended. ``residual: false`` keeps w = 0 and
executes a'_t unchanged throughout (the no-residual ablation).

Both levels update together every ``rollout_steps`` env steps, at the first skill boundary past it (so both
buffers end on complete transitions). Time limits: ``hl_time_limit`` and ``res_time_limit`` say how each level
treats the end of an episode at the task's horizon. ``finite`` (the paper's objective, a finite-horizon sum
of K = T/H skill rewards) ends the return there, so value targets are bounded by the task's largest
achievable return; ``bootstrap`` (the released code) bootstraps from the value of the state the episode was
cut at (the residual with the current z), so with discount 0.99 the values approach an infinite-horizon
return, ~20x an episode's for the high level.

Reproducibility and resume: every random draw comes from the two learners' ``torch.Generator``s, and each
training episode is reset with a seed derived from (seed, episode index). ``state_dict`` holds the nets,
optimisers, generators, counters, partial rollouts, the open skill and the current episode's executed
actions; ``load_state_dict`` re-creates the env's exact state by resetting with the episode's seed and
replaying those actions (MuJoCo is deterministic), then checks the observation matches. So
``learn(a); save; load; learn(b)`` equals ``learn(a + b)``.

Speed: per-step acting runs on NumPy copies of the policy weights and, for the harness's skill model, of its
normaliser and decoder (batch-1 torch calls cost more in dispatch than in arithmetic). Run with
``OMP_NUM_THREADS=1`` set before NumPy is imported, as the harness's trials do: a multi-threaded OpenBLAS
makes these batch-1 products several times slower on a busy machine.
"""

from __future__ import annotations

import dataclasses
import math
import time
import typing
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from reskill_bench.agents.ppo import PPO, PPOConfig, RolloutBuffer
from reskill_bench.errors import UserError, close_matches, unknown_name

PRIORS = ("flow", "none")
TIME_LIMITS = ("finite", "bootstrap")
NORMALIZERS = ("auto", "running", "none")
STATE_FORMAT = "reskill-bench/reskill-agent"
STATE_VERSION = 1
_OBS_CLIP = 10.0  # normalised policy inputs are clipped to +-10 (a shifted task can leave the data's range)


# -------------------------------------------------------------------------------------------------
# Configuration
# -------------------------------------------------------------------------------------------------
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
    meaningful_threshold: float = 0.01  # metres the object must move during a skill (skills/meaningful.py)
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

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.to_dict() if isinstance(v, PPOConfig) else v
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ReSkillConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise UserError(f"unknown reskill config field(s): {', '.join(unknown)}")
        kw = dict(d)
        for level in ("hl", "res"):
            if level in kw and isinstance(kw[level], dict):
                kw[level] = _ppo_from_dict(kw[level], level)
        return cls(**kw)

    def with_overrides(self, overrides: dict[str, str] | None) -> ReSkillConfig:
        """``{"residual": "false", "hl.clip_ratio": "0.3"}`` applied (string values, typed by the fields)."""
        if not overrides:
            return self
        top: dict[str, Any] = {}
        nested: dict[str, dict[str, Any]] = {"hl": {}, "res": {}}
        fields = _field_types(ReSkillConfig)
        ppo_fields = _field_types(PPOConfig)
        for key, text in overrides.items():
            head, _, sub = key.partition(".")
            if head in nested and sub:
                if sub not in ppo_fields:
                    raise _unknown_key(key, [f"{head}.{n}" for n in ppo_fields])
                nested[head][sub] = _parse_value(key, text, ppo_fields[sub])
            elif key in fields and key not in ("name", "hl", "res"):
                top[key] = _parse_value(key, text, fields[key])
            else:
                known = [n for n in fields if n not in ("name", "hl", "res")]
                known += [f"{lv}.{n}" for lv in ("hl", "res") for n in ppo_fields]
                raise _unknown_key(key, known)
        for level, changes in nested.items():
            if changes:
                try:
                    top[level] = dataclasses.replace(getattr(self, level), **changes)
                except ValueError as e:
                    raise UserError(f"--set {level}.*: {e}") from None
        return dataclasses.replace(self, **top)


def _ppo_from_dict(d: dict[str, Any], level: str) -> PPOConfig:
    names = {f.name for f in dataclasses.fields(PPOConfig)}
    unknown = sorted(set(d) - names)
    if unknown:
        raise UserError(f"unknown {level} PPO config field(s): {', '.join(unknown)}")
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
    try:
        return PPOConfig(**kw)
    except ValueError as e:
        raise UserError(f"{level}: {e}") from None


def _field_types(cls) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _unknown_key(key: str, known: list[str]) -> UserError:
    hint = close_matches(key, known)
    extra = f"; did you mean {', '.join(repr(h) for h in hint)}?" if hint else ""
    return UserError(f"--set {key}: unknown reskill config field{extra}")


def _parse_value(key: str, text: str, tp: Any) -> Any:
    """Parse ``text`` as a value of type ``tp`` (bool, int, float, str, tuples of numbers, Optional[...])."""
    args = typing.get_args(tp)
    low = text.strip().lower()
    if type(None) in args:
        if low in ("none", "null", ""):
            return None
        tp = next(a for a in args if a is not type(None))
        args = typing.get_args(tp)
    try:
        if tp is bool:
            if low in ("1", "true", "yes", "on"):
                return True
            if low in ("0", "false", "no", "off"):
                return False
            raise ValueError
        if tp is int:
            return int(float(text)) if float(text).is_integer() else int(text)
        if tp is float:
            return float(text)
        if typing.get_origin(tp) is tuple:
            elem = float if float in args else int
            return tuple(elem(p) for p in text.replace("x", ",").split(",") if p.strip())
        return text.strip()
    except ValueError:
        raise UserError(f"--set {key}={text}: expected {getattr(tp, '__name__', str(tp))}") from None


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
METHOD_OVERRIDES: dict[str, dict[str, str]] = {
    "reskill": {},
    "reskill-no-residual": {"residual": "false"},
    "reskill-no-prior": {"prior": "none"},
}


def get_reskill_config(name: str = "paper", task: str | None = None,
                       overrides: dict[str, str] | None = None) -> ReSkillConfig:
    """A named configuration (``paper`` or ``released``), with the task's gate where the released code had
    one, then ``key=value`` overrides (dotted for the levels: ``hl.clip_ratio=0.3``)."""
    if name not in CONFIGS:
        raise unknown_name("reskill config", name, CONFIGS)
    cfg = CONFIGS[name]
    if name == "released" and task in RELEASED_TASK_GATES:
        c, k = RELEASED_TASK_GATES[task]
        cfg = dataclasses.replace(cfg, gate_C=c, gate_k=k)
    cfg = cfg.with_overrides(overrides)
    if not cfg.residual:
        # Without a residual its settings change nothing; fixed values keep the ablation's config (and so its
        # trial hash) independent of them, so tuning the residual never invalidates no-residual results.
        cfg = dataclasses.replace(cfg, res=PPOConfig(), res_time_limit="finite",
                                  residual_z_clip=ReSkillConfig.residual_z_clip)
    return cfg


def gate_weight(env_steps: int, config: ReSkillConfig) -> float:
    """The residual's weight w after ``env_steps`` env steps (0 during the warm-up and without a residual)."""
    if not config.residual or env_steps < config.warmup_steps:
        return 0.0
    x = env_steps - config.warmup_steps
    e = -config.gate_k * (x - config.gate_C)
    return 0.0 if e > 700 else 1.0 / (1.0 + math.exp(e))


# -------------------------------------------------------------------------------------------------
# Helpers
# -------------------------------------------------------------------------------------------------
class RunningMeanStd:
    """Running mean and variance (Chan et al.'s parallel update), for states without a fitted normaliser."""

    def __init__(self, dim: int):
        self.mean = np.zeros(dim)
        self.var = np.ones(dim)
        self.count = 1e-4

    def update(self, x: np.ndarray) -> None:
        delta = x - self.mean
        tot = self.count + 1
        self.mean = self.mean + delta / tot
        self.var = (self.var * self.count + delta**2 * self.count / tot) / tot
        self.count = tot

    def normalize(self, x: np.ndarray) -> np.ndarray:
        return (x - self.mean) / np.sqrt(self.var + 1e-8)

    def state_dict(self) -> dict[str, Any]:
        return {"mean": torch.from_numpy(self.mean.copy()), "var": torch.from_numpy(self.var.copy()),
                "count": float(self.count)}

    def load_state_dict(self, s: dict[str, Any]) -> None:
        self.mean, self.var, self.count = s["mean"].numpy().copy(), s["var"].numpy().copy(), float(s["count"])


def _episode_end(terminated: bool, cut: bool, time_limit: str) -> tuple[bool, bool]:
    """(terminated, truncated) as a level's buffer records them: under ``finite`` a time-limit cut ends the
    return like a termination; under ``bootstrap`` it stays a truncation, bootstrapped from V(s')."""
    bootstrap = cut and time_limit == "bootstrap"
    return terminated or (cut and not bootstrap), bootstrap


def _episode_seed(seed: int, episode: int) -> int:
    """The reset seed of training episode ``episode``: a pure function, so resuming needs no env RNG state."""
    return int(np.random.SeedSequence([seed, episode, 0x5E5]).generate_state(1)[0])


def _obs_to_state(obs: dict) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(np.array(v, copy=True)) for k, v in obs.items()}


def _numpy_state_normalizer(model: torch.nn.Module) -> Callable[[np.ndarray], np.ndarray] | None:
    """A NumPy copy of ``model.normalize`` when it is the z-score of its ``state_mean``/``state_std`` buffers
    (checked against the model on random states), else None."""
    mean, std = getattr(model, "state_mean", None), getattr(model, "state_std", None)
    if not (isinstance(mean, torch.Tensor) and isinstance(std, torch.Tensor)):
        return None
    m, sd = mean.detach().numpy().astype(np.float32), std.detach().numpy().astype(np.float32)
    clip = float(getattr(getattr(model, "config", None), "state_clip", 0.0) or 0.0)

    def normalize(s: np.ndarray) -> np.ndarray:
        x = (s - m) / sd
        return np.clip(x, -clip, clip) if clip > 0 else x

    probe = np.random.default_rng(0).normal(size=(8, m.shape[0])).astype(np.float32) * 2 + m
    with torch.no_grad():
        ref = model.normalize(torch.from_numpy(probe)).numpy()
    return normalize if np.allclose(normalize(probe), ref, atol=1e-5) else None


def _numpy_decoder(model: torch.nn.Module, normalize) -> Callable[[np.ndarray, np.ndarray], np.ndarray] | None:
    """A NumPy copy of ``model.decode`` for the harness's skill model, tanh(decoder(z ++ normalize(s))) with an
    ``nn.Sequential`` decoder of Linear / BatchNorm1d (eval) / ReLU / LeakyReLU layers.

    Why: decode runs every env step at batch 1, where torch's per-op dispatch costs more than the arithmetic.
    The copy is checked against ``model.decode`` on random inputs; any other model (or a mismatch) gets None
    and the agent calls ``model.decode`` itself.
    """
    seq = getattr(model, "decoder", None)
    if normalize is None or not isinstance(seq, torch.nn.Sequential):
        return None
    ops: list[tuple] = []
    for layer in seq:
        if isinstance(layer, torch.nn.Linear):
            ops.append(("affine_mm", layer.weight.detach().numpy().T.copy(), layer.bias.detach().numpy().copy()))
        elif isinstance(layer, torch.nn.BatchNorm1d) and layer.running_mean is not None:
            scale = (layer.weight.detach() / torch.sqrt(layer.running_var + layer.eps)).numpy()
            shift = (layer.bias.detach() - layer.running_mean * torch.from_numpy(scale)).numpy()
            ops.append(("scale", scale.astype(np.float32), shift.astype(np.float32)))
        elif isinstance(layer, torch.nn.ReLU):
            ops.append(("leaky", 0.0))
        elif isinstance(layer, torch.nn.LeakyReLU) and 0.0 <= layer.negative_slope <= 1.0:
            ops.append(("leaky", float(layer.negative_slope)))
        else:
            return None

    index = getattr(model, "decoder_index", None)
    keep = None if index is None or len(index) == model.state_dim else index.numpy().copy()

    def decode(z: np.ndarray, s: np.ndarray) -> np.ndarray:
        s_n = normalize(s)
        x = np.concatenate([z, s_n if keep is None else s_n[..., keep]], axis=-1)
        for op in ops:
            if op[0] == "affine_mm":
                x = x @ op[1] + op[2]
            elif op[0] == "scale":
                x = x * op[1] + op[2]
            else:
                x = np.maximum(x, op[1] * x)  # ReLU (slope 0) and LeakyReLU (0 < slope < 1) alike
        return np.tanh(x).astype(np.float32)

    rng = np.random.default_rng(1)
    zs = rng.normal(size=(16, int(model.z_dim))).astype(np.float32)
    ss = (rng.normal(size=(16, int(model.state_dim))) * model.state_std.numpy() + model.state_mean.numpy())
    ss = ss.astype(np.float32)
    with torch.no_grad():
        ref = model.decode(torch.from_numpy(zs), torch.from_numpy(ss)).numpy()
    try:
        ok = ref.shape == (16, int(model.action_dim)) and np.allclose(decode(zs, ss), ref, atol=1e-5)
    except ValueError:  # shapes that do not chain: not the decode formula assumed here
        ok = False
    return decode if ok else None


# -------------------------------------------------------------------------------------------------
# The agent
# -------------------------------------------------------------------------------------------------
class ReSkillAgent:
    """ReSkill on one training env; implements :class:`reskill_bench.agents.base.Agent`."""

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
        self._np_normalize = _numpy_state_normalizer(skill_model) if self._norm_kind == "model" else None
        self._np_decode = _numpy_decoder(skill_model, _numpy_state_normalizer(skill_model))

        hl_seed, res_seed = (int(s) for s in np.random.SeedSequence([self.seed, 0xA6E47]).generate_state(2))
        self.hl = PPO(self.ds, self.dz, config.hl, seed=hl_seed % 2**31)
        self.res = PPO(self.ds + self.dz + self.da, self.da, config.res, seed=res_seed % 2**31)
        self.hl_buffer = RolloutBuffer(self.ds, self.dz, config.rollout_steps + 1)
        self.res_buffer = RolloutBuffer(self.ds + self.dz + self.da, self.da, config.rollout_steps + self.H)
        self._eval_generator = torch.Generator().manual_seed(self.seed + 7)

        # counters
        self.env_steps = 0
        self.episodes = 0
        self.updates = 0
        self._steps_since_update = 0
        # meaningful-skill bookkeeping over the first config.meaningful_steps env steps
        self._meaningful = 0
        self._skills_counted = 0
        # recent training episodes
        self._ep_returns: deque[float] = deque(maxlen=20)
        self._ep_success: deque[float] = deque(maxlen=20)
        self._last_stats: dict[str, float] = {}
        self._target_peak: dict[str, float] = {}
        self._sps = float("nan")
        # the open episode and skill
        self._start_episode()
        self._skill_t = 0  # steps of the open skill executed; 0 = a new skill starts at the next step
        # eval skill clock
        self._eval_t = 0
        self._eval_z: torch.Tensor | None = None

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
        self._obs = obs
        self._s = self.skill_state(obs)
        if self._norm_kind == "running":
            self._rms.update(self._s.astype(np.float64))
        self._s_in = self.normalize_state(self._s)

    def _start_episode(self) -> None:
        self._ep_seed = _episode_seed(self.seed, self.episodes)
        obs, _ = self.env.reset(seed=self._ep_seed)
        self._ep_actions: list[np.ndarray] = []
        self._ep_return = 0.0
        self._observe(obs)

    @torch.no_grad()
    def _decode(self, z: np.ndarray, s: np.ndarray) -> np.ndarray:
        if self._np_decode is not None:
            return self._np_decode(z, s)
        return self.skill_model.decode(torch.from_numpy(z).unsqueeze(0), torch.from_numpy(s).unsqueeze(0))[0].numpy()

    @torch.no_grad()
    def _to_z(self, g: np.ndarray, s0: np.ndarray) -> np.ndarray:
        if self.config.prior == "none":
            return g.astype(np.float32)
        z = self.skill_model.prior_to_z(torch.from_numpy(g).unsqueeze(0), torch.from_numpy(s0).unsqueeze(0))
        return z[0].numpy().astype(np.float32)

    def _residual_on(self) -> bool:
        return self.config.residual and self.env_steps >= self.config.warmup_steps

    # -- training ----------------------------------------------------------------------------------
    def learn(self, env_steps: int, callback: Callable[[int], bool] | None = None) -> None:
        if env_steps < 0:
            raise ValueError("env_steps must be >= 0")
        t0, done = time.perf_counter(), 0
        interval = self.config.callback_interval
        try:
            while done < env_steps:
                self._step()
                done += 1
                if callback is not None and self.env_steps % interval == 0 and not callback(self.env_steps):
                    break
        finally:
            elapsed = time.perf_counter() - t0
            if done and elapsed > 0:
                self._sps = done / elapsed

    def _begin_skill(self) -> None:
        g, v, logp = self.hl.act(self._s_in)
        self._g, self._g_v, self._g_logp = g.astype(np.float32), v, logp
        self._s0_in = self._s_in
        self._z = self._to_z(self._g, self._s)
        self._skill_reward = 0.0
        self._skill_start = self.env_steps
        self._track = self.env_steps < self.config.meaningful_steps
        if self._track:
            self._obj_start = self.env.unwrapped.object_position(self.config.object_name)
            self._obj_moved = 0.0

    def _step(self) -> None:
        cfg = self.config
        if self._skill_t == 0:
            self._begin_skill()
        z = self._z
        a_dec = self._decode(z, self._s)
        residual_on = self._residual_on()
        if residual_on:
            x = self.residual_input(self._s_in, z, a_dec)
            da, v_res, logp_res = self.res.act(x)
            w = gate_weight(self.env_steps, cfg)
            action = np.clip(a_dec + w * da, -1.0, 1.0).astype(np.float32)
        else:
            action = a_dec  # exactly the skill's action: no residual arithmetic at all

        obs, reward, terminated, truncated, info = self.env.step(action)
        reward = float(reward)
        self._ep_actions.append(action)
        self._ep_return += reward
        self.env_steps += 1
        self._steps_since_update += 1
        self._skill_t += 1
        self._skill_reward += reward
        z_prev = z
        self._observe(obs)
        if self._track:
            moved = float(np.linalg.norm(self.env.unwrapped.object_position(cfg.object_name) - self._obj_start))
            self._obj_moved = max(self._obj_moved, moved)

        cut = truncated and not terminated  # the time limit: bootstrap it, or end the finite-horizon return
        if residual_on:
            ends = _episode_end(terminated, cut, cfg.res_time_limit)
            boot = self.res.value(self._res_next_input(z_prev)) if ends[1] else 0.0
            self.res_buffer.add(x, da, logp_res, v_res, reward, *ends, boot)

        episode_end = terminated or truncated
        if not (episode_end or self._skill_t >= self.H):
            return
        # -- the skill ended
        ends = _episode_end(terminated, cut, cfg.hl_time_limit)
        boot = self.hl.value(self._s_in) if ends[1] else 0.0
        self.hl_buffer.add(self._s0_in, self._g, self._g_logp, self._g_v, self._skill_reward, *ends, boot)
        if self._track:
            self._skills_counted += 1
            self._meaningful += int(self._obj_moved > cfg.meaningful_threshold)
        self._skill_t = 0
        if episode_end:
            self._ep_returns.append(self._ep_return)
            self._ep_success.append(float(info.get("is_success", False)))
            self.episodes += 1
            self._start_episode()
        if self._steps_since_update >= cfg.rollout_steps:
            self._update(z_prev, episode_end)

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
    def reset_episode(self) -> None:
        self._eval_t = 0
        self._eval_z = None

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
        out = {
            "env_steps": float(self.env_steps),
            "episodes": float(self.episodes),
            "updates": float(self.updates),
            "gate_weight": gate_weight(self.env_steps, self.config),
            "steps_per_s": self._sps,
            "meaningful_skill_ratio": self.meaningful_skill_ratio(),
            "meaningful_skills_counted": float(self._skills_counted),
            "train_return_mean": float(np.mean(self._ep_returns)) if self._ep_returns else float("nan"),
            "train_success_rate": float(np.mean(self._ep_success)) if self._ep_success else float("nan"),
        }
        out.update(self._last_stats)
        return out

    # -- checkpointing ---------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        skill_open = self._skill_t > 0
        skill: dict[str, Any] = {"t": self._skill_t}
        if skill_open:
            skill.update({
                "g": torch.from_numpy(self._g.copy()), "g_v": self._g_v, "g_logp": self._g_logp,
                "s0_in": torch.from_numpy(self._s0_in.copy()), "z": torch.from_numpy(self._z.copy()),
                "reward": self._skill_reward, "start": self._skill_start, "track": self._track,
            })
            if self._track:
                skill.update({"obj_start": torch.from_numpy(self._obj_start.copy()), "obj_moved": self._obj_moved})
        acts = np.stack(self._ep_actions) if self._ep_actions else np.zeros((0, self.da), np.float32)
        return {
            "format": STATE_FORMAT, "version": STATE_VERSION,
            "config": self.config.to_dict(), "seed": self.seed,
            "hl": self.hl.state_dict(), "res": self.res.state_dict(),
            "hl_buffer": self.hl_buffer.state_dict(), "res_buffer": self.res_buffer.state_dict(),
            "rms": self._rms.state_dict(),
            "counters": {"env_steps": self.env_steps, "episodes": self.episodes, "updates": self.updates,
                         "steps_since_update": self._steps_since_update, "meaningful": self._meaningful,
                         "skills_counted": self._skills_counted},
            "recent": {"returns": list(self._ep_returns), "success": list(self._ep_success)},
            "last_stats": dict(self._last_stats),
            "episode": {"seed": self._ep_seed, "actions": torch.from_numpy(acts), "return": self._ep_return,
                        "obs": _obs_to_state(self._obs)},
            "skill": skill,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("format") != STATE_FORMAT or state.get("version") != STATE_VERSION:
            raise ValueError(f"not a ReSkill agent state (format {state.get('format')!r}, "
                             f"version {state.get('version')!r})")
        if state["config"] != self.config.to_dict():
            diff = sorted(k for k in state["config"] if state["config"][k] != self.config.to_dict().get(k))
            raise ValueError(f"the saved agent was trained with a different config (fields: {', '.join(diff)})")
        if int(state["seed"]) != self.seed:
            raise ValueError(f"the saved agent has seed {state['seed']}, this one {self.seed}")
        self.hl.load_state_dict(state["hl"])
        self.res.load_state_dict(state["res"])
        self.hl_buffer.load_state_dict(state["hl_buffer"])
        self.res_buffer.load_state_dict(state["res_buffer"])
        self._rms.load_state_dict(state["rms"])
        c = state["counters"]
        self.env_steps, self.episodes, self.updates = int(c["env_steps"]), int(c["episodes"]), int(c["updates"])
        self._steps_since_update = int(c["steps_since_update"])
        self._meaningful, self._skills_counted = int(c["meaningful"]), int(c["skills_counted"])
        self._ep_returns = deque((float(x) for x in state["recent"]["returns"]), maxlen=20)
        self._ep_success = deque((float(x) for x in state["recent"]["success"]), maxlen=20)
        self._last_stats = {k: float(v) for k, v in state["last_stats"].items()}
        self._target_peak = {k: v for k, v in self._last_stats.items() if k.endswith("/return_target_peak")}
        self._restore_episode(state["episode"])
        sk = state["skill"]
        self._skill_t = int(sk["t"])
        if self._skill_t > 0:
            self._g, self._g_v, self._g_logp = sk["g"].numpy().copy(), float(sk["g_v"]), float(sk["g_logp"])
            self._s0_in, self._z = sk["s0_in"].numpy().copy(), sk["z"].numpy().copy()
            self._skill_reward, self._skill_start = float(sk["reward"]), int(sk["start"])
            self._track = bool(sk["track"])
            if self._track:
                self._obj_start, self._obj_moved = sk["obj_start"].numpy().copy(), float(sk["obj_moved"])

    def _restore_episode(self, ep: dict[str, Any]) -> None:
        """Bring the training env to the saved mid-episode state: reset with the episode's seed and replay
        its executed actions, then check the observation is the saved one."""
        self._ep_seed = int(ep["seed"])
        obs, _ = self.env.reset(seed=self._ep_seed)
        actions = ep["actions"].numpy()
        for a in actions:
            obs, _, terminated, truncated, _ = self.env.step(a.copy())
            if terminated or truncated:
                raise ValueError("replaying the saved episode ended it early: the saved state does not fit this env")
        saved = {k: v.numpy() for k, v in ep["obs"].items()}
        if set(saved) != set(obs) or any(not np.array_equal(saved[k], np.asarray(obs[k])) for k in saved):
            raise ValueError("replaying the saved episode did not reproduce the saved observation: the training "
                             "env is not deterministic (or differs from the one the state was saved with)")
        self._ep_actions = [a.copy() for a in actions]
        self._ep_return = float(ep["return"])
        # The running normaliser already holds these states: restore the views without updating it again.
        self._obs = obs
        self._s = self.skill_state(obs)
        self._s_in = self.normalize_state(self._s)


def make_reskill_agent(env_fn: Callable[[], Any], skill_model: torch.nn.Module, config: ReSkillConfig,
                       seed: int) -> ReSkillAgent:
    """Build a ReSkill agent training on ``env_fn()`` with a frozen ``skill_model``."""
    return ReSkillAgent(env_fn, skill_model, config, seed)
