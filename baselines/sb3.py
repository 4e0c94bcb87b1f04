"""Flat baselines from Stable-Baselines3: ``ppo`` and ``sac`` on atomic actions, obs = observation ++ goal.

They learn from scratch on the downstream task, the "no skills" rows of the results tables. The agent
wraps an SB3 model behind the harness's agent interface; checkpoints hold state dicts and tensors only
(loadable with ``torch.load(weights_only=True)``), never SB3's pickled zip. A resumed run restarts the
current training episode (the env's mid-episode state is not checkpointed); SAC's replay buffer is kept, and so
is the part of a PPO rollout collected before an evaluation cut it (:class:`GridPPO`).
SAC's update can run on SBX instead (``backend=sbx``, :mod:`reskill_bench.baselines.sac_backend`).
"""

from __future__ import annotations

from collections.abc import Callable
import dataclasses
from dataclasses import asdict, dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger

from reskill_bench.baselines import sac_backend
from reskill_bench.methods import Method


def flat_obs(obs: dict) -> np.ndarray:
    return np.concatenate([obs["observation"], obs["desired_goal"]]).astype(np.float32)


class FlatGoalObs(gym.ObservationWrapper):
    """observation ++ desired_goal as one Box, for learners without goal-env support."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        n = env.observation_space["observation"].shape[0] + env.observation_space["desired_goal"].shape[0]
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float32)

    def observation(self, obs):
        return flat_obs(obs)


class _Progress(BaseCallback):
    def __init__(self, fn: Callable[[int], bool] | None, start: int):
        super().__init__()
        self.fn, self.start = fn, start

    def _on_step(self) -> bool:
        if self.fn is None or self.n_calls % 250:
            return True
        return bool(self.fn(self.model.num_timesteps))


class _PartialRollouts(RolloutBuffer):
    """SB3's rollout buffer, kept (not reset) while a rollout is only partly collected."""

    def reset(self) -> None:
        if self.full or self.pos == 0:
            super().reset()


class GridPPO(PPO):
    """SB3 PPO whose ``learn(n)`` stops after exactly ``n`` more env steps, mid-rollout if need be; the next
    call fills the same rollout on. So the runner evaluates it at the spec's grid (multiples of ``eval_every``)
    like every other method, while its updates still fall every ``n_steps`` env steps, where an uninterrupted
    run's do: the training is the same env step for env step."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, rollout_buffer_class=_PartialRollouts, **kwargs)

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
        done = 0 if rollout_buffer.full else rollout_buffer.pos  # steps of a rollout an earlier call began
        to_target = -(-(self._total_timesteps - self.num_timesteps) // env.num_envs)  # this learn()'s target
        complete = super().collect_rollouts(env, callback, rollout_buffer,
                                            min(n_rollout_steps - done, max(to_target, 1)))
        return complete and rollout_buffer.full  # a partial rollout ends learn() without an update


def _rng_state() -> dict[str, Any]:
    return {"torch": torch.get_rng_state(), "numpy": torch.from_numpy(
        np.frombuffer(np.random.get_state()[1].tobytes(), dtype=np.uint8).copy())}


_ROLLOUT_ARRAYS = ("observations", "actions", "rewards", "episode_starts", "values", "log_probs")


class SB3Agent:
    """An SB3 model behind the harness's agent interface."""

    def __init__(self, model, kind: str):
        self.model, self.kind = model, kind
        self._stats: dict[str, float] = {}
        # An in-memory logger: SB3's default one makes an empty /tmp/SB3-<time> directory at every learn()
        # even with nothing to write. The values it records (train/...) are still read back below.
        model.set_logger(Logger(folder=None, output_formats=[]))

    @property
    def env_steps(self) -> int:
        return int(self.model.num_timesteps)

    def learn(self, env_steps: int, callback: Callable[[int], bool] | None = None) -> None:
        start = self.model.num_timesteps
        # SB3's own PPO trains in whole rollouts, so it may run past `env_steps` by up to one rollout (the runner
        # reads `env_steps` back and reports the true count); GridPPO stops at `env_steps`.
        self.model.learn(env_steps, reset_num_timesteps=False, callback=_Progress(callback, start),
                         progress_bar=False)
        log = self.model.logger.name_to_value
        self._stats = {k.split("/")[-1]: float(v) for k, v in log.items() if k.startswith("train/")}

    def act(self, obs: dict, deterministic: bool = True) -> np.ndarray:
        action, _ = self.model.predict(flat_obs(obs), deterministic=deterministic)
        return action

    def reset_episode(self) -> None:
        pass

    def metrics(self) -> dict[str, float]:
        return dict(self._stats)

    # -- checkpoints: tensors and plain containers only ---------------------------------------------
    @property
    def _sbx(self) -> bool:
        return sac_backend.is_sbx(self.model)

    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        if self.kind == "ppo":
            return {"policy": self.model.policy.optimizer}
        opts = {"actor": self.model.actor.optimizer, "critic": self.model.critic.optimizer}
        if self.model.ent_coef_optimizer is not None:
            opts["ent_coef"] = self.model.ent_coef_optimizer
        return opts

    def _learner_state(self) -> dict[str, Any]:
        """The networks, optimizers and entropy coefficient: torch state dicts, or SBX's trees as tensors."""
        if self._sbx:
            return {"sbx": sac_backend.sbx_state(self.model)}
        state = {"policy": self.model.policy.state_dict(),
                 "optimizers": {k: o.state_dict() for k, o in self._optimizers().items()}}
        if self.kind != "ppo":
            ent = self.model.log_ent_coef
            state["log_ent_coef"] = ent.detach().clone() if ent is not None else None
        return state

    def _load_learner_state(self, state: dict[str, Any]) -> None:
        if self._sbx != ("sbx" in state):
            raise ValueError(f"checkpoint was written by the {'sbx' if 'sbx' in state else 'sb3'} SAC backend, "
                             f"this trial runs {'sbx' if self._sbx else 'sb3'}")
        if self._sbx:
            sac_backend.load_sbx_state(self.model, state["sbx"])
            return
        self.model.policy.load_state_dict(state["policy"])
        for k, o in self._optimizers().items():
            o.load_state_dict(state["optimizers"][k])
        if self.kind != "ppo" and state.get("log_ent_coef") is not None:
            with torch.no_grad():
                self.model.log_ent_coef.copy_(state["log_ent_coef"])

    def state_dict(self) -> dict[str, Any]:
        state = {
            **self._learner_state(),
            "num_timesteps": self.model.num_timesteps, "n_updates": self.model._n_updates,
            "episode_num": self.model._episode_num, "rng": _rng_state(),
        }
        if isinstance(self.model, GridPPO):  # the rollout a grid point cut, to be filled on after a resume
            buf = self.model.rollout_buffer
            n = 0 if buf.full else buf.pos
            state["rollout"] = {"pos": n, **{k: torch.from_numpy(np.ascontiguousarray(getattr(buf, k)[:n]))
                                             for k in _ROLLOUT_ARRAYS}}
        if self.kind == "sac":
            buf = self.model.replay_buffer
            n = buf.buffer_size if buf.full else buf.pos
            state["buffer"] = {"pos": buf.pos, "full": buf.full, **{
                k: torch.from_numpy(np.ascontiguousarray(getattr(buf, k)[:n])) for k in
                ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")}}
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self._load_learner_state(state)
        self.model.num_timesteps = int(state["num_timesteps"])
        self.model._n_updates = int(state["n_updates"])
        self.model._episode_num = int(state["episode_num"])
        torch.set_rng_state(state["rng"]["torch"])
        if isinstance(self.model, GridPPO):  # checkpoints from before GridPPO have no "rollout"
            buf, saved = self.model.rollout_buffer, state.get("rollout", {"pos": 0})
            RolloutBuffer.reset(buf)
            n = int(saved["pos"])
            for k in _ROLLOUT_ARRAYS if n else ():
                getattr(buf, k)[:n] = saved[k].numpy()
            buf.pos = n
        if self.kind == "sac":
            buf, saved = self.model.replay_buffer, state["buffer"]
            for k in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
                arr = saved[k].numpy()
                getattr(buf, k)[: len(arr)] = arr
            buf.pos, buf.full = int(saved["pos"]), bool(saved["full"])
        self.model._last_obs = None  # restart the training episode


@dataclass
class SB3PPOConfig:
    """SB3 PPO; defaults follow docs/methods.md's PPO (2 x 256 ReLU, clip 0.2, gamma 0.99, lr 3e-4, minibatch 64)."""

    learning_rate: float = 3e-4
    n_steps: int = 2048
    batch_size: int = 64
    n_epochs: int = 10
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    net_arch: list[int] = field(default_factory=lambda: [256, 256])


@dataclass
class SB3SACConfig:
    """SB3 SAC; docs/methods.md's SAC values (batch 256, gamma 0.99, tau 5e-3, lr 3e-4, 2 critics).

    ``backend``: which library runs it, ``sb3`` or ``sbx`` (:mod:`~reskill_bench.baselines.sac_backend`); left
    out of the trial's identity at its default, so trials from before the setting keep their hashes."""

    learning_rate: float = 3e-4
    buffer_size: int = 1_000_000
    batch_size: int = 256
    gamma: float = 0.99
    tau: float = 5e-3
    learning_starts: int = 5_000
    train_freq: int = 1
    gradient_steps: int = 1
    net_arch: list[int] = field(default_factory=lambda: [256, 256])
    backend: str = field(default="sb3", metadata={"hash": "omit-default"})

    def sac_kwargs(self) -> dict[str, Any]:
        """The SAC constructor's keyword arguments: every field of this class but the architecture and backend."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(SB3SACConfig)
                if f.name not in ("net_arch", "backend")}


class SB3PPO(Method):
    name = "ppo"
    description = "PPO from scratch on atomic actions (Stable-Baselines3), obs = observation ++ goal"
    config_class = SB3PPOConfig

    def check_config(self, config: SB3PPOConfig, task=None) -> None:
        from reskill_bench.errors import UserError

        super().check_config(config, task)
        for name in ("n_steps", "batch_size"):  # SB3 asserts both (a minibatch needs two samples)
            if getattr(config, name) < 2:
                raise UserError(f"method {self.name}: setting {name} must be >= 2, got {getattr(config, name)}")

    def build_agent(self, task, config: SB3PPOConfig, seed, artifacts, env_fn):
        kw = asdict(config)
        arch = kw.pop("net_arch")
        model = GridPPO("MlpPolicy", FlatGoalObs(env_fn()), seed=seed, device="cpu", verbose=0,
                        policy_kwargs={"net_arch": arch, "activation_fn": torch.nn.ReLU}, **kw)
        return SB3Agent(model, "ppo")


class SB3SAC(Method):
    name = "sac"
    description = ("SAC from scratch on atomic actions (Stable-Baselines3; SBX with backend=sbx), "
                   "obs = observation ++ goal")
    config_class = SB3SACConfig

    def check_config(self, config: SB3SACConfig, task=None) -> None:
        super().check_config(config, task)
        sac_backend.check_backend(self.name, config.backend)

    def build_agent(self, task, config: SB3SACConfig, seed, artifacts, env_fn):
        model = sac_backend.build_sac(config.backend, "MlpPolicy", FlatGoalObs(env_fn()), seed,
                                      config.net_arch, config.sac_kwargs())
        return SB3Agent(model, "sac")


# -- SAC + HER -------------------------------------------------------------------------------------
_HER_ARRAYS = ("actions", "rewards", "dones", "timeouts", "ep_start", "ep_length")


class HERAgent(SB3Agent):
    """SB3 SAC with a :class:`~stable_baselines3.HerReplayBuffer` on the goal-env dict observation.

    Checkpoints hold the HER buffer's arrays (observations and next observations per key, actions, rewards,
    dones, timeouts and the episode bookkeeping ``ep_start``/``ep_length``) as tensors, so a resumed run
    relabels from the same experience. The training episode in progress at the checkpoint is not resumed
    (the env state is not saved): its stored transitions are closed as a truncated episode (a timeout, so
    they still bootstrap), exactly as SB3's ``truncate_last_trajectory`` does, and HER samples from it.
    """

    def act(self, obs: dict, deterministic: bool = True) -> np.ndarray:
        action, _ = self.model.predict({k: obs[k] for k in ("observation", "achieved_goal", "desired_goal")},
                                       deterministic=deterministic)
        return action

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        buf = self.model.replay_buffer
        n = buf.buffer_size if buf.full else buf.pos
        t = lambda a: torch.from_numpy(np.ascontiguousarray(a[:n]))  # noqa: E731
        state["her_buffer"] = {
            "pos": buf.pos, "full": buf.full, "current_ep_start": torch.from_numpy(buf._current_ep_start.copy()),
            "observations": {k: t(v) for k, v in buf.observations.items()},
            "next_observations": {k: t(v) for k, v in buf.next_observations.items()},
            **{k: t(getattr(buf, k)) for k in _HER_ARRAYS},
        }
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if "her_buffer" not in state:
            raise ValueError("checkpoint has no HER replay buffer: it was not written by the sac-her method")
        super().load_state_dict(state)
        buf, saved = self.model.replay_buffer, state["her_buffer"]
        for key in ("observations", "next_observations"):
            for k, v in saved[key].items():
                getattr(buf, key)[k][: len(v)] = v.numpy()
        for k in _HER_ARRAYS:
            arr = saved[k].numpy()
            getattr(buf, k)[: len(arr)] = arr
        buf.pos, buf.full = int(saved["pos"]), bool(saved["full"])
        buf._current_ep_start = saved["current_ep_start"].numpy().copy()
        # The episode in progress at the checkpoint restarts: close its transitions as a truncated episode.
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            buf.truncate_last_trajectory()


@dataclass
class SACHERConfig(SB3SACConfig):
    """SB3 SAC + HER: the SAC values above, plus HER's relabelling (4 sampled goals, the 'future' strategy)."""

    n_sampled_goal: int = 4
    goal_selection_strategy: str = "future"  # future | final | episode


class SB3SACHER(Method):
    name = "sac-her"
    description = "SAC + hindsight experience replay (SB3 HerReplayBuffer) on the goal-env dict observation"
    config_class = SACHERConfig

    def check_config(self, config: SACHERConfig, task=None) -> None:
        from reskill_bench.errors import unknown_name

        super().check_config(config, task)
        sac_backend.check_backend(self.name, config.backend)
        if config.goal_selection_strategy not in ("future", "final", "episode"):
            raise unknown_name("goal_selection_strategy", config.goal_selection_strategy,
                               ("future", "final", "episode"))
        if task is not None and config.learning_starts < task.horizon:  # HER samples from finished episodes
            from reskill_bench.errors import UserError

            raise UserError(f"method {self.name}: setting learning_starts must be >= the task's horizon "
                            f"({task.horizon}): HER relabels finished episodes; got {config.learning_starts}")

    def build_agent(self, task, config: SACHERConfig, seed, artifacts, env_fn):
        from stable_baselines3 import HerReplayBuffer

        self.check_config(config)
        her = {"n_sampled_goal": config.n_sampled_goal, "goal_selection_strategy": config.goal_selection_strategy}
        env = env_fn()
        # HER relabels through env.compute_reward(achieved, desired, info) (vectorised in every task) and
        # only needs the goal keys; extra dict keys a task might add are dropped.
        keys = ("observation", "achieved_goal", "desired_goal")
        if set(env.observation_space.spaces) != set(keys):
            env = gym.wrappers.FilterObservation(env, list(keys))
        model = sac_backend.build_sac(config.backend, "MultiInputPolicy", env, seed, config.net_arch,
                                      config.sac_kwargs(), replay_buffer_class=HerReplayBuffer,
                                      replay_buffer_kwargs=her)
        return HERAgent(model, "sac-her")
