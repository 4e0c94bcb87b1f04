"""What every skill-executing agent shares: episodes, the learn loop, counters, and exact resume.

ReSkill (``reskill_bench.reskill.agent``) and SPiRL (``reskill_bench.baselines.spirl``) both train on one env,
execute H-step skills and must resume exactly from a checkpoint. This base owns the parts that are the same:

- training episode ``i`` is reset with a seed derived from (seed, i), so resuming needs no env RNG state;
- ``learn`` steps ``_step()`` (the subclass's one env step) and calls the runner's callback every
  ``config.callback_interval`` env steps;
- integer counters (``COUNTERS``), the last 20 training episodes' returns and successes, env steps/s;
- the open skill, one :class:`OpenSkill` dataclass that serialises itself;
- checkpoints: ``state_dict`` records the format, config, seed, counters, recent statistics, the episode's
  seed, executed actions and last observation, the open skill, plus the subclass's learners
  (``_learner_state``). ``load_state_dict`` refuses another format, config or seed, restores the learners,
  then resets the env with the episode's seed, replays the actions and checks that the replay reproduces
  the saved observation (MuJoCo is deterministic; a mismatch means the env differs).
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch

RECENT_EPISODES = 20


@dataclass
class OpenSkill:
    """The skill being executed: ``t`` steps done (0: none open, a new one starts at the next step), its first
    state as the policies saw it, its latent and its reward so far. Subclasses add their own fields; every
    field is saved, arrays as tensors."""

    t: int = 0
    s0_in: np.ndarray | None = None
    z: np.ndarray | None = None
    reward: float = 0.0

    def state_dict(self) -> dict[str, Any]:
        if self.t == 0:
            return {"t": 0}
        return {f.name: torch.from_numpy(np.array(v, copy=True)) if isinstance(v := getattr(self, f.name), np.ndarray)
                else v for f in dataclasses.fields(self)}

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> OpenSkill:
        values = {k: v.numpy().copy() if isinstance(v, torch.Tensor) else v for k, v in state.items()}
        return cls(**values)


def episode_seed(seed: int, episode: int, salt: int) -> int:
    """The reset seed of training episode ``episode``: a pure function of (seed, episode)."""
    return int(np.random.SeedSequence([seed, episode, salt]).generate_state(1)[0])


def _obs_record(obs: dict) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(np.array(v, copy=True)) for k, v in obs.items()}


class SkillAgent:
    """Base of the skill agents (see the module docstring). Subclasses set the class constants, call
    ``_init_episodes()`` at the end of ``__init__``, and implement ``_step``, ``_observe``,
    ``_learner_state`` and ``_load_learner_state``."""

    #: how messages name the agent ("ReSkill agent")
    AGENT_NAME: ClassVar[str] = "skill agent"
    STATE_FORMAT: ClassVar[str] = ""
    STATE_VERSION: ClassVar[int] = 1
    #: mixed into each training episode's reset seed (kept per method, so its episodes never change)
    EPISODE_SALT: ClassVar[int] = 0
    #: integer attributes saved and restored with the checkpoint
    COUNTERS: ClassVar[tuple[str, ...]] = ("env_steps", "episodes")
    SKILL_CLASS: ClassVar[type[OpenSkill]] = OpenSkill

    config: Any
    seed: int
    env: Any
    da: int

    def _init_episodes(self) -> None:
        self.env_steps = 0
        self.episodes = 0
        self._ep_returns: deque[float] = deque(maxlen=RECENT_EPISODES)
        self._ep_success: deque[float] = deque(maxlen=RECENT_EPISODES)
        self._sps = float("nan")
        self.skill = self.SKILL_CLASS()
        self._eval_t = 0
        self._eval_z: np.ndarray | None = None
        self._start_episode()

    # -- subclass hooks ------------------------------------------------------------------------------
    def _step(self) -> None:
        """One training env step (a new skill starts when ``self.skill.t == 0``)."""
        raise NotImplementedError

    def _observe(self, obs: dict) -> None:
        """Take in a new training observation (update running statistics, compute the policies' view)."""
        raise NotImplementedError

    def _view(self, obs: dict) -> None:
        """The policies' view of a restored observation, without updating statistics (default: observe)."""
        self._observe(obs)

    def _learner_state(self) -> dict[str, Any]:
        raise NotImplementedError

    def _load_learner_state(self, state: dict[str, Any]) -> None:
        raise NotImplementedError

    # -- episodes ------------------------------------------------------------------------------------
    def _start_episode(self) -> None:
        self._ep_seed = episode_seed(self.seed, self.episodes, self.EPISODE_SALT)
        obs, _ = self.env.reset(seed=self._ep_seed)
        self._ep_actions: list[np.ndarray] = []
        self._ep_return = 0.0
        self._obs = obs
        self._observe(obs)

    def _env_step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        """Step the training env and book the step (counters, the episode's actions and return)."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        reward = float(reward)
        self._ep_actions.append(action)
        self._ep_return += reward
        self.env_steps += 1
        self._obs = obs
        return obs, reward, terminated, truncated, info

    def _end_episode(self, info: dict) -> None:
        self._ep_returns.append(self._ep_return)
        self._ep_success.append(float(info.get("is_success", False)))
        self.episodes += 1
        self._start_episode()

    # -- training ------------------------------------------------------------------------------------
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

    def reset_episode(self) -> None:
        self._eval_t, self._eval_z = 0, None

    def recent_metrics(self) -> dict[str, float]:
        return {"env_steps": float(self.env_steps), "episodes": float(self.episodes), "steps_per_s": self._sps,
                "train_return_mean": float(np.mean(self._ep_returns)) if self._ep_returns else float("nan"),
                "train_success_rate": float(np.mean(self._ep_success)) if self._ep_success else float("nan")}

    # -- checkpoints ---------------------------------------------------------------------------------
    def _config_record(self) -> dict[str, Any]:
        return dataclasses.asdict(self.config)

    def state_dict(self) -> dict[str, Any]:
        acts = np.stack(self._ep_actions) if self._ep_actions else np.zeros((0, self.da), np.float32)
        return {
            "format": self.STATE_FORMAT, "version": self.STATE_VERSION,
            "config": self._config_record(), "seed": self.seed,
            "counters": {name: int(getattr(self, name)) for name in self.COUNTERS},
            "recent": {"returns": list(self._ep_returns), "success": list(self._ep_success)},
            "episode": {"seed": self._ep_seed, "actions": torch.from_numpy(acts), "return": self._ep_return,
                        "obs": _obs_record(self._obs)},
            "skill": self.skill.state_dict(),
            **self._learner_state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        kind = self.AGENT_NAME
        if state.get("format") != self.STATE_FORMAT or state.get("version") != self.STATE_VERSION:
            raise ValueError(f"not a {kind} state (format {state.get('format')!r}, version {state.get('version')!r}; "
                             f"this agent reads {self.STATE_FORMAT!r} version {self.STATE_VERSION})")
        mine = self._config_record()
        if state["config"] != mine:
            diff = sorted(k for k in set(state["config"]) | set(mine) if state["config"].get(k) != mine.get(k))
            raise ValueError(f"the saved {kind} was trained with a different config (fields: {', '.join(diff)})")
        if int(state["seed"]) != self.seed:
            raise ValueError(f"the saved {kind} has seed {state['seed']}, this one {self.seed}")
        self._load_learner_state(state)
        for name in self.COUNTERS:
            setattr(self, name, int(state["counters"][name]))
        self._ep_returns = deque((float(x) for x in state["recent"]["returns"]), maxlen=RECENT_EPISODES)
        self._ep_success = deque((float(x) for x in state["recent"]["success"]), maxlen=RECENT_EPISODES)
        self._restore_episode(state["episode"])
        self.skill = self.SKILL_CLASS.from_state(state["skill"])

    def _restore_episode(self, ep: dict[str, Any]) -> None:
        """Reset with the episode's seed, replay its executed actions, check the observation is the saved one."""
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
        self._obs = obs
        self._view(obs)
