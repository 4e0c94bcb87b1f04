"""PARROT (Singh et al., ICLR 2021) as a method of the harness (docs/methods.md).

Offline (artifact kind ``parrot-flow``, trained once per (dataset, flow config) and shared by every seed and
task that learns from the same demonstrations; the dataset is the same artifact ReSkill uses): a
**single-step** behavioural prior, a state-conditioned RealNVP flow a = f(z; s), z ~ N(0, I), trained by
maximum likelihood on the demonstrations' (skill state, action) pairs (4 affine couplings, conditioners of
2 x 256 hidden units; zuko).

Bounded support. The harness's actions live in [-1, 1], so the flow models a pre-squash variable u and the
action is a = tanh(u); log p(a | s) = log p_u(u | s) - sum log(1 - tanh(u)^2) (the tanh's log-det). The
demonstrations hold actions exactly at the bounds (the gripper command is always +-1, and clipped noise puts
~5 % of the xyz components at +-1), whose pre-image is infinite and which are point masses a density cannot
fit. So training targets are clipped to +-(1 - ``flow_edge``) before the atanh and dithered there with
N(0, ``flow_dither``^2) noise (dequantisation), which keeps the likelihood bounded; an executed action is
then within 1e-3 of the bound, a difference the env does not see.

Online: SAC (Stable-Baselines3, or SBX with ``backend=sbx``) acts in the flow's noise space. Its bounded action
u_sac in [-1, 1] maps to z = Phi^-1(margin + (1 - 2 margin) (u_sac + 1) / 2) with margin 0.05, i.e. z in [-1.645,
1.645], and the env executes f(z; s) (:class:`ParrotActions`, a gymnasium wrapper). SAC's uniform warm-up in u_sac
is thus (nearly) sampling the prior. The policy sees observation ++ desired_goal like the flat SAC baseline; the
flow sees the demonstration task's skill state. Checkpoints are the SB3 agent's (tensor-only, replay buffer kept; a
resumed run restarts the current training episode).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import zuko
from torch import Tensor, nn
from torch.nn import functional as F

from reskill_bench.agents.nets import ModelConfig, fit_state_normalizer, load_model, save_model
from reskill_bench.baselines import sac_backend
from reskill_bench.baselines.sb3 import SB3SACConfig, SB3Agent, flat_obs
from reskill_bench.errors import UserError
from reskill_bench.methods import ArtifactSettings, ArtifactSpec, Method

FLOW_KIND = "parrot-flow"
FLOW_FILE = "flow.pt"
#: bump when the flow recipe's output changes for the same (dataset, config)
RECIPE_VERSION = 1
CHECKPOINT_FORMAT = "reskill-bench/parrot-flow"
_OBS_CLIP = 10.0


# -------------------------------------------------------------------------------------------------
# Configuration
# -------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ParrotFlowConfig(ModelConfig):
    """Everything that determines a trained PARROT flow (its artifact key)."""

    layers: int = 4
    hidden: tuple[int, ...] = (256, 256)
    lr: float = 1e-3
    batch_size: int = 256
    epochs: int = 50
    edge: float = 1e-3  # targets clipped to +-(1 - edge) before the atanh
    dither: float = 0.1  # std of the dequantisation noise added to atanh(a)
    val_fraction: float = 0.1
    seed: int = 0


@dataclass
class ParrotConfig(SB3SACConfig):
    """PARROT's settings (``--set key=value``): the flow's (``flow_*``), the noise mapping's margin, and
    every SB3 SAC setting of the ``sac`` baseline (inherited: docs/methods.md's SAC values)."""

    flow_layers: int = 4
    flow_hidden: list[int] = field(default_factory=lambda: [256, 256])
    flow_lr: float = 1e-3
    flow_batch_size: int = 256
    flow_epochs: int = 50
    flow_edge: float = 1e-3
    flow_dither: float = 0.1
    noise_margin: float = 0.05  # u in [-1, 1] -> z = Phi^-1(margin + (1 - 2 margin)(u + 1)/2)

    def __post_init__(self) -> None:
        problems = []
        if self.flow_layers < 1 or self.flow_epochs < 1 or self.flow_batch_size < 1:
            problems.append("flow_layers, flow_epochs and flow_batch_size must be >= 1")
        if any(h < 1 for h in (*self.flow_hidden, *self.net_arch)):
            problems.append("hidden sizes must be >= 1")
        if not 0.0 < self.flow_edge < 0.5:
            problems.append("flow_edge must lie in (0, 0.5)")
        if self.flow_dither < 0:
            problems.append("flow_dither must be >= 0")
        if not 0.0 < self.noise_margin < 0.5:
            problems.append("noise_margin must lie in (0, 0.5)")
        if problems:
            raise UserError("method parrot: " + "; ".join(problems))

    def flow_config(self, epochs: int | None = None) -> ParrotFlowConfig:
        return ParrotFlowConfig(layers=self.flow_layers, hidden=tuple(self.flow_hidden), lr=self.flow_lr,
                                batch_size=self.flow_batch_size,
                                epochs=self.flow_epochs if epochs is None else int(epochs),
                                edge=self.flow_edge, dither=self.flow_dither)


# -------------------------------------------------------------------------------------------------
# The flow
# -------------------------------------------------------------------------------------------------
def tanh_log_det(u: Tensor) -> Tensor:
    """sum log |d tanh(u) / du| = sum log(1 - tanh(u)^2), computed stably, over the last axis."""
    return torch.sum(2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u)), dim=-1)


def u_to_noise(u: Tensor, margin: float = 0.05) -> Tensor:
    """A bounded SAC action u in [-1, 1] -> flow noise z = Phi^-1(margin + (1 - 2 margin)(u + 1) / 2)."""
    p = margin + (1.0 - 2.0 * margin) * (u.clamp(-1.0, 1.0) + 1.0) / 2.0
    return torch.special.ndtri(p)


class ParrotFlow(nn.Module):
    """a = tanh(g^-1(z; s)), z ~ N(0, I), g a conditional RealNVP; raw skill states in, normalised inside."""

    def __init__(self, config: ParrotFlowConfig, state_dim: int, action_dim: int):
        super().__init__()
        self.config = config
        self.state_dim, self.action_dim = int(state_dim), int(action_dim)
        self.register_buffer("state_mean", torch.zeros(state_dim))
        self.register_buffer("state_std", torch.ones(state_dim))
        # zuko's RealNVP: affine couplings with alternating masks, each conditioner sees (u_a ++ s).
        self.flow = zuko.flows.RealNVP(action_dim, context=state_dim, transforms=config.layers,
                                       hidden_features=tuple(config.hidden))

    def fit_normalizer(self, states: Tensor) -> None:
        fit_state_normalizer(self, states)

    def dist(self, s: Tensor):
        """The flow's distribution of the pre-squash u given raw skill states ``s [B, ds]``."""
        return self.flow(((s - self.state_mean) / self.state_std).clamp(-_OBS_CLIP, _OBS_CLIP))

    def pre_squash(self, a: Tensor) -> Tensor:
        edge = 1.0 - self.config.edge
        return torch.atanh(a.clamp(-edge, edge))

    def log_prob_u(self, u: Tensor, s: Tensor) -> Tensor:
        """log-density of the action a = tanh(u), given its pre-image ``u`` (change of variables)."""
        return self.dist(s).log_prob(u) - tanh_log_det(u)

    def log_prob(self, a: Tensor, s: Tensor) -> Tensor:
        """log p(a | s) of actions in [-1, 1] (clipped to +-(1 - edge), no dither)."""
        return self.log_prob_u(self.pre_squash(a), s)

    def action(self, z: Tensor, s: Tensor) -> Tensor:
        """a = f(z; s): the action noise ``z [B, da]`` stands for in skill state ``s``, in (-1, 1)."""
        return torch.tanh(self.dist(s).transform.inv(z))

    def noise(self, a: Tensor, s: Tensor) -> Tensor:
        """z = f^-1(a; s), the inverse of :meth:`action`."""
        return self.dist(s).transform(self.pre_squash(a))

    def loss(self, a: Tensor, s: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """Mean NLL of dithered targets (see the module docstring)."""
        u = self.pre_squash(a)
        if self.config.dither > 0:
            u = u + self.config.dither * torch.randn(u.shape, generator=generator)
        return -self.log_prob_u(u, s).mean()


def save_flow(flow: ParrotFlow, path: Path, meta: Mapping[str, Any] | None = None) -> None:
    """Atomic, tensor-only checkpoint (loads with ``weights_only=True``)."""
    save_model(flow, path, CHECKPOINT_FORMAT, RECIPE_VERSION, meta)


def load_flow(path: str | os.PathLike) -> ParrotFlow:
    """A frozen :class:`ParrotFlow` in eval mode from a checkpoint file or its artifact directory."""
    return load_model(path, ParrotFlow, ParrotFlowConfig, CHECKPOINT_FORMAT, "PARROT flow", FLOW_FILE)


@torch.no_grad()
def mean_nll(flow: ParrotFlow, actions: Tensor, states: Tensor, seed: int = 0, chunk: int = 8192) -> float:
    """Mean NLL of (a, s) pairs with a fixed dither draw (comparable across calls and epochs)."""
    gen = torch.Generator().manual_seed(seed)
    total = 0.0
    for i in range(0, len(actions), chunk):
        total += float(flow.loss(actions[i:i + chunk], states[i:i + chunk], gen)) * len(actions[i:i + chunk])
    return total / max(len(actions), 1)


def pairs(dataset_path: Path, config: ParrotFlowConfig) -> tuple[tuple[Tensor, Tensor], tuple[Tensor, Tensor]]:
    """(states, actions) of the successful episodes' steps, split (train, val) by episode."""
    from reskill_bench.data import load_dataset, windows_from_dataset

    train, val = windows_from_dataset(load_dataset(dataset_path), horizon=1, val_fraction=config.val_fraction,
                                      seed=config.seed)
    if len(train) == 0 or len(val) == 0:
        raise UserError(f"need training and validation pairs (got {len(train)} and {len(val)})")
    return ((torch.as_tensor(train.states[:, 0]), torch.as_tensor(train.actions[:, 0])),
            (torch.as_tensor(val.states[:, 0]), torch.as_tensor(val.actions[:, 0])))


def train_flow(train: tuple[Tensor, Tensor], val: tuple[Tensor, Tensor], config: ParrotFlowConfig,
               out_dir: Path | None = None, progress: bool = False) -> tuple[ParrotFlow, list[dict[str, float]]]:
    """Maximum likelihood on (s, a) pairs; row 0 holds the untrained flow's NLLs (the before/after figure)."""
    from tqdm.auto import tqdm

    from reskill_bench.io import atomic_write_csv

    (s, a), (vs, va) = train, val
    torch.manual_seed(config.seed)
    gen = torch.Generator().manual_seed(config.seed)
    flow = ParrotFlow(config, s.shape[1], a.shape[1])
    flow.fit_normalizer(s)
    optim = torch.optim.Adam(flow.parameters(), lr=config.lr)
    n, bs = len(a), min(config.batch_size, len(a))
    rows = [{"epoch": 0, "train_nll": mean_nll(flow, a, s), "val_nll": mean_nll(flow, va, vs), "wall_s": 0.0}]
    start = time.perf_counter()
    for epoch in tqdm(range(1, config.epochs + 1), disable=not progress, desc="parrot-flow"):
        flow.train()
        order = torch.randperm(n, generator=gen)
        for i in range(0, n, bs):
            idx = order[i:i + bs]
            loss = flow.loss(a[idx], s[idx], gen)
            optim.zero_grad(set_to_none=True)
            loss.backward()
            optim.step()
        flow.eval()
        rows.append({"epoch": epoch, "train_nll": mean_nll(flow, a, s), "val_nll": mean_nll(flow, va, vs),
                     "wall_s": time.perf_counter() - start})
        if out_dir is not None:
            atomic_write_csv(out_dir / "metrics.csv", rows, first=["epoch"])
    return flow, rows


def _build_flow(out_dir: Path, deps: Mapping[str, Path], config: ParrotFlowConfig) -> dict[str, Any]:
    train, val = pairs(Path(deps["dataset"]), config)
    flow, rows = train_flow(train, val, config, out_dir)
    save_flow(flow, out_dir / FLOW_FILE, meta={"initial": rows[0], "final": rows[-1]})
    return {"initial": rows[0], "final": rows[-1], "train_pairs": len(train[0]), "val_pairs": len(val[0])}


# -------------------------------------------------------------------------------------------------
# Downstream: SAC in the flow's noise space
# -------------------------------------------------------------------------------------------------
class ParrotActions(gym.Wrapper):
    """The env as SAC sees it under PARROT: action space Box(-1, 1, da) mapped through the flow; observation
    the flat observation ++ desired_goal."""

    def __init__(self, env: gym.Env, flow: ParrotFlow, margin: float = 0.05):
        super().__init__(env)
        self.flow, self.margin = flow, float(margin)
        n = env.observation_space["observation"].shape[0] + env.observation_space["desired_goal"].shape[0]
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (flow.action_dim,), np.float32)
        self._obs: dict | None = None

    @torch.no_grad()
    def prior_action(self, u: np.ndarray, obs: dict) -> np.ndarray:
        """The env action f(z(u); s) for a SAC action ``u`` in the state of observation ``obs``."""
        s = torch.as_tensor(np.asarray(self.env.unwrapped.skill_state(obs), np.float32)).unsqueeze(0)
        z = u_to_noise(torch.as_tensor(np.asarray(u, np.float32)).reshape(1, -1), self.margin)
        return self.flow.action(z, s)[0].numpy().astype(np.float32)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._obs = obs
        return flat_obs(obs), info

    def step(self, u):
        if self._obs is None:
            raise RuntimeError("step() before reset()")
        a = self.prior_action(u, self._obs)
        obs, reward, terminated, truncated, info = self.env.step(a)
        self._obs = obs
        return flat_obs(obs), reward, terminated, truncated, info


class ParrotAgent(SB3Agent):
    """SB3 SAC on :class:`ParrotActions`; evaluation maps SAC's action through the same flow."""

    def __init__(self, model, wrapper: ParrotActions):
        super().__init__(model, "sac")
        self.wrapper = wrapper

    def act(self, obs: dict, deterministic: bool = True) -> np.ndarray:
        u, _ = self.model.predict(flat_obs(obs), deterministic=deterministic)
        return self.wrapper.prior_action(u, obs)


class Parrot(Method):
    name = "parrot"
    description = ("PARROT: single-step state-conditioned RealNVP behavioural prior; SAC (SB3) acts in its "
                   "noise space through the bounded mapping")
    config_class = ParrotConfig
    requires = ("dataset", FLOW_KIND)

    def check_config(self, config: ParrotConfig, task=None) -> None:
        super().check_config(config, task)
        sac_backend.check_backend(self.name, config.backend)

    def artifacts(self, task, config: ParrotConfig, settings: ArtifactSettings) -> dict[str, ArtifactSpec]:
        from reskill_bench.data.collect import demonstration_dataset

        flow_cfg = config.flow_config(settings.skill_epochs)
        dataset = demonstration_dataset(task, settings, purpose="learn a prior from")
        flow = ArtifactSpec(kind=FLOW_KIND, params={"recipe_version": RECIPE_VERSION, "config": flow_cfg.to_dict()},
                            deps={"dataset": dataset}, build=lambda out, deps: _build_flow(out, deps, flow_cfg))
        return {"dataset": dataset.recorded(), "parrot_flow": flow}

    def build_agent(self, task, config: ParrotConfig, seed, artifacts, env_fn) -> ParrotAgent:
        flow = load_flow(artifacts["parrot_flow"])
        if flow.state_dim != task.skill_state_dim or flow.action_dim != task.action_dim:
            raise UserError(f"PARROT flow has (state, action) dims ({flow.state_dim}, {flow.action_dim}), task "
                            f"{task.name} needs ({task.skill_state_dim}, {task.action_dim})")
        wrapper = ParrotActions(env_fn(), flow, config.noise_margin)
        model = sac_backend.build_sac(config.backend, "MlpPolicy", wrapper, seed, config.net_arch,
                                      config.sac_kwargs())
        return ParrotAgent(model, wrapper)
