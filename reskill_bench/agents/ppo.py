"""Proximal Policy Optimisation in one readable file (CleanRL-style), used by both levels of ReSkill.

What is here:

- :class:`PPOConfig`: every hyperparameter of one PPO learner (one per level in ReSkill).
- :class:`ActorCritic`: a Gaussian policy MLP with a state-independent, bounded log-std, and a separate value
  MLP (separate nets so the two levels' pi/vf learning rates can differ, as in the released ReSkill code).
- :class:`RolloutBuffer`: on-policy transitions with GAE(lambda). It tells termination from truncation: a
  truncated transition (time limit) bootstraps from the value of the state it was cut at, a terminated one
  does not.
- :class:`PPO`: acting (sampling from its own ``torch.Generator``, so training is reproducible and resumable
  without touching torch's global RNG) and :meth:`PPO.update`, the clipped-surrogate update with value loss,
  entropy bonus, minibatches, gradient clipping and an early stop of the policy on a target KL.

The learner is agnostic of what a "transition" is: ReSkill's high level stores one transition per skill
(the skill's summed reward, its own gamma), the residual one per env step.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from reskill_bench.agents.nets import ACTIVATIONS, mlp

_NP_ACTIVATIONS = {
    "relu": lambda x: np.maximum(x, 0.0),
    "tanh": np.tanh,
    "leaky_relu": lambda x: np.where(x > 0, x, 0.01 * x),  # torch's default negative slope
}
_HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)


@dataclass(frozen=True)
class PPOConfig:
    """Hyperparameters of one PPO learner."""

    gamma: float = 0.99  # discount per stored transition (per skill for ReSkill's high level)
    gae_lambda: float = 0.95
    clip_ratio: float = 0.2
    pi_lr: float = 3e-4
    vf_lr: float = 3e-4
    epochs: int = 10  # passes over the rollout per update
    minibatch_size: int | None = 64  # None: full-batch steps (Spinning Up style)
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float | None = 0.5  # over both nets' gradients together; None: no clipping
    #: stop the *policy* updates of this round once the minibatch approx-KL exceeds 1.5 x target_kl (the
    #: value net keeps fitting for all epochs, as Spinning Up does); None: never stop early.
    target_kl: float | None = 0.015
    hidden_sizes: tuple[int, ...] = (256, 256)
    activation: str = "relu"
    log_std_init: float = 0.0
    log_std_bounds: tuple[float, float] = (-5.0, 2.0)  # clamp of the learnt log-std
    normalize_advantages: bool = True

    def __post_init__(self) -> None:
        problems = []
        if not 0.0 <= self.gamma <= 1.0:
            problems.append("gamma must lie in [0, 1]")
        if not 0.0 <= self.gae_lambda <= 1.0:
            problems.append("gae_lambda must lie in [0, 1]")
        if self.clip_ratio <= 0:
            problems.append("clip_ratio must be > 0")
        if self.pi_lr <= 0 or self.vf_lr <= 0:
            problems.append("pi_lr and vf_lr must be > 0")
        if self.epochs < 1:
            problems.append("epochs must be >= 1")
        if self.minibatch_size is not None and self.minibatch_size < 1:
            problems.append("minibatch_size must be >= 1 (or None for full batch)")
        if self.activation not in ACTIVATIONS:
            problems.append(f"activation must be one of {sorted(ACTIVATIONS)}")
        lo, hi = self.log_std_bounds
        if lo > hi:
            problems.append("log_std_bounds must be (low, high) with low <= high")
        if not self.hidden_sizes or any(h < 1 for h in self.hidden_sizes):
            problems.append("hidden_sizes must be a non-empty list of sizes >= 1")
        if problems:
            # ValueError here; the config layer above turns bad user input into a UserError.
            raise ValueError("PPO config: " + "; ".join(problems))

    def to_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}


class ActorCritic(nn.Module):
    """Gaussian policy N(mu(s), diag(exp(log_std))^2) and value V(s), as two separate MLPs."""

    def __init__(self, obs_dim: int, act_dim: int, config: PPOConfig):
        super().__init__()
        hidden = list(config.hidden_sizes)
        # Orthogonal init, zero biases (the CleanRL recipe). A small last-layer gain starts the policy mean near
        # 0, so early actions are the noise around 0.
        self.pi_mean = mlp([obs_dim, *hidden, act_dim], config.activation, out_gain=0.01)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(config.log_std_init)))
        self.vf = mlp([obs_dim, *hidden, 1], config.activation, out_gain=1.0)
        self.log_std_bounds = tuple(float(b) for b in config.log_std_bounds)

    def dist_params(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean = self.pi_mean(obs)
        log_std = self.log_std.clamp(*self.log_std_bounds).expand_as(mean)
        return mean, log_std

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.vf(obs).squeeze(-1)

    def actor_parameters(self) -> list[nn.Parameter]:
        return [*self.pi_mean.parameters(), self.log_std]

    def critic_parameters(self) -> list[nn.Parameter]:
        return list(self.vf.parameters())


def gaussian_log_prob(x: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log N(x; mean, exp(log_std)^2), summed over the last axis."""
    return (-0.5 * ((x - mean) / log_std.exp()) ** 2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)


def gaussian_entropy(log_std: torch.Tensor) -> torch.Tensor:
    return (log_std + 0.5 * (1.0 + math.log(2 * math.pi))).sum(-1)


class RolloutBuffer:
    """A fixed-capacity on-policy buffer with GAE(lambda) that handles truncation.

    Each transition stores ``done`` (the episode ended after it, terminated or truncated) and
    ``bootstrap_value``: V(s_final) when the episode was truncated (time limit), 0 when it terminated. So the
    one-step target of a last transition is r + gamma * bootstrap_value, and the advantage recursion is cut
    there. The transition after the buffer's last one is bootstrapped with ``last_value`` at update time.
    """

    def __init__(self, obs_dim: int, act_dim: int, capacity: int):
        self.obs_dim, self.act_dim, self.capacity = obs_dim, act_dim, capacity
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.actions = np.zeros((capacity, act_dim), dtype=np.float32)
        self.logp = np.zeros(capacity, dtype=np.float32)
        self.values = np.zeros(capacity, dtype=np.float32)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.dones = np.zeros(capacity, dtype=np.float32)
        self.bootstrap = np.zeros(capacity, dtype=np.float32)
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs, action, logp: float, value: float, reward: float, terminated: bool, truncated: bool,
            bootstrap_value: float = 0.0) -> None:
        """Store one transition. Pass ``bootstrap_value`` = V(final state) when ``truncated`` (ignored if
        ``terminated``: a true terminal state has no future)."""
        if self.size >= self.capacity:
            raise RuntimeError(f"rollout buffer full ({self.capacity} transitions): update before adding more")
        i = self.size
        self.obs[i] = obs
        self.actions[i] = action
        self.logp[i] = logp
        self.values[i] = value
        self.rewards[i] = reward
        self.dones[i] = float(terminated or truncated)
        self.bootstrap[i] = 0.0 if terminated else (float(bootstrap_value) if truncated else 0.0)
        self.size += 1

    def reset(self) -> None:
        self.size = 0

    def compute_gae(self, last_value: float, gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
        """Advantages and returns (advantages + values) of the stored transitions."""
        n = self.size
        adv = np.zeros(n, dtype=np.float32)
        last_gae = 0.0
        for t in reversed(range(n)):
            if self.dones[t]:
                next_value, carry = self.bootstrap[t], 0.0  # episode ended: no advantage flows across
            else:
                next_value = self.values[t + 1] if t + 1 < n else last_value
                carry = 1.0
            delta = self.rewards[t] + gamma * next_value - self.values[t]
            last_gae = delta + gamma * lam * carry * last_gae
            adv[t] = last_gae
        return adv, adv + self.values[:n]

    # -- resumable partial rollouts ----------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        n = self.size
        return {"size": n, **{k: torch.from_numpy(getattr(self, k)[:n].copy())
                              for k in ("obs", "actions", "logp", "values", "rewards", "dones", "bootstrap")}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        n = int(state["size"])
        if n > self.capacity:
            raise ValueError(f"saved rollout holds {n} transitions, more than this buffer's {self.capacity}")
        for k in ("obs", "actions", "logp", "values", "rewards", "dones", "bootstrap"):
            arr = state[k].numpy()
            if arr.shape[1:] != getattr(self, k).shape[1:]:
                raise ValueError(f"saved rollout field {k} has shape {tuple(arr.shape)}, expected "
                                 f"(n, {', '.join(map(str, getattr(self, k).shape[1:]))})")
            getattr(self, k)[:n] = arr
        self.size = n


class PPO:
    """One PPO learner: a Gaussian actor-critic, its optimiser, and its own random stream."""

    def __init__(self, obs_dim: int, act_dim: int, config: PPOConfig, seed: int):
        self.config, self.obs_dim, self.act_dim = config, obs_dim, act_dim
        # Initialise under a forked global RNG: the nets depend on ``seed`` only, and callers' RNG is untouched.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.ac = ActorCritic(obs_dim, act_dim, config)
        groups = [{"params": self.ac.actor_parameters(), "lr": config.pi_lr},
                  {"params": self.ac.critic_parameters(), "lr": config.vf_lr}]
        try:  # fused: one kernel for all parameters, far less per-step overhead on CPU (torch >= 2.4)
            self.optimizer = torch.optim.Adam(groups, eps=1e-5, fused=True)
        except (RuntimeError, TypeError, ValueError):
            self.optimizer = torch.optim.Adam(groups, eps=1e-5, foreach=True)
        self.generator = torch.Generator().manual_seed(seed + 1)
        self.n_updates = 0
        self.sync_inference()

    # -- acting ---------------------------------------------------------------------------------------
    # Acting runs one observation at a time, every env step. Torch's per-op dispatch costs more than the
    # arithmetic at batch 1, so acting uses a NumPy copy of the weights, refreshed after every update and
    # load (:meth:`sync_inference`). Noise still comes from ``self.generator``, so runs stay reproducible.
    def sync_inference(self) -> None:
        """Refresh the NumPy copy of the weights used by :meth:`act` and :meth:`value` (call after editing
        ``self.ac`` by hand; :meth:`update` and :meth:`load_state_dict` do it themselves)."""
        def layers(seq):
            return [(m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy())
                    for m in seq if isinstance(m, nn.Linear)]
        self._pi_layers = layers(self.ac.pi_mean)
        self._vf_layers = layers(self.ac.vf)
        self._log_std = self.ac.log_std.detach().clamp(*self.ac.log_std_bounds).numpy().copy()
        self._std = np.exp(self._log_std)
        self._logp_const = float(self._log_std.sum()) + self.act_dim * _HALF_LOG_2PI

    def _forward_np(self, layers, x: np.ndarray) -> np.ndarray:
        act = _NP_ACTIVATIONS[self.config.activation]
        for i, (w, b) in enumerate(layers):
            x = x @ w + b
            if i < len(layers) - 1:
                x = act(x)
        return x

    def act(self, obs: np.ndarray, deterministic: bool = False,
            generator: torch.Generator | None = None) -> tuple[np.ndarray, float, float]:
        """(action, value, log-prob) for one observation. Deterministic: the mean."""
        o = np.asarray(obs, dtype=np.float32)
        mean = self._forward_np(self._pi_layers, o)
        if deterministic:
            a, noise = mean, np.zeros_like(mean)
        else:
            noise = torch.randn(mean.shape, generator=generator or self.generator).numpy()
            a = (mean + self._std * noise).astype(np.float32)
        # log N(a; mean, std) with a = mean + std * noise
        logp = -0.5 * float(noise @ noise) - self._logp_const
        v = float(self._forward_np(self._vf_layers, o)[0])
        return a, v, logp

    def value(self, obs: np.ndarray) -> float:
        return float(self._forward_np(self._vf_layers, np.asarray(obs, dtype=np.float32))[0])

    # -- learning -------------------------------------------------------------------------------------
    def update(self, buffer: RolloutBuffer, last_value: float = 0.0) -> dict[str, float]:
        """One PPO update on the buffer's transitions (then the caller resets the buffer).

        ``last_value`` bootstraps the transition after the buffer's last one when that one did not end an
        episode. Returns the round's statistics.
        """
        cfg = self.config
        n = len(buffer)
        if n == 0:
            return {}
        adv_np, ret_np = buffer.compute_gae(last_value, cfg.gamma, cfg.gae_lambda)
        values = torch.from_numpy(buffer.values[:n])
        ret = torch.from_numpy(ret_np)
        # One table, one gather per minibatch: at these sizes each torch op's overhead rivals its arithmetic.
        do, da = self.obs_dim, self.act_dim
        table = torch.cat([torch.from_numpy(buffer.obs[:n]), torch.from_numpy(buffer.actions[:n]),
                           torch.from_numpy(buffer.logp[:n, None]), torch.from_numpy(adv_np[:, None]),
                           ret[:, None]], dim=1)
        lo, hi = self.ac.log_std_bounds
        logp_const = da * _HALF_LOG_2PI

        mb = n if cfg.minibatch_size is None else min(cfg.minibatch_size, n)
        pi_active = True
        pi_stats: list[torch.Tensor] = []  # per minibatch: (pi_loss, approx_kl, clip_frac)
        vf_stats: list[torch.Tensor] = []
        pi_epochs = 0
        for _epoch in range(cfg.epochs):
            perm = torch.randperm(n, generator=self.generator)
            for start in range(0, n, mb):
                batch = table[perm[start:start + mb]]
                obs, act = batch[:, :do], batch[:, do:do + da]
                old_logp, adv, ret_b = batch[:, do + da], batch[:, do + da + 1], batch[:, do + da + 2]
                vf_loss = 0.5 * (self.ac.value(obs) - ret_b).pow(2).mean()
                loss = cfg.vf_coef * vf_loss
                if pi_active:
                    mean = self.ac.pi_mean(obs)
                    log_std = self.ac.log_std.clamp(lo, hi)  # state-independent: one vector for the batch
                    logp = -0.5 * ((act - mean) * torch.exp(-log_std)).pow(2).sum(-1) - (log_std.sum() + logp_const)
                    log_ratio = logp - old_logp
                    ratio = log_ratio.exp()
                    if cfg.normalize_advantages and len(adv) > 1:
                        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                    pi_loss = -torch.min(ratio * adv, ratio.clamp(1 - cfg.clip_ratio, 1 + cfg.clip_ratio) * adv).mean()
                    loss = loss + pi_loss
                    if cfg.ent_coef:
                        loss = loss - cfg.ent_coef * gaussian_entropy(log_std)
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if cfg.max_grad_norm is not None:
                    nn.utils.clip_grad_norm_(self.ac.parameters(), cfg.max_grad_norm)  # jointly, as SB3 does
                self.optimizer.step()

                vf_stats.append(vf_loss.detach())
                if pi_active:
                    with torch.no_grad():
                        # The low-variance KL estimator (ratio - 1) - log ratio (CleanRL, SB3).
                        approx_kl = ((ratio - 1) - log_ratio).mean()
                        clip_frac = ((ratio - 1).abs() > cfg.clip_ratio).float().mean()
                        pi_stats.append(torch.stack([pi_loss.detach(), approx_kl, clip_frac]))
                    if cfg.target_kl is not None and approx_kl.item() > 1.5 * cfg.target_kl:
                        pi_active = False  # the policy moved far enough this round; the value net keeps fitting
            if pi_active:
                pi_epochs += 1
        pi_mean_stats = torch.stack(pi_stats).mean(0).tolist() if pi_stats else [float("nan")] * 3
        with torch.no_grad():
            entropy = float(gaussian_entropy(self.ac.log_std.clamp(lo, hi)))
        stats = {"pi_loss": pi_mean_stats[0], "approx_kl": pi_mean_stats[1], "clip_frac": pi_mean_stats[2],
                 "vf_loss": float(torch.stack(vf_stats).mean()), "entropy": entropy}
        self.n_updates += 1
        self.sync_inference()
        var_ret = float(ret.var()) if n > 1 else 0.0
        explained = float("nan") if var_ret == 0 else 1.0 - float((ret - values).var()) / var_ret
        out = dict(stats)
        out.update({
            "pi_epochs": float(pi_epochs),
            "early_stop": float(not pi_active),
            "explained_variance": explained,
            "std_mean": self.ac.log_std.detach().clamp(*self.ac.log_std_bounds).exp().mean().item(),
            "transitions": float(n),
            "return_target_mean": float(ret.mean()),
            # the extremes of the value targets: a target beyond the largest achievable return means the
            # critic (through its bootstraps) has diverged; the runner warns about it
            "return_target_max": float(ret.max()),
            "return_target_min": float(ret.min()),
        })
        return out

    # -- checkpointing --------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            "ac": self.ac.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "generator": self.generator.get_state(),
            "n_updates": self.n_updates,
            "dims": [self.obs_dim, self.act_dim],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        dims = [int(d) for d in state["dims"]]
        if dims != [self.obs_dim, self.act_dim]:
            raise ValueError(f"saved PPO learner has (obs, act) dims {dims}, this one {[self.obs_dim, self.act_dim]}")
        self.ac.load_state_dict(state["ac"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])
        self.n_updates = int(state["n_updates"])
        self.sync_inference()
