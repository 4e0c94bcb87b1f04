"""``hac``: Hierarchical Actor-Critic (Levy et al., ICLR 2019) with two levels of goal-conditioned DDPG.

The hierarchy (docs/methods.md, "HAC"):

- **Level 1** sees (observation, end goal) and outputs a *subgoal* in the subgoal space: the gripper and
  object positions, ``observation[:6]``, bounded to the table region (a box over the task's table, z from
  the table top to 0.4 m above it; ``tanh``-scaled). Its end goal is the task's ``desired_goal``; whether a
  state reaches it is the task's own success test ``env.unwrapped.goal_reached(achieved_goal, goal)``.
- **Level 0** sees (observation, subgoal) and outputs the 4-d action. It gets at most ``H`` env steps per
  subgoal; it *reaches* a subgoal when every coordinate of ``observation[:6]`` is within
  ``subgoal_threshold`` (default 5 cm, per coordinate) of it.
- ``H`` (default ``auto``): the smallest H with H^2 >= the episode length, so two levels span an episode:
  8 for the 50-step tasks (7^2 = 49 falls one step short; ``H=7`` may be set), 10 for the 100-step tasks.
  The env's time limit ends the episode; level 1 keeps proposing subgoals until then.

Transitions (rewards -1 / 0, 0 and terminal when the level's goal is reached):

- **hindsight action**: level 1 stores the subgoal level 0 actually achieved (``observation[:6]`` of the
  state reached) in place of a missed subgoal, so its experience is as if level 0 were optimal;
- **hindsight goal**: every transition of either level is also stored with 3 replay goals taken from the
  states reached later in the same run (level 0: the same subgoal attempt; level 1: the same episode), one
  of them always the final one, and the reward recomputed for that goal;
- **subgoal testing**: with probability 0.3 a subgoal is *tested*: level 0 acts greedily (no noise, no
  random actions) for it; a tested subgoal that is missed gives level 1 a penalty transition (the proposed
  subgoal, reward -H, terminal: its value target is -H with no bootstrap).

Learners: DDPG per level without target networks (as the original; the critic is bounded instead): actor
and critic are 3 x 64 ReLU MLPs; Q lies in [-H, 0], kept there by clipping the critic's targets (the original
bounds the output with ``-H * sigmoid(.)``, ``critic_bound=sigmoid``, which saturates here); gamma
0.98, Adam lr 1e-3, batch 1024, 40 updates per level after each episode. Exploration: with probability 0.2
a uniform random action/subgoal, else the actor's output plus Gaussian noise (0.1 of the half-range).

Checkpoints hold the nets, optimisers, both replay buffers (filled part), the RNG state and counters. The
training episode in progress at a checkpoint is restarted on resume (the env state is not saved); its
completed subgoal attempts are already in level 0's buffer.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from reskill_bench.agents.nets import mlp
from reskill_bench.agents.replay import ReplayBuffer
from reskill_bench.errors import UserError
from reskill_bench.methods import Method

SUBGOAL_DIM = 6  # gripper xyz ++ object xyz: observation[:6] in every Fetch task's layout with an object
STOCK_TABLE = ((1.3, 0.75, 0.2), (0.25, 0.35, 0.2))  # FetchPush-v4's table (centre, half-size)


def subgoal_dim(env) -> int:
    """Size of the subgoal space: gripper xyz, plus the object's xyz when the task has one (FetchReach has
    none: its ``observation[3:6]`` are finger and velocity readings, not a position)."""
    return SUBGOAL_DIM if getattr(env.unwrapped, "has_object", True) else 3


def subgoal_of(observation: np.ndarray, dim: int = SUBGOAL_DIM) -> np.ndarray:
    """The subgoal-space projection of an observation (or a batch): gripper (and object) positions."""
    return observation[..., :dim]


def subgoal_bounds(env) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of the subgoal space: the table's footprint, z from its top to 0.4 m above, for the
    gripper and (when there is one) the object."""
    centre, half = getattr(env.unwrapped, "table", None) or STOCK_TABLE
    top = centre[2] + half[2]
    low = np.array([centre[0] - half[0], centre[1] - half[1], top])
    high = np.array([centre[0] + half[0], centre[1] + half[1], top + 0.4])
    reps = subgoal_dim(env) // 3
    return np.tile(low, reps).astype(np.float32), np.tile(high, reps).astype(np.float32)


# -------------------------------------------------------------------------------------------------
# Replay buffer and the transitions HAC stores
# -------------------------------------------------------------------------------------------------
FIELDS = ("obs", "goal", "action", "reward", "next_obs", "done")


def replay_buffer(capacity: int, obs_dim: int, goal_dim: int, action_dim: int) -> ReplayBuffer:
    """A level's ring buffer of goal-conditioned transitions (obs, goal, action, reward, next_obs, done)."""
    dims = {"obs": obs_dim, "goal": goal_dim, "action": action_dim, "reward": 1, "next_obs": obs_dim, "done": 1}
    return ReplayBuffer(capacity, {k: (dims[k],) for k in FIELDS})


def _stack(rows: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    return {k: np.asarray([np.reshape(r[k], -1) for r in rows], np.float32) for k in FIELDS}


def hindsight_goal_indices(t: int, n_steps: int, n_goals: int, rng: np.random.Generator) -> list[int]:
    """Replay-goal indices for step ``t`` of a run of ``n_steps`` states reached: the final one, then
    ``n_goals - 1`` drawn uniformly from the states reached at step t or later."""
    return [n_steps - 1] + [int(rng.integers(t, n_steps)) for _ in range(n_goals - 1)]


def low_level_transitions(obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray, subgoal: np.ndarray,
                          threshold: float, n_goals: int, rng: np.random.Generator) -> list[dict[str, Any]]:
    """Level 0's transitions of one subgoal attempt: each step with the subgoal, then with ``n_goals``
    hindsight goals (subgoal-space states reached later in the attempt), rewards recomputed."""
    reached = subgoal_of(next_obs, len(subgoal))
    rows = []

    def row(t, goal):
        hit = bool(np.all(np.abs(reached[t] - goal) < threshold))
        return {"obs": obs[t], "goal": goal, "action": actions[t], "reward": 0.0 if hit else -1.0,
                "next_obs": next_obs[t], "done": float(hit)}

    for t in range(len(actions)):
        rows.append(row(t, subgoal))
        rows.extend(row(t, reached[i]) for i in hindsight_goal_indices(t, len(actions), n_goals, rng))
    return rows


def high_level_transitions(steps: list[dict[str, Any]], goal: np.ndarray, goal_reached: Callable,
                           n_goals: int, rng: np.random.Generator) -> list[dict[str, Any]]:
    """Level 1's transitions of one episode from its subgoal steps.

    Each step is ``{obs, subgoal, next_obs, next_achieved, reached_subgoal}``. The action stored is the
    *hindsight action*: the proposed subgoal if level 0 reached it, else the subgoal-space state it reached.
    Each is stored with the episode's goal and with ``n_goals`` hindsight goals (``achieved_goal`` of later
    steps, one the final), rewards by the task's success test ``goal_reached(achieved, goal)``.
    """
    rows = []
    achieved = np.asarray([s["next_achieved"] for s in steps])

    def row(t, g):
        s = steps[t]
        hit = bool(goal_reached(achieved[t], g))
        action = s["subgoal"] if s["reached_subgoal"] else subgoal_of(s["next_obs"], len(s["subgoal"]))
        return {"obs": s["obs"], "goal": g, "action": action, "reward": 0.0 if hit else -1.0,
                "next_obs": s["next_obs"], "done": float(hit)}

    for t in range(len(steps)):
        rows.append(row(t, goal))
        rows.extend(row(t, achieved[i]) for i in hindsight_goal_indices(t, len(steps), n_goals, rng))
    return rows


def penalty_transition(obs, subgoal, next_obs, goal, H: int) -> dict[str, Any]:
    """Subgoal testing: a tested subgoal level 0 missed is worth -H to level 1 (terminal, no bootstrap)."""
    return {"obs": obs, "goal": goal, "action": subgoal, "reward": -float(H), "next_obs": next_obs, "done": 1.0}


# -------------------------------------------------------------------------------------------------
# One level: goal-conditioned DDPG with a bounded critic
# -------------------------------------------------------------------------------------------------
class Level(nn.Module):
    """DDPG for one level: actor (obs, goal) -> tanh-bounded action; critic (obs, goal, action) in [-H, 0]."""

    def __init__(self, obs_dim: int, goal_dim: int, action_low: np.ndarray, action_high: np.ndarray, H: int,
                 config: HACConfig):
        super().__init__()
        action_dim = len(action_low)
        hidden = [config.hidden] * config.layers
        self.actor = mlp([obs_dim + goal_dim, *hidden, action_dim])
        self.critic = mlp([obs_dim + goal_dim + action_dim, *hidden, 1])
        self.register_buffer("a_centre", torch.as_tensor((action_high + action_low) / 2, dtype=torch.float32))
        self.register_buffer("a_half", torch.as_tensor((action_high - action_low) / 2, dtype=torch.float32))
        self.H, self.gamma, self.critic_bound = H, config.gamma, config.critic_bound
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=config.lr)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=config.lr)

    def pi(self, obs: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        return self.a_centre + self.a_half * torch.tanh(self.actor(torch.cat([obs, goal], -1)))

    def q(self, obs: torch.Tensor, goal: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        x = self.critic(torch.cat([obs, goal, action], -1))
        # Q of a -1-per-step reward over at most H steps lies in [-H, 0]. The original bounds the critic's
        # output with -H * sigmoid; "clipped" bounds the targets instead (see HACConfig.critic_bound).
        return -self.H * torch.sigmoid(x) if self.critic_bound == "sigmoid" else x

    @torch.no_grad()
    def target(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """The critic's regression target r + gamma (1 - done) Q(s', pi(s')), in [-H, 0]."""
        next_q = self.q(batch["next_obs"], batch["goal"], self.pi(batch["next_obs"], batch["goal"]))
        target = batch["reward"] + self.gamma * (1.0 - batch["done"]) * next_q
        return target.clamp(-float(self.H), 0.0) if self.critic_bound == "clipped" else target

    def update(self, batch: dict[str, torch.Tensor]) -> tuple[float, float]:
        target = self.target(batch)
        critic_loss = ((self.q(batch["obs"], batch["goal"], batch["action"]) - target) ** 2).mean()
        self.critic_opt.zero_grad()
        critic_loss.backward()
        self.critic_opt.step()
        actor_loss = -self.q(batch["obs"], batch["goal"], self.pi(batch["obs"], batch["goal"])).mean()
        self.actor_opt.zero_grad()
        actor_loss.backward()
        self.actor_opt.step()
        return float(critic_loss.detach()), float(actor_loss.detach())


# -------------------------------------------------------------------------------------------------
# The agent
# -------------------------------------------------------------------------------------------------
@dataclass
class HACConfig:
    """HAC's values (docs/methods.md); ``H=0`` means auto (the smallest H with H^2 >= the episode length)."""

    H: int = 0
    gamma: float = 0.98
    lr: float = 1e-3
    batch_size: int = 1024
    updates_per_episode: int = 40  # per level
    hidden: int = 64
    layers: int = 3
    subgoal_test_prob: float = 0.3
    n_hindsight_goals: int = 3
    subgoal_threshold: float = 0.05  # metres, per coordinate of (gripper xyz, object xyz)
    random_action_prob: float = 0.2
    action_noise: float = 0.1  # Gaussian std, as a fraction of the action half-range
    subgoal_noise: float = 0.1  # Gaussian std, as a fraction of the subgoal half-range
    buffer_size: int = 1_000_000  # per level
    #: how Q is kept in [-H, 0]: "sigmoid" = the original's -H * sigmoid(critic output); "clipped" = a linear
    #: output trained on targets clipped to [-H, 0] (as HER implementations clip returns). The sigmoid
    #: saturated on the ladder's FetchReach rung: every transition that reaches its goal has target 0, which a
    #: sigmoid only reaches at -inf, so the output is driven into the flat tail, where it and the actor get no
    #: gradient (low-level actor loss 1e-27, critic loss stuck at exact fractions of 1/512: predictions of
    #: exactly 0 against targets of -1 or 0), and success stayed 0.0 for 40k env steps on both seeds.
    critic_bound: str = "clipped"


def auto_H(horizon: int) -> int:
    return max(2, math.ceil(math.sqrt(horizon) - 1e-9))


class HACAgent:
    """Two-level HAC on one training env (see the module docstring)."""

    def __init__(self, env, config: HACConfig, seed: int, horizon: int):
        self.env, self.config, self.seed = env, config, seed
        self.H = config.H or auto_H(horizon)
        obs_space = env.observation_space
        self.obs_dim = obs_space["observation"].shape[0]
        goal_dim = obs_space["desired_goal"].shape[0]
        act = env.action_space
        self.sub_low, self.sub_high = subgoal_bounds(env)
        self.sub_dim = subgoal_dim(env)
        torch.manual_seed(seed)
        self.low = Level(self.obs_dim, self.sub_dim, act.low.astype(np.float32), act.high.astype(np.float32),
                         self.H, config)
        self.high = Level(self.obs_dim, goal_dim, self.sub_low, self.sub_high, self.H, config)
        self.buffers = [replay_buffer(config.buffer_size, self.obs_dim, self.sub_dim, act.shape[0]),
                        replay_buffer(config.buffer_size, self.obs_dim, goal_dim, self.sub_dim)]
        self.rng = np.random.default_rng(seed)
        self.env_steps, self.episodes, self.updates = 0, 0, 0
        self._rollout: Generator[None, None, None] | None = None
        self._stats: dict[str, float] = {}
        self._eval: dict[str, Any] = {}

    # -- acting ----------------------------------------------------------------------------------
    def _policy(self, level: Level, obs: np.ndarray, goal: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return level.pi(torch.as_tensor(obs, dtype=torch.float32)[None],
                            torch.as_tensor(goal, dtype=torch.float32)[None])[0].numpy()

    def _explore(self, level: Level, obs, goal, low, high, noise: float) -> np.ndarray:
        if self.rng.random() < self.config.random_action_prob:
            return self.rng.uniform(low, high).astype(np.float32)
        a = self._policy(level, obs, goal)
        a = a + self.rng.normal(0.0, noise * (high - low) / 2)
        return np.clip(a, low, high).astype(np.float32)

    def reached(self, observation: np.ndarray, subgoal: np.ndarray) -> bool:
        return bool(np.all(np.abs(subgoal_of(observation, self.sub_dim) - subgoal) < self.config.subgoal_threshold))

    def reset_episode(self) -> None:
        self._eval = {"subgoal": None, "t": 0}

    def act(self, obs: dict, deterministic: bool = True) -> np.ndarray:
        """Greedy hierarchical action for an evaluation env: a new subgoal when the last was reached or
        had its H steps. (Always greedy: HAC evaluates without exploration noise.)"""
        ev = self._eval or {"subgoal": None, "t": 0}
        o = obs["observation"].astype(np.float32)
        if ev["subgoal"] is None or ev["t"] >= self.H or self.reached(o, ev["subgoal"]):
            ev["subgoal"], ev["t"] = self._policy(self.high, o, obs["desired_goal"].astype(np.float32)), 0
        ev["t"] += 1
        self._eval = ev
        return self._policy(self.low, o, ev["subgoal"])

    # -- training --------------------------------------------------------------------------------
    def _episode_seed(self) -> int:
        return int(np.random.SeedSequence([self.seed, self.episodes]).generate_state(1)[0])

    def _rollouts(self) -> Generator[None, None, None]:
        """Training episodes forever; yields after every env step (so ``learn`` can stop anywhere)."""
        cfg, act_space = self.config, self.env.action_space
        while True:
            obs, _ = self.env.reset(seed=self._episode_seed())
            goal = obs["desired_goal"].astype(np.float32)
            high_steps, penalties, done = [], [], False
            while not done:
                o = obs["observation"].astype(np.float32)
                subgoal = self._explore(self.high, o, goal, self.sub_low, self.sub_high, cfg.subgoal_noise)
                testing = self.rng.random() < cfg.subgoal_test_prob
                lo_obs, lo_act, lo_next = [], [], []
                for _ in range(self.H):
                    lo = obs["observation"].astype(np.float32)
                    if testing:
                        a = self._policy(self.low, lo, subgoal)
                    else:
                        a = self._explore(self.low, lo, subgoal, act_space.low, act_space.high, cfg.action_noise)
                    obs, _, terminated, truncated, _ = self.env.step(a)
                    self.env_steps += 1
                    lo_obs.append(lo)
                    lo_act.append(a)
                    lo_next.append(obs["observation"].astype(np.float32))
                    done = bool(terminated or truncated)
                    if self.reached(lo_next[-1], subgoal) or done:
                        break
                    yield
                hit = self.reached(lo_next[-1], subgoal)
                self.buffers[0].extend(_stack(low_level_transitions(
                    np.asarray(lo_obs), np.asarray(lo_act), np.asarray(lo_next), subgoal,
                    cfg.subgoal_threshold, cfg.n_hindsight_goals, self.rng)))
                step = {"obs": o, "subgoal": subgoal, "next_obs": lo_next[-1],
                        "next_achieved": obs["achieved_goal"].astype(np.float32), "reached_subgoal": hit}
                high_steps.append(step)
                if testing and not hit:
                    penalties.append(penalty_transition(o, subgoal, lo_next[-1], goal, self.H))
                if done:
                    break
                yield
            rows = high_level_transitions(high_steps, goal, self.env.unwrapped.goal_reached,
                                          cfg.n_hindsight_goals, self.rng) + penalties
            self.buffers[1].extend(_stack(rows))
            self.episodes += 1
            self._train()
            yield

    def _train(self) -> None:
        cfg = self.config
        for name, level, buf in (("low", self.low, self.buffers[0]), ("high", self.high, self.buffers[1])):
            if buf.size == 0:
                continue
            c = a = 0.0
            for _ in range(cfg.updates_per_episode):
                c, a = level.update(buf.sample(min(cfg.batch_size, buf.size), self.rng))
            self._stats[f"{name}_critic_loss"], self._stats[f"{name}_actor_loss"] = c, a
        self.updates += cfg.updates_per_episode

    def learn(self, env_steps: int, callback: Callable[[int], bool] | None = None) -> None:
        if self._rollout is None:
            self._rollout = self._rollouts()
        target = self.env_steps + env_steps
        last_cb = self.env_steps
        while self.env_steps < target:
            next(self._rollout)
            if callback is not None and self.env_steps - last_cb >= 250:
                last_cb = self.env_steps
                if not callback(self.env_steps):
                    break

    def metrics(self) -> dict[str, float]:
        return {**self._stats, "episodes": float(self.episodes), "H": float(self.H),
                "low_buffer": float(self.buffers[0].size), "high_buffer": float(self.buffers[1].size)}

    # -- checkpoints -----------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        bg = self.rng.bit_generator.state
        return {
            "low": self.low.state_dict(), "high": self.high.state_dict(),
            "optimizers": {n: {"actor": lv.actor_opt.state_dict(), "critic": lv.critic_opt.state_dict()}
                           for n, lv in (("low", self.low), ("high", self.high))},
            "buffers": [b.state_dict() for b in self.buffers],
            # PCG64's 128-bit state as decimal strings (plain containers for weights_only loading)
            "rng": {"state": str(bg["state"]["state"]), "inc": str(bg["state"]["inc"]),
                    "has_uint32": int(bg["has_uint32"]), "uinteger": int(bg["uinteger"])},
            "torch_rng": torch.get_rng_state(),
            "counters": {"env_steps": self.env_steps, "episodes": self.episodes, "updates": self.updates},
            "H": self.H,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if int(state.get("H", -1)) != self.H:
            raise ValueError(f"checkpoint has H={state.get('H')}, this agent H={self.H}")
        self.low.load_state_dict(state["low"])
        self.high.load_state_dict(state["high"])
        for n, lv in (("low", self.low), ("high", self.high)):
            lv.actor_opt.load_state_dict(state["optimizers"][n]["actor"])
            lv.critic_opt.load_state_dict(state["optimizers"][n]["critic"])
        for b, s in zip(self.buffers, state["buffers"]):
            b.load_state_dict(s)
        r = state["rng"]
        self.rng.bit_generator.state = {"bit_generator": "PCG64", "state": {"state": int(r["state"]),
                                        "inc": int(r["inc"])}, "has_uint32": r["has_uint32"],
                                        "uinteger": r["uinteger"]}
        torch.set_rng_state(state["torch_rng"])
        c = state["counters"]
        self.env_steps, self.episodes, self.updates = int(c["env_steps"]), int(c["episodes"]), int(c["updates"])
        self._rollout = None  # the episode in progress restarts


class HAC(Method):
    name = "hac"
    description = ("Hierarchical Actor-Critic: 2 levels of goal-conditioned DDPG, hindsight actions/goals, "
                   "subgoal testing")
    config_class = HACConfig

    def check_config(self, config: HACConfig, task=None) -> None:
        super().check_config(config, task)
        if config.critic_bound not in ("clipped", "sigmoid"):
            raise UserError(f"method hac: critic_bound must be clipped or sigmoid, got {config.critic_bound!r}")
        if config.H < 0 or config.H == 1:
            raise UserError(f"method hac: H must be >= 2 (or 0 for auto), got {config.H}")
        for name in ("subgoal_test_prob", "random_action_prob"):
            if not 0.0 <= getattr(config, name) <= 1.0:
                raise UserError(f"method hac: {name} must be in [0, 1], got {getattr(config, name)}")
        if config.n_hindsight_goals < 1 or config.batch_size < 1 or config.subgoal_threshold <= 0:
            raise UserError("method hac: n_hindsight_goals and batch_size must be >= 1, subgoal_threshold > 0")

    def build_agent(self, task, config: HACConfig, seed, artifacts, env_fn):
        env = env_fn()
        if not hasattr(env.unwrapped, "goal_reached"):
            raise UserError(f"method hac needs a goal task with goal_reached(); {task.name} has none")
        return HACAgent(env, config, seed, task.horizon)
