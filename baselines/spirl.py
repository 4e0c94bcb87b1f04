"""SPiRL (Pertsch et al., CoRL 2020), closed-loop variant, as a method of the harness (docs/methods.md).

Offline (artifact kind ``spirl-model``, trained once per (dataset, skill config) and shared by every seed and
task that learns skills from the same demonstrations; the dataset is the same artifact ReSkill uses):

- a skill VAE over H-step windows: an LSTM encoder over (s ++ a) -> q(z | s, a), a closed-loop MLP decoder
  (z ++ s_t) -> a_t with a tanh output (the harness's actions live in [-1, 1]), loss
  MSE + beta KL(q || N(0, I)) with beta = 5e-4;
- a **Gaussian state-conditioned prior** p(z | s_0): a 6 x 128 MLP to (mean, log-std), trained by
  KL(q(z | s, a) || p(z | s_0)) with q *detached* (no gradient into the encoder).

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

Resume: every random draw comes from the agent's ``torch.Generator``; training episodes reset with seeds
derived from (seed, episode index), and a checkpoint holds the nets, optimisers, alpha, the replay buffer,
the generator state, the open skill and the current episode's executed actions (replayed on load, as the
ReSkill agent does). So ``learn(a); save; load; learn(b)`` equals ``learn(a + b)``.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn
from torch.nn import functional as F

from reskill_bench.errors import UserError
from reskill_bench.io import atomic_torch_save
from reskill_bench.methods import ArtifactSettings, ArtifactSpec, Method
from reskill_bench.skills.model import _mlp

MODEL_KIND = "spirl-model"
MODEL_FILE = "model.pt"
#: bump when the skill-model recipe's output changes for the same (dataset, config)
RECIPE_VERSION = 1
CHECKPOINT_FORMAT = "reskill-bench/spirl-model"
STATE_FORMAT = "reskill-bench/spirl-agent"
STATE_VERSION = 1
_LOG_STD_RANGE = (-10.0, 2.0)
_MIN_STD = 1e-4  # constant state dims: shift, do not scale
_OBS_CLIP = 10.0  # normalised inputs clipped (a shifted downstream task may leave the data's range)


# -------------------------------------------------------------------------------------------------
# Configuration
# -------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SpirlSkillConfig:
    """Everything that determines a trained SPiRL skill model (its artifact key)."""

    horizon: int = 10
    z_dim: int = 4
    encoder_hidden: int = 128
    encoder_mlp: tuple[int, ...] = (64,)
    decoder_hidden: tuple[int, ...] = (128, 64)
    prior_layers: int = 6
    prior_hidden: int = 128
    beta: float = 5e-4
    batch_size: int = 128
    lr: float = 1e-3
    epochs: int = 200
    val_fraction: float = 0.1
    seed: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SpirlSkillConfig:
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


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
# The skill model
# -------------------------------------------------------------------------------------------------
def gaussian_kl(mu1: Tensor, log_std1: Tensor, mu2: Tensor, log_std2: Tensor) -> Tensor:
    """KL(N(mu1, std1^2) || N(mu2, std2^2)) of diagonal Gaussians, summed over the last axis."""
    var1, var2 = torch.exp(2 * log_std1), torch.exp(2 * log_std2)
    return torch.sum(log_std2 - log_std1 + (var1 + (mu1 - mu2) ** 2) / (2 * var2) - 0.5, dim=-1)


class GaussianHead(nn.Module):
    """An MLP from a (normalised) state to a diagonal Gaussian's (mean, log-std): the prior and the policy."""

    def __init__(self, in_dim: int, out_dim: int, layers: int, hidden: int):
        super().__init__()
        self.net = _mlp([in_dim, *([hidden] * layers), 2 * out_dim])

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        mu, log_std = self.net(x).chunk(2, dim=-1)
        return mu, log_std.clamp(*_LOG_STD_RANGE)


class SpirlModel(nn.Module):
    """Encoder q(z | s, a), closed-loop decoder a_t = pi(z, s_t), Gaussian prior p(z | s_0).

    Public methods take raw skill states; the normalisation fitted on the training windows is applied inside.
    """

    def __init__(self, config: SpirlSkillConfig, state_dim: int, action_dim: int):
        super().__init__()
        self.config = config
        self.horizon, self.z_dim = int(config.horizon), int(config.z_dim)
        self.state_dim, self.action_dim = int(state_dim), int(action_dim)
        ds, da, dz = self.state_dim, self.action_dim, self.z_dim
        self.register_buffer("state_mean", torch.zeros(ds))
        self.register_buffer("state_std", torch.ones(ds))
        self.encoder_lstm = nn.LSTM(ds + da, config.encoder_hidden, batch_first=True)
        self.encoder_head = _mlp([config.encoder_hidden, *config.encoder_mlp, 2 * dz])
        self.decoder = _mlp([dz + ds, *config.decoder_hidden, da])
        self.prior = GaussianHead(ds, dz, config.prior_layers, config.prior_hidden)

    @torch.no_grad()
    def fit_normalizer(self, states: Tensor) -> None:
        flat = states.reshape(-1, self.state_dim).double()
        std = flat.std(0)
        self.state_mean.copy_(flat.mean(0).float())
        self.state_std.copy_(torch.where(std < _MIN_STD, torch.ones_like(std), std).float())

    def normalize(self, s: Tensor) -> Tensor:
        return ((s - self.state_mean) / self.state_std).clamp(-_OBS_CLIP, _OBS_CLIP)

    def encode(self, states: Tensor, actions: Tensor) -> tuple[Tensor, Tensor]:
        _, (h, _) = self.encoder_lstm(torch.cat([self.normalize(states), actions], dim=-1))
        mu, log_std = self.encoder_head(h[-1]).chunk(2, dim=-1)
        return mu, log_std.clamp(*_LOG_STD_RANGE)

    def decode_normalized(self, z: Tensor, s_norm: Tensor) -> Tensor:
        return torch.tanh(self.decoder(torch.cat([z, s_norm], dim=-1)))

    def decode(self, z: Tensor, s: Tensor) -> Tensor:
        """Closed-loop action ``[B, da]`` for skill ``z`` in raw skill state ``s``."""
        return self.decode_normalized(z, self.normalize(s))

    def prior_dist(self, s0: Tensor) -> tuple[Tensor, Tensor]:
        """(mean, log-std) of p(z | s_0) for raw start states ``[B, ds]``."""
        return self.prior(self.normalize(s0))

    def losses(self, states: Tensor, actions: Tensor, generator: torch.Generator | None = None,
               sample: bool = True) -> dict[str, Tensor]:
        """recon + beta KL(q || N(0, I)) + KL(sg(q) || p(z | s_0)) on windows ``[B, H, .]``."""
        mu, log_std = self.encode(states, actions)
        z = mu + log_std.exp() * torch.randn(mu.shape, generator=generator) if sample else mu
        b, h, _ = states.shape
        zs = z.unsqueeze(1).expand(b, h, self.z_dim)
        recon = torch.mean((self.decode(zs.reshape(b * h, -1), states.reshape(b * h, -1)).reshape(b, h, -1)
                            - actions) ** 2)
        kl = gaussian_kl(mu, log_std, torch.zeros_like(mu), torch.zeros_like(log_std)).mean()
        p_mu, p_log_std = self.prior_dist(states[:, 0])
        prior_kl = gaussian_kl(mu.detach(), log_std.detach(), p_mu, p_log_std).mean()
        return {"loss": recon + self.config.beta * kl + prior_kl, "recon": recon, "kl": kl, "prior_kl": prior_kl}


def save_spirl_model(model: SpirlModel, path: Path, meta: Mapping[str, Any] | None = None) -> None:
    """Atomic, tensor-only checkpoint (loads with ``weights_only=True``)."""
    payload = {"format": CHECKPOINT_FORMAT, "version": RECIPE_VERSION, "config": model.config.to_dict(),
               "state_dim": model.state_dim, "action_dim": model.action_dim,
               "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()}, "meta": dict(meta or {})}
    atomic_torch_save(payload, path)


def load_spirl_model(path: str | os.PathLike) -> SpirlModel:
    """A frozen :class:`SpirlModel` in eval mode from a checkpoint file or its artifact directory."""
    path = Path(path)
    if path.is_dir():
        path = path / MODEL_FILE
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001  (torch raises many types for torn or foreign files)
        raise UserError(f"{str(path)!r} is not a readable SPiRL model ({type(exc).__name__})") from None
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise UserError(f"{str(path)!r} is not a reskill-bench SPiRL model")
    model = SpirlModel(SpirlSkillConfig.from_dict(payload["config"]), payload["state_dim"], payload["action_dim"])
    model.load_state_dict(payload["state_dict"])
    model.meta = dict(payload.get("meta") or {})
    model.eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model


@torch.no_grad()
def evaluate_spirl_model(model: SpirlModel, states: Tensor, actions: Tensor, chunk: int = 4096) -> dict[str, float]:
    """Validation figures (posterior mean decoded): recon, kl, prior_kl, averaged over windows."""
    sums = {"recon": 0.0, "kl": 0.0, "prior_kl": 0.0}
    for i in range(0, len(states), chunk):
        out = model.losses(states[i:i + chunk], actions[i:i + chunk], sample=False)
        for k in sums:
            sums[k] += float(out[k]) * len(states[i:i + chunk])
    return {k: v / max(len(states), 1) for k, v in sums.items()}


def train_spirl_model(dataset_path: Path, config: SpirlSkillConfig, out_dir: Path | None = None,
                      progress: bool = False) -> tuple[SpirlModel, list[dict[str, float]]]:
    """Train the skill VAE and its prior jointly (one Adam) on the dataset's successful episodes' windows.

    The prior's KL reaches only the prior (q is detached inside the loss). With ``out_dir``, one row per epoch
    goes to ``out_dir/metrics.csv``.
    """
    from tqdm.auto import tqdm

    from reskill_bench.data import load_dataset, windows_from_dataset
    from reskill_bench.io import atomic_write_csv

    train, val = windows_from_dataset(load_dataset(dataset_path), horizon=config.horizon,
                                      val_fraction=config.val_fraction, seed=config.seed)
    if len(train) == 0 or len(val) == 0:
        raise UserError(f"need training and validation windows (got {len(train)} and {len(val)})")
    torch.manual_seed(config.seed)
    gen = torch.Generator().manual_seed(config.seed)
    states, actions = torch.as_tensor(train.states), torch.as_tensor(train.actions)
    vs, va = torch.as_tensor(val.states), torch.as_tensor(val.actions)
    model = SpirlModel(config, train.state_dim, train.action_dim)
    model.fit_normalizer(states)
    optim = torch.optim.Adam(model.parameters(), lr=config.lr)
    n, bs = len(train), min(config.batch_size, len(train))
    rows: list[dict[str, float]] = []
    start = time.perf_counter()
    for epoch in tqdm(range(1, config.epochs + 1), disable=not progress, desc="spirl-model"):
        model.train()
        order = torch.randperm(n, generator=gen)
        sums = {"loss": 0.0, "recon": 0.0, "kl": 0.0, "prior_kl": 0.0}
        batches = 0
        for i in range(0, n, bs):
            out = model.losses(states[order[i:i + bs]], actions[order[i:i + bs]], generator=gen)
            optim.zero_grad(set_to_none=True)
            out["loss"].backward()
            optim.step()
            batches += 1
            for k in sums:
                sums[k] += float(out[k].detach())
        model.eval()
        row = {"epoch": epoch, **{f"train_{k}": v / batches for k, v in sums.items()},
               **{f"val_{k}": v for k, v in evaluate_spirl_model(model, vs, va).items()},
               "wall_s": time.perf_counter() - start}
        rows.append(row)
        if out_dir is not None:
            atomic_write_csv(out_dir / "metrics.csv", rows, first=["epoch"])
    return model, rows


def _build_model(out_dir: Path, deps: Mapping[str, Path], config: SpirlSkillConfig) -> dict[str, Any]:
    model, rows = train_spirl_model(Path(deps["dataset"]), config, out_dir)
    final = rows[-1]
    save_spirl_model(model, out_dir / MODEL_FILE, meta={"final": final})
    return {"final": final, "train_wall_s": final["wall_s"]}


# -------------------------------------------------------------------------------------------------
# The agent: SAC in z space with a KL to the prior
# -------------------------------------------------------------------------------------------------
def _episode_seed(seed: int, episode: int) -> int:
    """Reset seed of training episode ``episode``: a pure function, so resuming needs no env RNG state."""
    return int(np.random.SeedSequence([seed, episode, 0x5B12]).generate_state(1)[0])


class ReplayBuffer:
    """Skill transitions (s_0, z, R, s_H, terminated) in preallocated arrays; normalised states."""

    KEYS = ("s", "z", "r", "s2", "d")

    def __init__(self, ds: int, dz: int, capacity: int):
        self.capacity = int(capacity)
        self.data = {"s": np.zeros((capacity, ds), np.float32), "z": np.zeros((capacity, dz), np.float32),
                     "r": np.zeros(capacity, np.float32), "s2": np.zeros((capacity, ds), np.float32),
                     "d": np.zeros(capacity, np.float32)}
        self.pos, self.full = 0, False

    def __len__(self) -> int:
        return self.capacity if self.full else self.pos

    def add(self, s, z, r, s2, d) -> None:
        for k, v in zip(self.KEYS, (s, z, r, s2, d)):
            self.data[k][self.pos] = v
        self.pos = (self.pos + 1) % self.capacity
        self.full = self.full or self.pos == 0

    def sample(self, n: int, generator: torch.Generator) -> dict[str, Tensor]:
        idx = torch.randint(len(self), (n,), generator=generator).numpy()
        return {k: torch.from_numpy(v[idx]) for k, v in self.data.items()}

    def state_dict(self) -> dict[str, Any]:
        n = len(self)
        return {"pos": self.pos, "full": self.full, **{k: torch.from_numpy(v[:n].copy()) for k, v in self.data.items()}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for k in self.KEYS:
            arr = state[k].numpy()
            if arr.shape[1:] != self.data[k].shape[1:] or len(arr) > self.capacity:
                raise ValueError(f"saved replay buffer field {k} has shape {tuple(arr.shape)}, this agent's "
                                 f"buffer holds {self.capacity} x {self.data[k].shape[1:]}")
            self.data[k][:len(arr)] = arr
        self.pos, self.full = int(state["pos"]), bool(state["full"])


class SpirlAgent:
    """SPiRL's downstream learner on one training env; implements :class:`reskill_bench.agents.base.Agent`."""

    def __init__(self, env_fn: Callable[[], Any], model: SpirlModel, config: SpirlConfig, seed: int):
        self.config, self.seed = config, int(seed)
        self.env = env_fn()
        self.model = model.eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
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
        self.q1, self.q2 = _mlp(sizes), _mlp(sizes)
        self.q1_target, self.q2_target = copy.deepcopy(self.q1), copy.deepcopy(self.q2)
        for p in (*self.q1_target.parameters(), *self.q2_target.parameters()):
            p.requires_grad_(False)
        self.log_alpha = torch.tensor(math.log(config.alpha_init), requires_grad=True)
        self.pi_opt = torch.optim.Adam(self.policy.parameters(), lr=config.lr)
        self.q_opt = torch.optim.Adam([*self.q1.parameters(), *self.q2.parameters()], lr=config.lr)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=config.alpha_lr)
        self.buffer = ReplayBuffer(self.ds, self.dz, config.buffer_size)
        self.env_steps = self.episodes = self.transitions = self.updates = 0
        self._ep_returns: deque[float] = deque(maxlen=20)
        self._ep_success: deque[float] = deque(maxlen=20)
        self._stats: dict[str, float] = {}
        self._sps = float("nan")
        self._skill_t = 0  # steps of the open skill done; 0 = a new skill starts at the next step
        self._start_episode()
        self._eval_t, self._eval_z = 0, None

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
        self._obs, self._s_in = obs, self.state_input(obs)

    def _start_episode(self) -> None:
        self._ep_seed = _episode_seed(self.seed, self.episodes)
        obs, _ = self.env.reset(seed=self._ep_seed)
        self._ep_actions: list[np.ndarray] = []
        self._ep_return = 0.0
        self._observe(obs)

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
    def learn(self, env_steps: int, callback: Callable[[int], bool] | None = None) -> None:
        t0, done = time.perf_counter(), 0
        try:
            while done < env_steps:
                self._step()
                done += 1
                if callback is not None and self.env_steps % self.config.callback_interval == 0 \
                        and not callback(self.env_steps):
                    break
        finally:
            dt = time.perf_counter() - t0
            if done and dt > 0:
                self._sps = done / dt

    def _step(self) -> None:
        if self._skill_t == 0:  # a new skill: from the prior during warm-up, else from the policy
            self._s0_in = self._s_in
            self._z = self._choose_z(self._s_in, from_prior=self.transitions < self.config.warmup_transitions)
            self._skill_reward = 0.0
        with torch.no_grad():
            action = self.model.decode_normalized(torch.from_numpy(self._z).unsqueeze(0),
                                                  torch.from_numpy(self._s_in).unsqueeze(0))[0].numpy()
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.env_steps += 1
        self._skill_t += 1
        self._skill_reward += float(reward)
        self._ep_return += float(reward)
        self._ep_actions.append(action)
        self._observe(obs)
        episode_end = terminated or truncated
        if not (episode_end or self._skill_t >= self.H):
            return
        # the skill ended: one transition; a time-limit cut is not terminal (its future is bootstrapped)
        self.buffer.add(self._s0_in, self._z, self._skill_reward, self._s_in, float(terminated))
        self.transitions += 1
        self._skill_t = 0
        if episode_end:
            self._ep_returns.append(self._ep_return)
            self._ep_success.append(float(info.get("is_success", False)))
            self.episodes += 1
            self._start_episode()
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
    def reset_episode(self) -> None:
        self._eval_t, self._eval_z = 0, None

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
        return {"env_steps": float(self.env_steps), "episodes": float(self.episodes),
                "skill_transitions": float(self.transitions), "updates": float(self.updates), "alpha": self.alpha,
                "steps_per_s": self._sps,
                "train_return_mean": float(np.mean(self._ep_returns)) if self._ep_returns else float("nan"),
                "train_success_rate": float(np.mean(self._ep_success)) if self._ep_success else float("nan"),
                **self._stats}

    # -- checkpoints -----------------------------------------------------------------------------------------
    def _nets(self) -> dict[str, Any]:
        return {"policy": self.policy, "q1": self.q1, "q2": self.q2, "q1_target": self.q1_target,
                "q2_target": self.q2_target, "pi_opt": self.pi_opt, "q_opt": self.q_opt, "alpha_opt": self.alpha_opt}

    def state_dict(self) -> dict[str, Any]:
        skill: dict[str, Any] = {"t": self._skill_t}
        if self._skill_t > 0:
            skill.update({"s0_in": torch.from_numpy(self._s0_in.copy()), "z": torch.from_numpy(self._z.copy()),
                          "reward": self._skill_reward})
        acts = np.stack(self._ep_actions) if self._ep_actions else np.zeros((0, self.da), np.float32)
        return {
            "format": STATE_FORMAT, "version": STATE_VERSION, "config": dataclasses.asdict(self.config),
            "seed": self.seed, **{k: v.state_dict() for k, v in self._nets().items()},
            "log_alpha": self.log_alpha.detach().clone(), "buffer": self.buffer.state_dict(),
            "gen": self.gen.get_state(), "eval_gen": self._eval_gen.get_state(),
            "counters": {"env_steps": self.env_steps, "episodes": self.episodes, "transitions": self.transitions,
                         "updates": self.updates},
            "recent": {"returns": list(self._ep_returns), "success": list(self._ep_success)},
            "stats": dict(self._stats),
            "episode": {"seed": self._ep_seed, "actions": torch.from_numpy(acts), "return": self._ep_return},
            "skill": skill,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("format") != STATE_FORMAT or state.get("version") != STATE_VERSION:
            raise ValueError(f"not a SPiRL agent state (format {state.get('format')!r})")
        if state["config"] != dataclasses.asdict(self.config) or int(state["seed"]) != self.seed:
            raise ValueError("the saved SPiRL agent was trained with another config or seed")
        for k, v in self._nets().items():
            v.load_state_dict(state[k])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.buffer.load_state_dict(state["buffer"])
        self.gen.set_state(state["gen"])
        self._eval_gen.set_state(state["eval_gen"])
        c = state["counters"]
        self.env_steps, self.episodes = int(c["env_steps"]), int(c["episodes"])
        self.transitions, self.updates = int(c["transitions"]), int(c["updates"])
        self._ep_returns = deque((float(x) for x in state["recent"]["returns"]), maxlen=20)
        self._ep_success = deque((float(x) for x in state["recent"]["success"]), maxlen=20)
        self._stats = {k: float(v) for k, v in state["stats"].items()}
        # bring the env to the saved mid-episode state: reset with the episode's seed, replay its actions
        ep = state["episode"]
        self._ep_seed = int(ep["seed"])
        obs, _ = self.env.reset(seed=self._ep_seed)
        actions = ep["actions"].numpy()
        for a in actions:
            obs, _, terminated, truncated, _ = self.env.step(a.copy())
            if terminated or truncated:
                raise ValueError("replaying the saved episode ended it early: the state does not fit this env")
        self._ep_actions = [a.copy() for a in actions]
        self._ep_return = float(ep["return"])
        self._observe(obs)
        sk = state["skill"]
        self._skill_t = int(sk["t"])
        if self._skill_t > 0:
            self._s0_in, self._z = sk["s0_in"].numpy().copy(), sk["z"].numpy().copy()
            self._skill_reward = float(sk["reward"])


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
                             deps={"dataset": dataset}, build=lambda out, deps: _build_model(out, deps, skills))
        return {"dataset": dataset, "spirl_model": model}

    def build_agent(self, task, config: SpirlConfig, seed, artifacts, env_fn) -> SpirlAgent:
        model = load_spirl_model(artifacts["spirl_model"])
        if model.state_dim != task.skill_state_dim:
            raise UserError(f"SPiRL model has state dim {model.state_dim}, task {task.name} needs "
                            f"{task.skill_state_dim}")
        return SpirlAgent(env_fn, model, config, seed)
