"""Meta-World tasks behind the suite's goal-env API.

Each task wraps one Meta-World v3 environment class (``metaworld.env_dict.ALL_V3_ENVIRONMENTS``: the classes
``gym.make('Meta-World/MT1', env_name=...)`` and ``Meta-World/goal_observable`` build) and exposes it the way
the Fetch tasks are exposed, so every method, ``collect`` and the sweeps run on it unchanged:

* observation dict: ``observation`` = Meta-World's 39-d vector without its last 3 numbers (hand 3, gripper
  opening 1, object pos 3 + quat 4, a zero-padded second object 7, and the same 18 from the previous step),
  ``achieved_goal`` = object position (numbers 4..7), ``desired_goal`` = the goal (the last 3 numbers). So
  ``skill_state(obs)`` = observation ++ desired_goal is exactly Meta-World's own 39-d observation, the input
  its expert policies (``metaworld.policies``) read;
* sparse reward (1 while ``info['success']``, else 0) and ``info['is_success']`` from Meta-World's
  ``info['success']``;
* no termination; truncation by the ``TimeLimit`` the registry adds at the task's horizon.

Why not MT1 itself: MT1 fixes 50 pre-sampled (object, goal) variations and cycles through them. Here the goal
is observable and every reset draws a fresh variation from the task's own ranges with the generator seeded by
``reset(seed=...)`` (Meta-World's ``seeded_rand_vec`` path), so resets are reproducible and unbounded in
variety, like the Fetch tasks.

Shifts are edits of the compiled model or of the sampling ranges, made once in the constructor:
``friction_scale`` multiplies the sliding friction of every geom, ``goal_z`` replaces the goal's height range.
``metaworld`` is imported inside the constructor so ``import reskill_bench`` never loads it.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

#: steps per episode of every Meta-World task of the suite: the experts need 45-120 steps (measured, see the
#: tests), and 200 steps at the suite's 10-step skills is 20 skills (Meta-World's own 500 would be 50)
HORIZON = 200
SKILL_HORIZON = 10
OBS_DIM = 36
SKILL_STATE_DIM = 39


class MetaWorldTaskEnv(gym.Env):
    """One Meta-World v3 task as a goal-env (see the module docstring).

    Subclasses set ``env_name`` (the Meta-World task) and optionally ``friction_scale`` / ``goal_z``.
    """

    metadata = {"render_modes": ["rgb_array", "human", "depth_array"], "render_fps": 80}
    env_name = "push-v3"
    #: factor on the sliding friction of every geom (1 = stock)
    friction_scale = 1.0
    #: (low, high) of the goal's height, replacing the task's own range (None = stock)
    goal_z: tuple[float, float] | None = None
    #: object-to-goal distance (m) under which Meta-World reports success (push-v3: 5 cm, the others 7 cm)
    success_radius = 0.07

    def __init__(self, render_mode: str | None = None, camera_name: str | None = None,
                 friction_scale: float | None = None):
        if friction_scale is not None:  # a shift-severity variant (metaworld-slippery-push@friction_scale=...)
            self.friction_scale = float(friction_scale)
        from metaworld.env_dict import ALL_V3_ENVIRONMENTS  # lazy: keeps `import reskill_bench` light

        mw = ALL_V3_ENVIRONMENTS[self.env_name](render_mode=render_mode, camera_name=camera_name)
        # The goal-observable, freshly-sampled-per-reset configuration (what Meta-World/goal_observable sets up
        # before freezing it), with the variation drawn from mw.np_random so reset(seed) reproduces it.
        mw._partially_observable = False
        mw._freeze_rand_vec = False
        mw.seeded_rand_vec = True
        mw._set_task_called = True
        # Truncation is the registry's TimeLimit; Meta-World's own limit would raise past 500 steps.
        mw.max_path_length = 10 ** 9
        if self.goal_z is not None:
            lo, hi = mw._random_reset_space.low.copy(), mw._random_reset_space.high.copy()
            lo[-1], hi[-1] = self.goal_z
            mw._random_reset_space = spaces.Box(lo, hi, dtype=np.float64)
            glo, ghi = mw.goal_space.low.copy(), mw.goal_space.high.copy()
            glo[-1], ghi[-1] = self.goal_z
            mw.goal_space = spaces.Box(glo, ghi, dtype=np.float64)
        # The observation bounds (Meta-World clips its observation to them) depend on the goal range and
        # the observability, and are cached: recompute them now.
        if "sawyer_observation_space" in mw.__dict__:
            del mw.sawyer_observation_space
        if self.friction_scale != 1.0:
            mw.model.geom_friction[:, 0] *= self.friction_scale
        self.mw = mw
        self.model, self.data = mw.model, mw.data
        self.render_mode = render_mode
        box = mw.sawyer_observation_space
        lo, hi = box.low.astype(np.float64), box.high.astype(np.float64)
        self.observation_space = spaces.Dict({
            "observation": spaces.Box(lo[:OBS_DIM], hi[:OBS_DIM], dtype=np.float64),
            "achieved_goal": spaces.Box(lo[4:7], hi[4:7], dtype=np.float64),
            "desired_goal": spaces.Box(lo[-3:], hi[-3:], dtype=np.float64),
        })
        self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self._object_joint = next(j for j in range(self.model.njnt)
                                  if self.model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE)

    # ----------------------------------------------------------------------------------------------
    # Gymnasium API
    # ----------------------------------------------------------------------------------------------
    def _split(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        flat = np.asarray(flat, dtype=np.float64)
        return {"observation": flat[:OBS_DIM].copy(), "achieved_goal": flat[4:7].copy(),
                "desired_goal": flat[-3:].copy()}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            # One integer from our seeded generator seeds Meta-World's own (object and goal sampling).
            self.mw.seed(int(self.np_random.integers(2 ** 31 - 1)))
        flat, _ = self.mw.reset()
        return self._split(flat), {"is_success": bool(self.goal_reached(flat[4:7], flat[-3:]))}

    def step(self, action):
        action = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        if action.shape != (4,):
            raise ValueError(f"action must have shape (4,), got {action.shape}")
        flat, _, _, _, mw_info = self.mw.step(action)
        success = bool(mw_info["success"])
        return self._split(flat), float(success), False, False, {"is_success": success}

    def render(self):
        return self.mw.render()

    def close(self):
        self.mw.close()

    # ----------------------------------------------------------------------------------------------
    # Suite API (shared with the Fetch tasks)
    # ----------------------------------------------------------------------------------------------
    def goal_reached(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        """Meta-World's distance test from goals alone (for relabelling); the step itself reports
        Meta-World's own ``info['success']``."""
        return np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1) <= self.success_radius

    def compute_reward(self, achieved_goal, desired_goal, info):
        return self.goal_reached(achieved_goal, desired_goal).astype(np.float64)

    def skill_state(self, obs: dict) -> np.ndarray:
        """Observation ++ desired goal: Meta-World's own 39-d layout, shared by every task of the suite."""
        return np.concatenate([obs["observation"], obs["desired_goal"]])

    def object_position(self, name: str = "object0") -> np.ndarray:
        """The manipulated object's position (``object0``), or any body's by its Meta-World name."""
        if name == "object0":
            return np.asarray(self.mw._get_pos_objects()[:3], dtype=np.float64).copy()
        return self.data.body(name).xpos.copy()

    def set_object_pose(self, name: str, pos, quat=(1.0, 0.0, 0.0, 0.0)) -> None:
        """Put the manipulated object (``object0``) at a pose by hand, zeroing its velocity."""
        if name != "object0":
            raise ValueError(f"only the manipulated object 'object0' can be placed, got {name!r}")
        j = self._object_joint
        qa, va = self.model.jnt_qposadr[j], self.model.jnt_dofadr[j]
        self.data.qpos[qa:qa + 3] = pos
        self.data.qpos[qa + 3:qa + 7] = quat
        self.data.qvel[va:va + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)


# -------------------------------------------------------------------------------------------------
# Demonstration tasks
# -------------------------------------------------------------------------------------------------
class MetaWorldPushEnv(MetaWorldTaskEnv):
    """``push-v3``: push the puck to a goal on the table."""

    env_name = "push-v3"
    success_radius = 0.05


class MetaWorldPickPlaceEnv(MetaWorldTaskEnv):
    """``pick-place-v3``: pick the puck up and place it at a goal 5-30 cm above the table."""

    env_name = "pick-place-v3"


# -------------------------------------------------------------------------------------------------
# Downstream tasks
# -------------------------------------------------------------------------------------------------
#: factor on every geom's sliding friction in the slippery push (Fetch's slippery push: 1.0 -> 0.25)
SLIPPERY_FRICTION_SCALE = 0.25
#: goal heights of the raised pick-place, above every pick-place-v3 goal (those are 0.05-0.30 m)
HIGH_GOAL_Z = (0.35, 0.45)


class MetaWorldPushWallEnv(MetaWorldTaskEnv):
    """``push-wall-v3``: a 24 x 2 x 12 cm wall between the puck and the goal (an obstacle)."""

    env_name = "push-wall-v3"


class MetaWorldPickPlaceWallEnv(MetaWorldTaskEnv):
    """``pick-place-wall-v3``: a wall between the puck and the goal, to be lifted over (an obstacle)."""

    env_name = "pick-place-wall-v3"


class MetaWorldSlipperyPushEnv(MetaWorldTaskEnv):
    """``push-v3`` with every geom's sliding friction scaled by 0.25 (a friction shift)."""

    env_name = "push-v3"
    success_radius = 0.05
    friction_scale = SLIPPERY_FRICTION_SCALE


class MetaWorldShelfPlaceEnv(MetaWorldTaskEnv):
    """``shelf-place-v3``: put the block on a shelf 30 cm up, inside its frame (a height and layout shift)."""

    env_name = "shelf-place-v3"


class MetaWorldPickPlaceHighEnv(MetaWorldTaskEnv):
    """``pick-place-v3`` with the goal 35-45 cm above the table, higher than any demonstration goal."""

    env_name = "pick-place-v3"
    goal_z = HIGH_GOAL_Z
