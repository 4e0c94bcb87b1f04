"""SPiRL (Pertsch et al., CoRL 2020), closed-loop variant, as a method of the harness (docs/methods.md).

Offline: the skill VAE and its Gaussian state-conditioned prior (:mod:`reskill_bench.baselines.spirl_model`,
artifact kind ``spirl-model``), trained from the same demonstration dataset ReSkill uses.

Online, SAC in z space, one decision per H env steps (:class:`SpirlAgent`):

- the policy pi(z | s) is a diagonal Gaussian with the prior's architecture, initialised by copying the
  prior's weights (so KL(pi || p) = 0 at the start);
- the transition is (s_0, z, sum of the H step rewards, s_H, terminated); a time-limit cut bootstraps;
- critic target y = R + gamma (1 - d) (min_i Q'_i(s', z') - alpha KL(pi(.|s') || p(.|s'))), z' ~ pi(.|s');
- policy loss alpha KL(pi || p) - min_i Q_i(s, z~pi) (the analytic KL of two diagonal Gaussians);
- alpha = exp(log_alpha) tuned by dual descent towards the target divergence delta:
  loss_alpha = alpha (delta - KL).detach(), so alpha rises while KL > delta and falls while KL < delta;
- the first ``warmup_transitions`` skills are drawn from the prior (no updates yet); afterwards
  ``updates_per_transition`` SAC updates follow every skill transition.

Resume (:class:`~reskill_bench.agents.skill_agent.SkillAgent`): every random draw comes from the agent's
``torch.Generator``; training episodes reset with seeds derived from (seed, episode index), and a checkpoint
holds the nets, optimisers, alpha, the replay buffer, the generator states, the open skill and the current
episode's executed actions (replayed and checked on load). So ``learn(a); save; load; learn(b)`` equals
``learn(a + b)``.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn
from torch.nn import functional as F

from reskill_bench.agents.nets import frozen, mlp
from reskill_bench.agents.replay import ReplayBuffer
from reskill_bench.agents.skill_agent import SkillAgent
from reskill_bench.baselines.spirl_model import (
    MODEL_KIND, RECIPE_VERSION, SpirlModel, SpirlSkillConfig, build_spirl_model, gaussian_kl, load_spirl_model,
)
from reskill_bench.errors import UserError
from reskill_bench.methods import ArtifactSettings, ArtifactSpec, Method


# -------------------------------------------------------------------------------------------------
# Configuration
# -------------------------------------------------------------------------------------------------
@dataclass
class SpirlConfig:
    """SPiRL's settings (``--set key=value``): the skill model's (``skill_*``, ``z_dim``, ``beta``, ...)
    and the downstream SAC's. Defaults follow docs/methods.md; d_z = 4 as the harness's ReSkill, for fairness."""

    # -- skill model (offline artifact)
    horizon: int = 10
    z_dim: int = 4
    beta: float = 5e-4
    prior_layers: int = 6
    prior_hidden: int = 128
    skill_lr: float = 1e-3
    skill_batch_size: int = 128
    skill_epochs: int = 200
    # -- downstream SAC in z space
    target_divergence: float = 5.0  # delta: alpha is tuned so that KL(pi || p) approaches it
    alpha_init: float = 0.1
    alpha_lr: float = 3e-4
    lr: float = 3e-4
    batch_size: int = 256
    gamma: float = 0.99  # per skill decision
    tau: float = 5e-3
    critic_hidden: list[int] = field(default_factory=lambda: [256, 256])
    buffer_size: int = 1_000_000  # skill transitions
    warmup_transitions: int = 5_000  # skill transitions drawn from the prior before the first update
    updates_per_transition: int = 1
    callback_interval: int = 1_000  # env steps between learn() callbacks

    def __post_init__(self) -> None:
        problems = []
        for f in ("horizon", "prior_layers", "prior_hidden", "skill_batch_size", "skill_epochs", "batch_size",
                  "buffer_size", "updates_per_transition", "callback_interval"):
            if getattr(self, f) < 1:
                problems.append(f"{f} must be >= 1")
        if self.z_dim < 1:
            problems.append("z_dim must be >= 1")
        if self.warmup_transitions < 0:
            problems.append("warmup_transitions must be >= 0")
        for f in ("target_divergence", "alpha_init", "alpha_lr", "lr", "skill_lr"):
            if getattr(self, f) <= 0:
                problems.append(f"{f} must be > 0")
        if self.beta < 0:
            problems.append("beta must be >= 0")
        if not 0.0 < self.gamma <= 1.0 or not 0.0 < self.tau <= 1.0:
            problems.append("gamma and tau must lie in (0, 1]")
        if any(h < 1 for h in self.critic_hidden):
            problems.append("critic_hidden sizes must be >= 1")
        if problems:
            raise UserError("method spirl: " + "; ".join(problems))

    def skill_config(self, epochs: int | None = None) -> SpirlSkillConfig:
        return SpirlSkillConfig(horizon=self.horizon, z_dim=self.z_dim, prior_layers=self.prior_layers,
                                prior_hidden=self.prior_hidden, beta=self.beta, batch_size=self.skill_batch_size,
                                lr=self.skill_lr, epochs=self.skill_epochs if epochs is None else int(epochs))


# -------------------------------------------------------------------------------------------------
# The agent: SAC in z space with a KL to the prior
# -------------------------------------------------------------------------------------------------
class SpirlAgent(SkillAgent):
    """SPiRL's downstream learner on one training env; implements :class:`reskill_bench.agents.base.Agent`."""

    AGENT_NAME = "SPiRL agent"
    STATE_FORMAT = "reskill-bench/spirl-agent"
    STATE_VERSION = 2
    EPISODE_SALT = 0x5B12
    COUNTERS = ("env_steps", "episodes", "transitions", "updates")

    def __init__(self, env_fn: Callable[[], Any], model: SpirlModel, config: SpirlConfig, seed: int):
        self.config, self.seed = config, int(seed)
        self.env = env_fn()
        self.model = frozen(model)
        self.H, self.ds, self.dz, self.da = model.horizon, model.state_dim, model.z_dim, model.action_dim
        if self.env.action_space.shape != (self.da,):
            raise ValueError(f"the skill model decodes {self.da}-d actions, "
                             f"the env takes {self.env.action_space.shape}")
        torch.manual_seed(seed)  # network initialisation
        self.gen = torch.Generator().manual_seed(int(np.random.SeedSequence([seed, 0x5B1]).generate_state(1)[0]))
        self._eval_gen = torch.Generator().manual_seed(seed + 7)
        # the policy starts as a copy of the prior: same architecture, same weights
        self.policy = copy.deepcopy(model.prior)
        for p in self.policy.parameters():
            p.requires_grad_(True)
        sizes = [self.ds + self.dz, *config.critic_hidden, 1]
        self.q1, self.q2 = mlp(sizes), mlp(sizes)
        self.q1_target, self.q2_target = copy.deepcopy(self.q1), copy.deepcopy(self.q2)
        for p in (*self.q1_target.parameters(), *self.q2_target.parameters()):
            p.requires_grad_(False)
        self.log_alpha = torch.tensor(math.log(config.alpha_init), requires_grad=True)
        self.pi_opt = torch.optim.Adam(self.policy.parameters(), lr=config.lr)
        self.q_opt = torch.optim.Adam([*self.q1.parameters(), *self.q2.parameters()], lr=config.lr)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=config.alpha_lr)
        # skill transitions (s_0, z, R, s_H, terminated), states normalised
        self.buffer = ReplayBuffer(config.buffer_size, {"s": (self.ds,), "z": (self.dz,), "r": (), "s2": (self.ds,),
                                                        "d": ()})
        self.transitions = self.updates = 0
        self._stats: dict[str, float] = {}
        self._init_episodes()

    # -- helpers ---------------------------------------------------------------------------------------
    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    @torch.no_grad()
    def state_input(self, obs: dict) -> np.ndarray:
        """The normalised skill state every net sees (the prior's normalisation, fitted on the demonstrations)."""
        s = torch.as_tensor(np.asarray(self.env.unwrapped.skill_state(obs), np.float32))
        return self.model.normalize(s).numpy()

    def _observe(self, obs: dict) -> None:
        self._s_in = self.state_input(obs)

    @staticmethod
    def _q(net: nn.Module, s: Tensor, z: Tensor) -> Tensor:
        return net(torch.cat([s, z], dim=-1)).squeeze(-1)

    @torch.no_grad()
    def _choose_z(self, s_in: np.ndarray, from_prior: bool, deterministic: bool = False,
                  generator: torch.Generator | None = None) -> np.ndarray:
        mu, log_std = (self.model.prior if from_prior else self.policy)(torch.from_numpy(s_in).unsqueeze(0))
        if deterministic:
            return mu[0].numpy()
        eps = torch.randn(mu.shape, generator=generator or self.gen)
        return (mu + log_std.exp() * eps)[0].numpy()

    # -- training ----------------------------------------------------------------------------------------
    def _step(self) -> None:
        sk = self.skill
        if sk.t == 0:  # a new skill: from the prior during warm-up, else from the policy
            sk.s0_in = self._s_in
            sk.z = self._choose_z(self._s_in, from_prior=self.transitions < self.config.warmup_transitions)
            sk.reward = 0.0
        with torch.no_grad():
            action = self.model.decode_normalized(torch.from_numpy(sk.z).unsqueeze(0),
                                                  torch.from_numpy(self._s_in).unsqueeze(0))[0].numpy()
        obs, reward, terminated, truncated, info = self._env_step(action)
        sk.t += 1
        sk.reward += reward
        self._observe(obs)
        episode_end = terminated or truncated
        if not (episode_end or sk.t >= self.H):
            return
        # the skill ended: one transition; a time-limit cut is not terminal (its future is bootstrapped)
        self.buffer.add({"s": sk.s0_in, "z": sk.z, "r": sk.reward, "s2": self._s_in, "d": float(terminated)})
        self.transitions += 1
        self.skill = self.SKILL_CLASS()
        if episode_end:
            self._end_episode(info)
        if self.transitions >= self.config.warmup_transitions:
            for _ in range(self.config.updates_per_transition):
                self.update()

    def update(self) -> dict[str, float]:
        """One SAC update from the replay buffer (critics, policy, alpha, target nets)."""
        cfg = self.config
        b = self.buffer.sample(cfg.batch_size, self.gen)
        s, z, r, s2, d = b["s"], b["z"], b["r"], b["s2"], b["d"]
        alpha = self.log_alpha.exp().detach()
        # -- critics: soft target with the KL to the prior in place of the entropy
        with torch.no_grad():
            mu2, ls2 = self.policy(s2)
            z2 = mu2 + ls2.exp() * torch.randn(mu2.shape, generator=self.gen)
            kl2 = gaussian_kl(mu2, ls2, *self.model.prior(s2))
            q_next = torch.min(self._q(self.q1_target, s2, z2), self._q(self.q2_target, s2, z2))
            y = r + cfg.gamma * (1.0 - d) * (q_next - alpha * kl2)
        q1, q2 = self._q(self.q1, s, z), self._q(self.q2, s, z)
        q_loss = F.mse_loss(q1, y) + F.mse_loss(q2, y)
        self.q_opt.zero_grad(set_to_none=True)
        q_loss.backward()
        self.q_opt.step()
        # -- policy: maximise Q while staying near the prior
        mu, ls = self.policy(s)
        zs = mu + ls.exp() * torch.randn(mu.shape, generator=self.gen)
        kl = gaussian_kl(mu, ls, *self.model.prior(s))
        q_pi = torch.min(self._q(self.q1, s, zs), self._q(self.q2, s, zs))
        pi_loss = (alpha * kl - q_pi).mean()
        self.pi_opt.zero_grad(set_to_none=True)
        pi_loss.backward()
        self.pi_opt.step()
        # -- alpha: dual descent towards the target divergence (rises while KL > delta)
        alpha_loss = (self.log_alpha.exp() * (cfg.target_divergence - kl.detach())).mean()
        self.alpha_opt.zero_grad(set_to_none=True)
        alpha_loss.backward()
        self.alpha_opt.step()
        # -- targets
        with torch.no_grad():
            for net, target in ((self.q1, self.q1_target), (self.q2, self.q2_target)):
                for p, tp in zip(net.parameters(), target.parameters()):
                    tp.mul_(1.0 - cfg.tau).add_(p, alpha=cfg.tau)
        self.updates += 1
        self._stats = {"q_loss": float(q_loss.detach()), "pi_loss": float(pi_loss.detach()),
                       "kl_to_prior": float(kl.detach().mean()), "alpha": self.alpha,
                       "q_mean": float(q1.detach().mean())}
        return dict(self._stats)

    # -- evaluation ----------------------------------------------------------------------------------------
    @torch.no_grad()
    def act(self, obs: dict, deterministic: bool = True) -> np.ndarray:
        """One action on an evaluation env, with its own skill clock and RNG (the policy's mean z if deterministic)."""
        s_in = self.state_input(obs)
        if self._eval_z is None or self._eval_t % self.H == 0:
            self._eval_z = self._choose_z(s_in, from_prior=False, deterministic=deterministic,
                                          generator=self._eval_gen)
        self._eval_t += 1
        return self.model.decode_normalized(torch.from_numpy(self._eval_z).unsqueeze(0),
                                            torch.from_numpy(s_in).unsqueeze(0))[0].numpy()

    def metrics(self) -> dict[str, float]:
        recent = self.recent_metrics()
        return {"env_steps": recent["env_steps"], "episodes": recent["episodes"],
                "skill_transitions": float(self.transitions), "updates": float(self.updates), "alpha": self.alpha,
                "steps_per_s": recent["steps_per_s"], "train_return_mean": recent["train_return_mean"],
                "train_success_rate": recent["train_success_rate"], **self._stats}

    # -- checkpoints -----------------------------------------------------------------------------------------
    def _nets(self) -> dict[str, Any]:
        return {"policy": self.policy, "q1": self.q1, "q2": self.q2, "q1_target": self.q1_target,
                "q2_target": self.q2_target, "pi_opt": self.pi_opt, "q_opt": self.q_opt, "alpha_opt": self.alpha_opt}

    def _learner_state(self) -> dict[str, Any]:
        return {**{k: v.state_dict() for k, v in self._nets().items()},
                "log_alpha": self.log_alpha.detach().clone(), "buffer": self.buffer.state_dict(),
                "gen": self.gen.get_state(), "eval_gen": self._eval_gen.get_state(), "stats": dict(self._stats)}

    def _load_learner_state(self, state: dict[str, Any]) -> None:
        for k, v in self._nets().items():
            v.load_state_dict(state[k])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.buffer.load_state_dict(state["buffer"])
        self.gen.set_state(state["gen"])
        self._eval_gen.set_state(state["eval_gen"])
        self._stats = {k: float(v) for k, v in state["stats"].items()}


# -------------------------------------------------------------------------------------------------
# The method
# -------------------------------------------------------------------------------------------------


class Spirl(Method):
    name = "spirl"
    exact_resume = True  # the open skill, the replay buffer and every RNG are in the checkpoint
    description = ("SPiRL (closed loop): skill VAE + Gaussian state-conditioned prior; SAC in z space "
                   "regularised by KL to the prior, alpha tuned towards a target divergence")
    config_class = SpirlConfig
    requires = ("dataset", MODEL_KIND)

    def artifacts(self, task, config: SpirlConfig, settings: ArtifactSettings) -> dict[str, ArtifactSpec]:
        from reskill_bench.data.collect import demonstration_dataset

        skills = config.skill_config(settings.skill_epochs)
        dataset = demonstration_dataset(task, settings, purpose="learn skills from")
        model = ArtifactSpec(kind=MODEL_KIND, params={"recipe_version": RECIPE_VERSION, "config": skills.to_dict()},
                             deps={"dataset": dataset}, build=lambda out, deps: build_spirl_model(out, deps, skills))
        return {"dataset": dataset.recorded(), "spirl_model": model}

    def build_agent(self, task, config: SpirlConfig, seed, artifacts, env_fn) -> SpirlAgent:
        model = load_spirl_model(artifacts["spirl_model"])
        if model.state_dim != task.skill_state_dim:
            raise UserError(f"SPiRL model has state dim {model.state_dim}, task {task.name} needs "
                            f"{task.skill_state_dim}")
        return SpirlAgent(env_fn, model, config, seed)
