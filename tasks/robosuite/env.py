"""robosuite tasks (Panda, OSC position control) behind the suite's goal-env API.

Each task builds one robosuite manipulation environment with the cheapest settings that keep its physics
and control as robosuite ships them: no renderer, no offscreen renderer, no camera observations, 20 Hz
control (robosuite's default; the OSC controller and the 500 Hz physics are unchanged), a soft reset
(``hard_reset=False``: the compiled model is reused instead of re-parsed from XML at every reset, which
costs over a second) and no joint initialisation noise (robosuite draws it from the global NumPy generator,
which would make seeded resets irreproducible). The instance itself is built with a fixed seed, so the
object sizes robosuite samples at construction are the same in every process.

Controller: robosuite's ``BASIC`` composite config for the Panda with the arm part switched to
``OSC_POSITION`` (robosuite's own part config: a delta of at most 5 cm per action unit, kp 150, critically
damped), so the action is 4-d like Fetch's: xyz in [-1, 1] (x 5 cm) and the gripper, **positive opens**
(the suite's convention; robosuite's is the opposite, the sign is flipped here).

Observation dict, the same first 15 numbers in every task so one skill model serves all of them:
``observation`` = eef position 3, cube position 3, cube minus eef 3, finger opening 2 (each finger's
distance from the centre), cube quaternion 4 (w, x, y, z); tasks with a second cube append its position, the
obstacle task the obstacle's centre.
``achieved_goal`` = the cube position, ``desired_goal`` the task's goal. ``skill_state`` = the first 15
numbers ++ desired goal (18).

``info['is_success']`` is robosuite's ``env._check_success()``; the sparse reward is 1 while it holds.
robosuite reports the end of its horizon as ``done``: here that becomes ``truncated`` (never
``terminated``), and the registry's ``TimeLimit`` truncates at the same step.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

#: steps per episode (20 Hz control, so 5 s): the scripted controllers need 40-80 steps; 100 steps at the
#: suite's 10-step skills is 10 skills
HORIZON = 100
SKILL_HORIZON = 10
CONTROL_FREQ = 20
OBS_DIM = 15
SKILL_STATE_DIM = 18
#: the placement tolerance of ``LiftPlace._check_success`` (and of relabelled goals in every task but Lift)
PLACE_XY_TOL = 0.03
PLACE_Z_TOL = 0.01
#: Lift's goal is shown 6 cm above the cube's start; robosuite's test is met ~2 cm over the start, 4 cm below it
LIFT_GOAL_SLACK = 0.04
#: factor on the sliding friction of the cube and the table in the slippery task (Fetch: 1.0 -> 0.25)
SLIPPERY_FRICTION_SCALE = 0.25
#: the obstacle task's fixed box, half-sizes (m): 1 cm along the cube-goal line (2 cm thick), 7 cm across it
#: (14 cm wide), 1.5 cm up (3 cm tall: above the 4 cm cube's centre of mass, so a cube pushed or carried low
#: along the line jams against it; 2-4 cm below the cube's bottom where the pick-and-place demonstrator
#: carries it over the middle of the line, 5-7 cm above the table: its carry_clearance lifts it 6 cm)
OBSTACLE_HALF_SIZE = (0.01, 0.07, 0.015)
#: the obstacle task's goal is at least this far (xy) from the cube (the pick-and-place: 8 cm), so the box at
#: the midpoint stands at least 6 cm (face to centre) from the cube's start and from the goal: clear of the
#: cube (half-diagonal at most 3.1 cm) and of the hand closing on it or letting go of it (the open fingers
#: reach 6.2 cm along y from the hand's centre and brush the box in a few grasps; docs/tasks.md)
OBSTACLE_GOAL_MIN_DIST = 0.14


def osc_position_config() -> dict:
    """robosuite's BASIC composite config for the Panda with the arm on OSC_POSITION (3-d delta)."""
    from robosuite.controllers import load_composite_controller_config, load_part_controller_config

    cfg = load_composite_controller_config(controller="BASIC", robot="Panda")
    arm = load_part_controller_config(default_controller="OSC_POSITION")
    arm["gripper"] = cfg["body_parts"]["right"].get("gripper", {"type": "GRIP"})
    cfg["body_parts"] = {"right": arm}
    return cfg


def placed(achieved_goal, desired_goal) -> np.ndarray:
    """The placement test, vectorised over leading axes: within :data:`PLACE_XY_TOL` in xy and
    :data:`PLACE_Z_TOL` in z of the goal (``LiftPlace``'s success, and relabelled goals')."""
    d = np.asarray(achieved_goal, np.float64) - np.asarray(desired_goal, np.float64)
    return (np.linalg.norm(d[..., :2], axis=-1) < PLACE_XY_TOL) & (np.abs(d[..., 2]) < PLACE_Z_TOL)


_CLASSES: dict[str, type] = {}


def _robosuite_class(name: str) -> type:
    """The robosuite environment class ``name``; ``LiftPlace`` is this suite's, defined on first use."""
    if name in _CLASSES:
        return _CLASSES[name]
    import robosuite  # noqa: F401  (lazy: robosuite loads only when a task is built)
    from robosuite.environments.base import REGISTERED_ENVS
    from robosuite.environments.manipulation.lift import Lift

    if name == "LiftPlace":
        class LiftPlace(Lift):
            """Lift's scene, but the cube must be put down at a goal on the table (a pick-and-place)."""

            goal_range = 0.15  # goal xy within +-15 cm of the table centre...
            goal_min_dist = 0.08  # ...and at least 8 cm from the cube
            goal = np.zeros(3)
            start = np.zeros(3)

            def _reset_internal(self):
                super()._reset_internal()
                # The placement is in qpos only (not forwarded yet): read the cube's free joint.
                start = np.array(self.sim.data.get_joint_qpos(self.cube.joints[0])[:3])
                self.start = start
                for _ in range(100):
                    xy = self.table_offset[:2] + self.rng.uniform(-self.goal_range, self.goal_range, 2)
                    if np.linalg.norm(xy - start[:2]) >= self.goal_min_dist:
                        break
                else:
                    raise RuntimeError(f"no goal {self.goal_min_dist} m from the cube in 100 draws")
                # The cube's resting height on the table (its placement height is ~1 cm above, before it
                # settles: a goal there is met only while the cube is held, never once it is put down).
                self.goal = np.r_[xy, self.table_offset[2] + float(self.cube.size[2])]

            def _check_success(self):
                return bool(placed(self.sim.data.body_xpos[self.cube_body_id], self.goal))

        _CLASSES[name] = LiftPlace
    elif name == "LiftPlaceObstacle":
        from robosuite.models.objects import BoxObject

        class LiftPlaceObstacle(_robosuite_class("LiftPlace")):
            """LiftPlace with a fixed box on the table across the middle of the cube-goal segment.

            The box is a body without joints (welded to the world: static, it collides but never moves),
            merged into the MJCF before the model is compiled. Each reset writes its ``body_pos`` and
            ``body_quat`` in the compiled model (robosuite's ``reset`` forwards right after), so a soft
            reset moves it without recompiling.
            """

            goal_min_dist = OBSTACLE_GOAL_MIN_DIST
            obstacle_half_size = OBSTACLE_HALF_SIZE

            def _load_model(self):
                super()._load_model()
                self.obstacle = BoxObject(name="obstacle", size=list(self.obstacle_half_size), joints=None,
                                          rgba=[0.4, 0.4, 0.45, 1.0])
                self.model.merge_objects([self.obstacle])

            def _setup_references(self):
                super()._setup_references()
                self.obstacle_body_id = self.sim.model.body_name2id(self.obstacle.root_body)

            def _reset_internal(self):
                super()._reset_internal()  # the cube's start and the goal
                d = self.goal[:2] - self.start[:2]
                yaw = float(np.arctan2(d[1], d[0]))  # the box's local x (its thickness) along the segment
                mid = (self.start[:2] + self.goal[:2]) / 2.0
                m = self.sim.model
                m.body_pos[self.obstacle_body_id] = [mid[0], mid[1], self.table_offset[2] + self.obstacle_half_size[2]]
                m.body_quat[self.obstacle_body_id] = [np.cos(yaw / 2.0), 0.0, 0.0, np.sin(yaw / 2.0)]

        _CLASSES[name] = LiftPlaceObstacle
    else:
        _CLASSES[name] = REGISTERED_ENVS[name]
    return _CLASSES[name]


class RobosuiteTaskEnv(gym.Env):
    """One robosuite task as a goal-env (see the module docstring)."""

    metadata = {"render_modes": [], "render_fps": CONTROL_FREQ}
    rs_env = "Lift"
    cube = "cube"
    #: the second cube appended to the observation (Stack's base), or None
    extra_cube: str | None = None
    #: numbers appended after the cubes (see :meth:`_extra_obs`)
    extra_obs_dim = 0
    friction_scale = 1.0

    def __init__(self, control_freq: int = CONTROL_FREQ, horizon: int = HORIZON, hard_reset: bool = False):
        cls = _robosuite_class(self.rs_env)
        self.horizon = int(horizon)
        self.rs = cls(
            robots="Panda", controller_configs=osc_position_config(), initialization_noise=None,
            has_renderer=False, has_offscreen_renderer=False, use_camera_obs=False, use_object_obs=True,
            reward_shaping=False, control_freq=control_freq, horizon=self.horizon, ignore_done=False,
            hard_reset=hard_reset,
            # robosuite draws the cube's size (2.0-2.2 cm half-sides) once per instance from env.rng, which
            # is unseeded by default: a fixed seed makes every instance's scene the same, so seeded episodes
            # (and the datasets collected from them) reproduce across processes. Resets re-seed env.rng.
            seed=0,
        )
        self._rs_obs = self.rs.reset()
        if self.friction_scale != 1.0:
            self._scale_friction(self.friction_scale)
        n = OBS_DIM + (3 if self.extra_cube else 0) + self.extra_obs_dim
        self.observation_space = spaces.Dict({
            "observation": spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float64),
            "achieved_goal": spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float64),
            "desired_goal": spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float64),
        })
        self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)

    @property
    def sim(self):
        return self.rs.sim

    def slippery_geoms(self) -> list[int]:
        """The cube's and the table's geom ids (the surfaces a slid or dropped cube moves on)."""
        m = self.sim.model
        names = [m.geom_id2name(i) or "" for i in range(m.ngeom)]
        return [i for i, nm in enumerate(names) if nm.startswith(self.cube) or nm.startswith("table")]

    def _scale_friction(self, scale: float) -> None:
        for g in self.slippery_geoms():
            self.sim.model.geom_friction[g, 0] *= scale

    # ----------------------------------------------------------------------------------------------
    def goal(self) -> np.ndarray:
        """The task's goal as it stands now."""
        raise NotImplementedError

    def _dict(self, o: dict) -> dict[str, np.ndarray]:
        eef = np.asarray(o["robot0_eef_pos"], np.float64)
        cube = np.asarray(o[f"{self.cube}_pos"], np.float64)
        q = np.asarray(o["robot0_gripper_qpos"], np.float64)
        parts = [eef, cube, cube - eef, [q[0], -q[1]], self._wxyz(o[f"{self.cube}_quat"])]
        if self.extra_cube:
            parts.append(np.asarray(o[f"{self.extra_cube}_pos"], np.float64))
        parts.extend(self._extra_obs())
        return {"observation": np.concatenate(parts), "achieved_goal": cube.copy(), "desired_goal": self.goal()}

    def _extra_obs(self) -> list[np.ndarray]:
        """Task-specific numbers appended to the observation (``extra_obs_dim`` of them)."""
        return []

    @staticmethod
    def _wxyz(xyzw) -> np.ndarray:
        x, y, z, w = np.asarray(xyzw, np.float64)  # robosuite's observables are (x, y, z, w)
        return np.array([w, x, y, z])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            # robosuite samples the placement (and LiftPlace its goal) from env.rng, which its placement
            # sampler holds a reference to: re-point both to a generator drawn from ours.
            rng = np.random.default_rng(int(self.np_random.integers(2 ** 63 - 1)))
            self.rs.rng = rng
            if getattr(self.rs, "placement_initializer", None) is not None:
                self.rs.placement_initializer.rng = rng
                for sampler in getattr(self.rs.placement_initializer, "samplers", {}).values():
                    sampler.rng = rng
        self._rs_obs = self.rs.reset()
        return self._dict(self._rs_obs), {"is_success": bool(self.rs._check_success())}

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        if a.shape != (4,):
            raise ValueError(f"action must have shape (4,), got {a.shape}")
        rs_action = np.r_[a[:3], -a[3]]  # robosuite's gripper: +1 closes
        o, _, done, _ = self.rs.step(rs_action)
        self._rs_obs = o
        success = bool(self.rs._check_success())
        # robosuite's done is its horizon running out: a truncation, not a terminal state.
        return self._dict(o), float(success), False, bool(done), {"is_success": success}

    def close(self):
        self.rs.close()

    # ----------------------------------------------------------------------------------------------
    def goal_reached(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        """The success test from goals alone, vectorised over leading axes, for goal relabelling (HER,
        HAC). The step itself reports robosuite's own ``_check_success``; for the placement tasks the two
        agree exactly: both are :func:`placed`."""
        return placed(achieved_goal, desired_goal)

    def compute_reward(self, achieved_goal, desired_goal, info):
        return self.goal_reached(achieved_goal, desired_goal).astype(np.float64)

    def skill_state(self, obs: dict) -> np.ndarray:
        """The first 15 numbers (eef, cube, relative, fingers, quaternion) ++ desired goal (18)."""
        return np.concatenate([obs["observation"][:OBS_DIM], obs["desired_goal"]])

    def object_position(self, name: str = "object0") -> np.ndarray:
        """The cube's position (``object0`` or its robosuite name), or the second cube's by its name."""
        key = self.cube if name in ("object0", self.cube) else name
        return np.asarray(self.sim.data.body_xpos[self.sim.model.body_name2id(f"{key}_main")], np.float64).copy()

    def set_object_pose(self, name: str, pos, quat=(1.0, 0.0, 0.0, 0.0)) -> None:
        """Put a cube at a pose by hand (tests and analyses), zeroing its velocity."""
        key = self.cube if name in ("object0", self.cube) else name
        joint = f"{key}_joint0"
        self.sim.data.set_joint_qpos(joint, np.r_[pos, quat])
        self.sim.data.set_joint_qvel(joint, np.zeros(6))
        self.sim.forward()


class RobosuiteLiftEnv(RobosuiteTaskEnv):
    """``Lift``: lift the cube over 4 cm (robosuite's test); the goal shown is 6 cm above its start."""

    rs_env = "Lift"

    def reset(self, *, seed=None, options=None):
        self._goal = None
        return super().reset(seed=seed, options=options)

    def goal_reached(self, achieved_goal, desired_goal):
        """The cube above the shown goal's height less :data:`LIFT_GOAL_SLACK`, i.e. lifted 2 cm over its
        start: robosuite's own test (the cube's centre more than 4 cm above the table top, ~2 cm over a
        resting 2.0-2.2 cm half-side cube's) restated from goals alone, since a relabelled goal has no table."""
        d = np.asarray(achieved_goal, np.float64)[..., 2] - np.asarray(desired_goal, np.float64)[..., 2]
        return d > -LIFT_GOAL_SLACK

    def goal(self):
        if self._goal is None:
            self._goal = self.object_position() + np.array([0.0, 0.0, 0.06])
        return self._goal.copy()


class RobosuitePickPlaceEnv(RobosuiteTaskEnv):
    """``LiftPlace``: Lift's scene, the cube to a goal on the table (xy within 3 cm, resting)."""

    rs_env = "LiftPlace"

    def goal(self):
        return np.asarray(self.rs.goal, np.float64).copy()


class RobosuiteSlipperyPickPlaceEnv(RobosuitePickPlaceEnv):
    """The pick-and-place with the cube's and the table's sliding friction x 0.25."""

    friction_scale = SLIPPERY_FRICTION_SCALE


class RobosuiteObstaclePickPlaceEnv(RobosuitePickPlaceEnv):
    """The pick-and-place with a fixed box across the middle of the cube-goal line (2 x 14 x 3 cm).

    The goal is the pick-and-place's draw, kept only at least 14 cm from the cube (see
    :data:`OBSTACLE_GOAL_MIN_DIST`). The box's centre is appended to the observation (18 numbers); the skill
    state is the pick-and-place's 18.
    """

    rs_env = "LiftPlaceObstacle"
    extra_obs_dim = 3

    def obstacle_geom(self) -> int:
        """The obstacle's collision geom id."""
        return self.sim.model.geom_name2id(self.rs.obstacle.contact_geoms[0])

    def obstacle_position(self) -> np.ndarray:
        return np.asarray(self.sim.data.body_xpos[self.rs.obstacle_body_id], np.float64).copy()

    def _extra_obs(self):
        return [self.obstacle_position()]


class RobosuiteStackEnv(RobosuiteTaskEnv):
    """``Stack``: put cube A (4 cm) on cube B (5 cm): the placement height is B's top, not the table.

    The step reports robosuite's contact test; relabelled goals use the placement test at that height.
    """

    rs_env = "Stack"
    cube = "cubeA"
    extra_cube = "cubeB"

    def goal(self):
        m, d = self.sim.model, self.sim.data
        b = d.body_xpos[m.body_name2id("cubeB_main")]
        half_a = float(self.rs.cubeA.size[2]) if hasattr(self.rs.cubeA, "size") else 0.02
        half_b = float(self.rs.cubeB.size[2]) if hasattr(self.rs.cubeB, "size") else 0.025
        return np.array([b[0], b[1], b[2] + half_b + half_a])
