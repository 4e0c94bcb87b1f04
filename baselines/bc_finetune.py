"""``bc-finetune``: a flat policy behaviour-cloned on the demonstrations, then fine-tuned with RL.

The "demonstrations without skills" row: the same dataset ReSkill learns its skills from (the task's
``skills_from`` demonstration task, :func:`~reskill_bench.data.collect.demonstration_dataset`) trains a
flat policy by regression of the demonstrators' actions on the skill state (observation ++ desired goal of
the demonstration task). That policy is a store artifact (kind ``bc-policy``), shared by every seed and every
downstream task with the same demonstration task. It then initialises the actor of an SB3 learner, chosen by
``rl=sac|ppo``, which is fine-tuned on the downstream task.

Observation. The BC policy and the fine-tuned learner see the downstream task's ``skill_state(obs)``
projection, so their input matches the demonstrations on *every* downstream task: on Slippery Push and Table
Cleanup this is exactly observation ++ goal; on Pyramid Stack it drops the big block's 15 numbers (the policy
sees the big block only through the goal, which sits on its top, as the skill models do); on Complex Hook the
layout already equals the hook demonstrations'.

Architecture. The BC net is the SB3 actor's own: an MLP ``net_arch`` with ReLU, then a linear head. For SAC
the head is the actor's ``mu`` and the action is ``tanh(mu)``; for PPO the head is ``action_net`` (a Gaussian
mean, the env clips it). So BC trains with the output nonlinearity the fine-tuned policy will have (``tanh``
for SAC, none for PPO), and the two are separate artifacts. The exploration std is not cloned: it starts at
``exp(log_std_init)`` (the SAC ``log_std`` head gets zero weights and that bias). With SAC, the warm-up
transitions (``sac.learning_starts``) come from the BC policy instead of SB3's uniform random actions, so the
first experience the critic sees is the demonstrations' behaviour.

Measured (``experiments/specs/ladder-bc.yaml``, ladder rungs 10 and 11; 100 fixed-seed episodes at env step 0, the
default profile's 10,000 demonstrations, BC 40 epochs): the BC policy (``rl=sac``, tanh head) succeeds in 48 %
of ``fetch-place-multigoal``'s episodes, whose demonstrators succeed in 95-100 %, and in 27 % of
``fetch-slippery-push``'s, where SAC from scratch succeeds in none. The demonstrations run to the horizon with
the controllers holding the block, so the clone can learn to hold. ``experiments/bc_modes.py`` clones each
demonstrator alone: the push / pick-and-place mixture is not what caps it (docs/methods.md).

Settings: BC fields below (``bc_epochs=...``), ``sac.<field>`` / ``ppo.<field>`` for the RL learner (the
fields of the ``sac``/``ppo`` methods, e.g. ``sac.learning_starts=1000``); ``net_arch`` is shared by both.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from reskill_bench.baselines import sac_backend
from reskill_bench.baselines.sb3 import GridPPO, SB3Agent, SB3PPOConfig, SB3SACConfig
from reskill_bench.errors import UserError, close_matches, unknown_name
from reskill_bench.methods import ArtifactSettings, ArtifactSpec, Method
from reskill_bench.settings import check_setting_names, validate_settings

KIND = "bc-policy"
#: bump when the BC recipe's output changes for the same parameters
RECIPE_VERSION = 1
POLICY_FILE = "bc_policy.pt"
RL_ALGOS = ("sac", "ppo")


# -------------------------------------------------------------------------------------------------
# The BC policy and its training
# -------------------------------------------------------------------------------------------------
class BCPolicy(nn.Module):
    """MLP (ReLU) + linear head, laid out like SB3's actor so its weights load into one."""

    def __init__(self, obs_dim: int, action_dim: int, net_arch: list[int], squash: bool):
        super().__init__()
        layers: list[nn.Module] = []
        last = obs_dim
        for width in net_arch:
            layers += [nn.Linear(last, width), nn.ReLU()]
            last = width
        self.trunk = nn.Sequential(*layers)
        self.head = nn.Linear(last, action_dim)
        self.squash = squash
        self.obs_dim, self.action_dim, self.net_arch = obs_dim, action_dim, list(net_arch)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        out = self.head(self.trunk(obs))
        return torch.tanh(out) if self.squash else out


def bc_pairs(dataset, episode_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(skill state at t, action at t) for every step of the given episodes."""
    states, actions = [], []
    for i in episode_ids:
        ep = dataset.episodes[int(i)]
        states.append(ep.skill_states()[: len(ep)])
        actions.append(ep.actions)
    if not states:
        raise UserError("the demonstration dataset has no usable episodes for behaviour cloning")
    return np.concatenate(states).astype(np.float32), np.concatenate(actions).astype(np.float32)


@dataclass
class BCConfig:
    """Behaviour cloning: MSE regression of the demonstrators' actions, Adam, episode-level validation split."""

    epochs: int = 50
    lr: float = 1e-3
    batch_size: int = 256
    val_fraction: float = 0.1
    successful_only: bool = True  # clone the demonstrations that worked (the dataset keeps the failures)
    seed: int = 0


def train_bc(dataset, net_arch: list[int], squash: bool, config: BCConfig,
             on_epoch=None) -> tuple[BCPolicy, list[dict[str, float]]]:
    """Train a :class:`BCPolicy` on ``dataset``; returns it and one row per epoch (train/val MSE), epoch 0
    being the untrained policy."""
    from reskill_bench.data.dataset import split_episodes

    keep = np.array([i for i, e in enumerate(dataset.episodes) if e.succeeded or not config.successful_only],
                    dtype=np.int64)
    if len(keep) == 0:
        raise UserError("the demonstration dataset has no successful episodes to clone")
    tr, va = split_episodes(len(keep), config.val_fraction, config.seed)
    xs, ys = bc_pairs(dataset, keep[tr])
    # Actions at the box's edge: a tanh output can only approach them, so clip the targets just inside.
    ys = np.clip(ys, -0.999, 0.999) if squash else ys
    xv, yv = bc_pairs(dataset, keep[va]) if len(va) else (xs[:0], ys[:0])
    gen = torch.Generator().manual_seed(config.seed)
    torch.manual_seed(config.seed)
    policy = BCPolicy(xs.shape[1], ys.shape[1], net_arch, squash)
    opt = torch.optim.Adam(policy.parameters(), lr=config.lr)
    x, y = torch.from_numpy(xs), torch.from_numpy(ys)
    x_val, y_val = torch.from_numpy(xv), torch.from_numpy(np.clip(yv, -0.999, 0.999) if squash else yv)
    def mse(xx, yy) -> float:
        with torch.no_grad():
            return float(((policy(xx) - yy) ** 2).mean()) if len(xx) else float("nan")

    # epoch 0: the untrained policy, the level the loss falls from
    history: list[dict[str, float]] = [{"epoch": 0, "train_mse": mse(x, y), "val_mse": mse(x_val, y_val)}]
    if on_epoch:
        on_epoch(history[0])
    for epoch in range(1, config.epochs + 1):
        policy.train()
        perm = torch.randperm(len(x), generator=gen)
        total = 0.0
        for start in range(0, len(x), config.batch_size):
            idx = perm[start:start + config.batch_size]
            loss = ((policy(x[idx]) - y[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        row = {"epoch": epoch, "train_mse": total / len(x), "val_mse": mse(x_val, y_val)}
        history.append(row)
        if on_epoch:
            on_epoch(row)
    policy.eval()
    return policy, history


def build_bc_policy(out_dir: Path, dataset_path: Path, net_arch: list[int], squash: bool,
                    config: BCConfig) -> dict[str, Any]:
    """Artifact builder: train on the dataset and write ``bc_policy.pt`` and ``metrics.csv``."""
    from reskill_bench.data.dataset import load_dataset
    from reskill_bench.io import atomic_write_bytes, atomic_write_csv

    ds = load_dataset(dataset_path)
    t0 = time.perf_counter()
    rows: list[dict[str, float]] = []

    def on_epoch(row):
        rows.append(row)
        atomic_write_csv(out_dir / "metrics.csv", rows, first=["epoch"])

    policy, history = train_bc(ds, net_arch, squash, config, on_epoch)
    import io

    buf = io.BytesIO()
    torch.save({"state_dict": policy.state_dict(), "obs_dim": policy.obs_dim, "action_dim": policy.action_dim,
                "net_arch": policy.net_arch, "squash": squash}, buf)
    atomic_write_bytes(out_dir / POLICY_FILE, buf.getvalue())
    last = history[-1]
    return {"epochs": config.epochs, "train_mse": last["train_mse"], "val_mse": last["val_mse"],
            "untrained_train_mse": history[0]["train_mse"],
            "train_s": round(time.perf_counter() - t0, 2)}


def load_bc_policy(path: str | Path) -> BCPolicy:
    """A trained :class:`BCPolicy` from an artifact directory or its ``bc_policy.pt``."""
    p = Path(path)
    p = p / POLICY_FILE if p.is_dir() else p
    try:
        blob = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001
        raise UserError(f"cannot read BC policy {p}: {type(exc).__name__}: {str(exc).splitlines()[0][:120]}") from None
    policy = BCPolicy(int(blob["obs_dim"]), int(blob["action_dim"]), list(blob["net_arch"]), bool(blob["squash"]))
    policy.load_state_dict(blob["state_dict"])
    return policy.eval()


# -------------------------------------------------------------------------------------------------
# Fine-tuning
# -------------------------------------------------------------------------------------------------
class SkillStateObs(gym.ObservationWrapper):
    """The task's ``skill_state(obs)`` projection as one Box: the demonstrations' input layout."""

    def __init__(self, env: gym.Env, dim: int):
        super().__init__(env)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (dim,), np.float32)

    def observation(self, obs):
        return self.env.unwrapped.skill_state(obs).astype(np.float32)


def load_into_sb3(model, policy: BCPolicy, rl: str, log_std_init: float) -> None:
    """Copy the BC weights into the SB3 (or SBX) actor (same layout: trunk -> latent layers, head -> mean)."""
    trunk = {k.split(".", 1)[1]: v for k, v in policy.state_dict().items() if k.startswith("trunk.")}
    head = {k.split(".", 1)[1]: v for k, v in policy.state_dict().items() if k.startswith("head.")}
    if rl == "sac" and sac_backend.is_sbx(model):
        linears = [m for m in policy.trunk if isinstance(m, torch.nn.Linear)]
        sac_backend.load_actor_mlp(model, [(m.weight.detach(), m.bias.detach()) for m in linears],
                                   (policy.head.weight.detach(), policy.head.bias.detach()), log_std_init)
    elif rl == "sac":
        model.actor.latent_pi.load_state_dict(trunk)
        model.actor.mu.load_state_dict(head)
        with torch.no_grad():
            model.actor.log_std.weight.zero_()
            model.actor.log_std.bias.fill_(log_std_init)
    else:
        model.policy.mlp_extractor.policy_net.load_state_dict(trunk)
        model.policy.action_net.load_state_dict(head)
        with torch.no_grad():
            model.policy.log_std.fill_(log_std_init)


class BCAgent(SB3Agent):
    """The fine-tuned SB3 learner; acts on the skill-state projection of the observation."""

    def __init__(self, model, kind: str, project):
        super().__init__(model, kind)
        self.project = project

    def act(self, obs: dict, deterministic: bool = True) -> np.ndarray:
        action, _ = self.model.predict(self.project(obs).astype(np.float32), deterministic=deterministic)
        return action


@dataclass
class BCFinetuneSettings:
    """What is not the RL learner's: which learner, the shared architecture, BC training, initial std."""

    rl: str = "sac"
    net_arch: list[int] = field(default_factory=lambda: [256, 256])
    # Its own epochs, never the artifact profile's skill_epochs: the 8 that suit the skill model left the clone
    # at 0.17 of fetch-place-multigoal against 0.48 at 40 (experiments/bc_modes.py, docs/methods.md).
    bc_epochs: int = 40
    bc_lr: float = 1e-3
    bc_batch_size: int = 256
    log_std_init: float = -1.0  # exploration std exp(-1) = 0.37 around the cloned mean


@dataclass(frozen=True)
class BCFinetuneConfig:
    method: BCFinetuneSettings
    rl_config: SB3SACConfig | SB3PPOConfig


class BCFinetune(Method):
    name = "bc-finetune"
    description = "flat policy behaviour-cloned on the demonstrations, then fine-tuned with RL (rl=sac|ppo)"
    requires = ("dataset", KIND)

    def make_config(self, overrides: Mapping[str, Any] | None = None, task: str | None = None) -> BCFinetuneConfig:
        overrides = dict(overrides or {})
        mine = {k: v for k, v in overrides.items() if "." not in k}
        check_setting_names(self.name, mine, {f.name for f in dataclasses.fields(BCFinetuneSettings)},
                            also=", sac.<field>, ppo.<field>")
        settings = validate_settings(self.name, BCFinetuneSettings, mine)
        if settings.rl not in RL_ALGOS:
            raise unknown_name(f"rl of method {self.name}", settings.rl, RL_ALGOS)
        rl_cls = SB3SACConfig if settings.rl == "sac" else SB3PPOConfig
        rl_over = {}
        for key, value in overrides.items():
            if "." not in key:
                continue
            prefix, _, sub = key.partition(".")
            if prefix not in RL_ALGOS:
                raise UserError(f"method {self.name}: setting {key!r} must start with sac. or ppo.")
            if prefix != settings.rl:
                raise UserError(f"method {self.name}: {key!r} sets the {prefix} learner but rl={settings.rl}")
            if sub == "net_arch":
                raise UserError(f"method {self.name}: set net_arch (shared by BC and {prefix}), not {key}")
            fields = {f.name for f in dataclasses.fields(rl_cls)}
            if sub not in fields:
                hint = close_matches(sub, fields)
                raise UserError(f"method {self.name} has no setting {key!r}"
                                + (f"; did you mean {', '.join(prefix + '.' + h for h in hint)}?" if hint else ""))
            rl_over[sub] = value
        rl_over["net_arch"] = list(settings.net_arch)
        return BCFinetuneConfig(method=settings, rl_config=validate_settings(self.name, rl_cls, rl_over))

    def check_config(self, config: BCFinetuneConfig, task=None) -> None:
        super().check_config(config, task)
        if isinstance(config.rl_config, SB3SACConfig):
            sac_backend.check_backend(self.name, config.rl_config.backend)

    @staticmethod
    def bc_config(config: BCFinetuneConfig, settings: ArtifactSettings) -> BCConfig:
        m = config.method
        return BCConfig(epochs=m.bc_epochs, lr=m.bc_lr, batch_size=m.bc_batch_size, seed=settings.seed)

    def artifacts(self, task, config: BCFinetuneConfig, settings: ArtifactSettings) -> dict[str, ArtifactSpec]:
        from reskill_bench.data.collect import demonstration_dataset

        dataset = demonstration_dataset(task, settings, purpose="clone behaviour from")
        bc = self.bc_config(config, settings)
        arch, squash = list(config.method.net_arch), config.method.rl == "sac"
        policy = ArtifactSpec(
            kind=KIND, params={"recipe_version": RECIPE_VERSION, "net_arch": arch, "squash": squash,
                               "bc": asdict(bc)},
            deps={"dataset": dataset},
            build=lambda out, deps: build_bc_policy(out, Path(deps["dataset"]), arch, squash, bc),
        )
        return {"dataset": dataset.recorded(), "bc_policy": policy}

    def build_agent(self, task, config: BCFinetuneConfig, seed, artifacts, env_fn):
        policy = load_bc_policy(artifacts["bc_policy"])
        if policy.obs_dim != task.skill_state_dim:
            raise UserError(f"BC policy has input dim {policy.obs_dim}, task {task.name}'s skill state has "
                            f"{task.skill_state_dim}")
        env = SkillStateObs(env_fn(), task.skill_state_dim)
        rl = config.method.rl
        kw = asdict(config.rl_config)
        arch = kw.pop("net_arch")
        if rl == "sac":
            # warm-up from the cloned policy, not uniform random actions
            model = sac_backend.build_sac(config.rl_config.backend, "MlpPolicy", env, seed, arch,
                                          config.rl_config.sac_kwargs(), warmup_from_policy=True)
        else:
            model = GridPPO("MlpPolicy", env, seed=seed, device="cpu", verbose=0,
                        policy_kwargs={"net_arch": arch, "activation_fn": torch.nn.ReLU}, **kw)
        load_into_sb3(model, policy, rl, config.method.log_std_init)
        return BCAgent(model, rl, env.unwrapped.skill_state)

