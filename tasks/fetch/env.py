"""The Fetch task environment: stock Gymnasium-Robotics Fetch physics, scenes built by ``MjSpec`` edits,
and state read through addresses computed once.

``FetchTaskEnv`` subclasses the stock ``MujocoFetchEnv`` so rendering, spaces and the goal-env contract
stay Gymnasium-Robotics'. What it replaces is the per-step bookkeeping: the stock env looks up 15 joints and
several sites by name on every step (over half its step time); here every address is resolved when the
model is compiled. The physics (model, substeps, mocap control) is unchanged, which a test checks against
the stock ``FetchPush-v4`` observation by observation.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from gymnasium_robotics.envs.fetch.fetch_env import MujocoFetchEnv

from reskill_bench.tasks.fetch import scene

_EPS4 = np.finfo(np.float64).eps * 4.0
# The stock wrist orientation, added to the body quaternion every step exactly as the stock env does.
_ROT_CTRL = np.array([1.0, 0.0, 1.0, 0.0])


def mat2euler(mat: np.ndarray) -> np.ndarray:
    """Euler angles of a 3x3 rotation matrix, with the same convention as Gymnasium-Robotics' rotations."""
    cy = math.sqrt(mat[2, 2] * mat[2, 2] + mat[1, 2] * mat[1, 2])
    if cy > _EPS4:
        return np.array([-math.atan2(mat[1, 2], mat[2, 2]), -math.atan2(-mat[0, 2], cy),
                         -math.atan2(mat[0, 1], mat[0, 0])])
    return np.array([0.0, -math.atan2(-mat[0, 2], cy), -math.atan2(-mat[1, 0], mat[1, 1])])


class FetchTaskEnv(MujocoFetchEnv):
    """Base of every Fetch task of the suite.

    Subclasses choose the stock model and edit it (:meth:`edit_scene`), place objects at reset
    (:meth:`place_objects`), sample the goal (:meth:`_sample_goal`), decide success from
    (achieved_goal, desired_goal) alone (:meth:`goal_reached`, so HER relabelling works), and project their
    observation into their demonstration task's skill state (:meth:`skill_state`).

    Rewards are sparse, as in the original ReSkill tasks: 1 for each step in which the success condition
    holds, else 0.
    """

    base_model = "pick_and_place.xml"
    table = scene.LARGE_TABLE
    #: names of the extra free objects appended to the observation, 15 numbers each
    #: (position, position relative to the gripper, euler angles, linear and angular velocity).
    extra_objects: tuple[str, ...] = ()
    initial_object_qpos = (1.25, 0.53, 0.4, 1.0, 0.0, 0.0, 0.0)
    #: The released ReSkill block envs (``fetch_stack_env.py``) sample the goal first, then the block at
    #: ``grip + U(-obj_range, obj_range) - 0.05`` (both axes), at least 10 cm from the gripper and 5 cm
    #: from the goal. The stock Gymnasium-Robotics order (block, then goal; no offset) is kept where
    #: ``goal_first`` is False and the offset and clearance are zero.
    goal_first: bool = True
    object_offset: tuple[float, float] = (-0.05, -0.05)
    goal_clearance: float = 0.05

    def __init__(self, *, block_gripper: bool = False, obj_range: float = 0.15, target_range: float = 0.15,
                 distance_threshold: float = 0.05, target_in_the_air: bool = False, reward_type: str = "sparse",
                 **kwargs):
        initial_qpos = {
            "robot0:slide0": 0.405,
            "robot0:slide1": 0.48,
            "robot0:slide2": 0.0,
            "object0:joint": list(self.initial_object_qpos),
        }
        super().__init__(
            model_path=scene.stock_path(self.base_model),
            has_object=True,
            block_gripper=block_gripper,
            n_substeps=20,
            gripper_extra_height=0.2 if self.base_model == "pick_and_place.xml" else 0.0,
            target_in_the_air=target_in_the_air,
            target_offset=0.0,
            obj_range=obj_range,
            target_range=target_range,
            distance_threshold=distance_threshold,
            initial_qpos=initial_qpos,
            reward_type=reward_type,
            **kwargs,
        )

    # ----------------------------------------------------------------------------------------------
    # Scene construction
    # ----------------------------------------------------------------------------------------------
    def edit_scene(self, spec: mujoco.MjSpec) -> None:
        """Edit the stock spec into this task's scene (default: resize the table)."""
        if self.table is not None:
            scene.set_table(spec, *self.table)

    def build_spec(self) -> mujoco.MjSpec:
        spec = scene.load_stock(self.base_model)
        self.edit_scene(spec)
        return spec

    def _initialize_simulation(self):
        self.mj_spec = self.build_spec()
        self.model = self.mj_spec.compile()
        self.data = mujoco.MjData(self.model)
        self._model_names = self._utils.MujocoModelNames(self.model)
        self.model.vis.global_.offwidth = self.width
        self.model.vis.global_.offheight = self.height
        self._resolve_addresses()
        self._env_setup(initial_qpos=self.initial_qpos)
        self.initial_time = self.data.time
        self.initial_qpos = np.copy(self.data.qpos)
        self.initial_qvel = np.copy(self.data.qvel)

    def _resolve_addresses(self) -> None:
        """Everything the per-step code reads, resolved once per compiled model."""
        m = self.model

        def site(name):
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name)

        def joint(name):
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)

        self._grip_site = site("robot0:grip")
        self._object_site = site("object0")
        self._extra_sites = [site(n) for n in self.extra_objects]
        robot_joints = [j for j in range(m.njnt) if m.joint(j).name.startswith("robot")]
        fingers = robot_joints[-2:]  # the stock env's gripper state is the last two robot joints
        self._finger_qpos = np.array([m.jnt_qposadr[j] for j in fingers])
        self._finger_qvel = np.array([m.jnt_dofadr[j] for j in fingers])
        self._object_qpos = m.jnt_qposadr[joint("object0:joint")]
        self._extra_qpos = [m.jnt_qposadr[joint(f"{n}:joint")] for n in self.extra_objects]
        self._dt = self.n_substeps * m.opt.timestep
        # Mocap welds: (mocap id, welded body id), as the stock reset_mocap2body_xpos finds them.
        self._welds = []
        for eq_type, a, b in zip(m.eq_type, m.eq_obj1id, m.eq_obj2id):
            if eq_type != mujoco.mjtEq.mjEQ_WELD:
                continue
            if m.body_mocapid[a] != -1:
                self._welds.append((m.body_mocapid[a], b))
            else:
                self._welds.append((m.body_mocapid[b], a))
        # Gripper actuators: position servos take a target relative to the current finger position.
        self._servo = [(i, m.jnt_qposadr[m.actuator_trnid[i, 0]] if m.actuator_biastype[i] != 0 else -1)
                       for i in range(m.nu)]
        self._jacp = np.zeros((3, m.nv))
        self._jacr = np.zeros((3, m.nv))

    # ----------------------------------------------------------------------------------------------
    # Per-step hot path
    # ----------------------------------------------------------------------------------------------
    def _set_action(self, action):
        pos_ctrl = action[:3] * 0.05  # at most 5 cm of mocap displacement per step
        gripper = 0.0 if self.block_gripper else float(action[3])
        d = self.data
        for i, qadr in self._servo:
            d.ctrl[i] = d.qpos[qadr] + gripper if qadr >= 0 else gripper
        for mocap, body in self._welds:
            d.mocap_pos[mocap] = d.xpos[body] + pos_ctrl
            d.mocap_quat[mocap] = d.xquat[body] + _ROT_CTRL

    def _step_callback(self):
        if self.block_gripper:
            self.data.qpos[self._finger_qpos] = 0.0
            mujoco.mj_forward(self.model, self.data)

    def _site_velocity(self, site_id: int) -> tuple[np.ndarray, np.ndarray]:
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, site_id)
        qvel = self.data.qvel
        return (self._jacp @ qvel) * self._dt, (self._jacr @ qvel) * self._dt

    def _object_features(self, site_id: int, grip_pos: np.ndarray, grip_velp: np.ndarray):
        pos = self.data.site_xpos[site_id].copy()
        rot = mat2euler(self.data.site_xmat[site_id].reshape(3, 3))
        velp, velr = self._site_velocity(site_id)
        return pos, pos - grip_pos, rot, velp - grip_velp, velr

    def _get_obs(self):
        d = self.data
        grip_pos = d.site_xpos[self._grip_site].copy()
        grip_velp, _ = self._site_velocity(self._grip_site)
        obj_pos, obj_rel, obj_rot, obj_velp, obj_velr = self._object_features(self._object_site, grip_pos, grip_velp)
        parts = [grip_pos, obj_pos, obj_rel, d.qpos[self._finger_qpos], obj_rot, obj_velp, obj_velr, grip_velp,
                 d.qvel[self._finger_qvel] * self._dt]
        for site_id in self._extra_sites:
            pos, rel, rot, velp, velr = self._object_features(site_id, grip_pos, grip_velp)
            parts += [pos, rel, rot, velp, velr]
        return {
            "observation": np.concatenate(parts),
            "achieved_goal": obj_pos.copy(),
            "desired_goal": self.current_goal().copy(),
        }

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (4,):
            raise ValueError(f"action must have shape (4,), got {action.shape}")
        action = np.clip(action, -1.0, 1.0)
        self._set_action(action)
        mujoco.mj_step(self.model, self.data, nstep=self.n_substeps)
        self._step_callback()
        if self.render_mode == "human":
            self.render()
        obs = self._get_obs()
        success = bool(self.goal_reached(obs["achieved_goal"], obs["desired_goal"]))
        info = {"is_success": success}
        return obs, float(success), False, False, info

    # ----------------------------------------------------------------------------------------------
    # Task definition hooks
    # ----------------------------------------------------------------------------------------------
    def current_goal(self) -> np.ndarray:
        """The goal as it stands now (tasks whose goal moves with an object override this)."""
        return self.goal

    def goal_reached(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        """Success test from goals alone, vectorised over leading axes."""
        return np.linalg.norm(achieved_goal - desired_goal, axis=-1) < self.distance_threshold

    def compute_reward(self, achieved_goal, desired_goal, info):
        return self.goal_reached(achieved_goal, desired_goal).astype(np.float64)

    def _is_success(self, achieved_goal, desired_goal):
        return np.float32(self.goal_reached(achieved_goal, desired_goal))

    def skill_state(self, obs: dict) -> np.ndarray:
        """This observation projected into the demonstration task's skill state (observation ++ goal)."""
        return np.concatenate([obs["observation"], obs["desired_goal"]])

    def _sample_object_xy(self) -> np.ndarray:
        """A block start: ``grip + U(-obj_range, obj_range) + object_offset``, at least 10 cm from the gripper
        and ``goal_clearance`` from the goal (when the goal is drawn first). With no offset and no goal this
        is the stock sampling, draw for draw."""
        grip = self.initial_gripper_xpos[:2]
        goal = self._next_goal
        offset = np.asarray(self.object_offset)
        while True:
            xy = grip + self.np_random.uniform(-self.obj_range, self.obj_range, size=2) + offset
            if np.linalg.norm(xy - grip) < 0.1:
                continue
            if goal is not None and np.linalg.norm(xy - goal[:2]) < self.goal_clearance:
                continue
            return xy

    def place_objects(self) -> None:
        """Set the objects' initial poses in ``self.data.qpos`` (default: the stock block sampling)."""
        a = self._object_qpos
        self.data.qpos[a:a + 2] = self._sample_object_xy()

    def sample_goal(self) -> np.ndarray:
        """This episode's goal (default: the stock sampling). Drawn before the objects when ``goal_first``."""
        return MujocoFetchEnv._sample_goal(self)

    def _sample_goal(self):
        # Gymnasium-Robotics asks for the goal after _reset_sim; a goal drawn first is handed over here.
        goal = self._next_goal if self._next_goal is not None else self.sample_goal()
        self._next_goal = None
        return np.array(goal, dtype=np.float64)

    _next_goal: np.ndarray | None = None

    def _reset_sim(self):
        mujoco.mj_resetData(self.model, self.data)
        self.data.time = self.initial_time
        self.data.qpos[:] = self.initial_qpos
        self.data.qvel[:] = self.initial_qvel
        self._next_goal = self.sample_goal() if self.goal_first else None
        self.place_objects()
        mujoco.mj_forward(self.model, self.data)
        return True

    def set_object_pose(self, name: str, pos, quat=(1.0, 0.0, 0.0, 0.0)) -> None:
        """Put a free object at a pose by hand (tests and analyses), zeroing its velocity."""
        j = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, f"{name}:joint")
        qa, va = self.model.jnt_qposadr[j], self.model.jnt_dofadr[j]
        self.data.qpos[qa:qa + 3] = pos
        self.data.qpos[qa + 3:qa + 7] = quat
        self.data.qvel[va:va + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def object_position(self, name: str = "object0") -> np.ndarray:
        if name == "object0":  # the per-step case (ReSkill's meaningful-skill count): no name lookup
            return self.data.site_xpos[self._object_site].copy()
        return self.data.site(name).xpos.copy()
