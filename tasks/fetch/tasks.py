"""The six Fetch tasks of the suite (docs/tasks.md), plus the stock-equivalent push used by ``bench env``."""

from __future__ import annotations

import mujoco
import numpy as np

from reskill_bench.tasks.fetch import scene
from reskill_bench.tasks.fetch.env import FetchTaskEnv


class FetchPushStockEnv(FetchTaskEnv):
    """The stock ``FetchPush-v4`` scene and sampling, unedited: the reference for speed and equivalence."""

    base_model = "push.xml"
    table = None
    # the stock order and sampling, draw for draw (block first, no offset, no goal clearance)
    goal_first = False
    object_offset = (0.0, 0.0)
    goal_clearance = 0.0

    def __init__(self, **kwargs):
        super().__init__(block_gripper=True, **kwargs)


# -------------------------------------------------------------------------------------------------
# Demonstration tasks
# -------------------------------------------------------------------------------------------------
class FetchPlaceMultiGoalEnv(FetchTaskEnv):
    """One block at a random start; a goal on the table around the gripper start.

    As the released ``FetchPlaceMultiGoal-v0``: goal = gripper start + U(-0.15, 0.15) per axis, on the
    table, then y += U(-0.35, 0.35) (so x within 0.15, y within 0.5); block at gripper start
    + U(-0.15, 0.15) - 0.05 per axis, at least 10 cm from the gripper and 5 cm from the goal.
    Success: block centre within 4 cm of the goal (the released ``DISTANCE_THRESHOLD``).
    Solved by pushing or by picking and placing: both demonstrators are used to collect its dataset.
    """

    target_range_xyz = 0.15
    goal_y_spread = 0.35

    def __init__(self, **kwargs):
        kwargs.setdefault("distance_threshold", 0.04)
        super().__init__(**kwargs)

    def sample_goal(self):
        goal = self.initial_gripper_xpos[:3] + self.np_random.uniform(-self.target_range_xyz,
                                                                       self.target_range_xyz, size=3)
        goal[2] = self.height_offset
        goal[1] += self.np_random.uniform(-self.goal_y_spread, self.goal_y_spread)
        return goal


class FetchHookEnv(FetchTaskEnv):
    """An L-shaped hook within reach and a block out of reach beyond it; the goal is within reach.

    Observation: the 25 stock numbers for the block, then 15 for the hook (position, position relative to
    the gripper, euler angles, linear and angular velocity).
    """

    table = scene.HOOK_TABLE
    extra_objects = ("hook",)
    # the hook scenes are this suite's own layout (see docs/tasks.md): keep their stock reset order
    goal_first = False
    hook = scene.HookGeometry()
    hook_start = np.array([1.32, 0.60])  # shaft centre; the head points +y, towards the block's row
    object_start = np.array([1.8, 0.75])
    object_start_range = 0.05
    goal_x = (1.55, 1.68)
    goal_y_range = 0.05

    def edit_scene(self, spec):
        super().edit_scene(spec)
        scene.add_hook(spec, self.hook, [*self.hook_start, scene.TABLE_TOP + self.hook.half_thickness])

    def place_objects(self):
        q = self.data.qpos
        a = self._object_qpos
        q[a:a + 2] = self.object_start + self.np_random.uniform(-self.object_start_range, self.object_start_range, 2)
        q[a + 2] = scene.TABLE_TOP + self.object_half_height()
        h = self._extra_qpos[0]
        q[h:h + 2] = self.hook_start + self.np_random.uniform(-0.02, 0.02, 2)
        q[h + 2] = scene.TABLE_TOP + self.hook.half_thickness
        q[h + 3:h + 7] = (1.0, 0.0, 0.0, 0.0)

    def object_half_height(self) -> float:
        return 0.025

    def sample_goal(self):
        x = self.np_random.uniform(*self.goal_x)
        y = self.object_start[1] + self.np_random.uniform(-self.goal_y_range, self.goal_y_range)
        return np.array([x, y, scene.TABLE_TOP + 0.025])


# -------------------------------------------------------------------------------------------------
# Downstream tasks
# -------------------------------------------------------------------------------------------------
class FetchSlipperyPushEnv(FetchTaskEnv):
    """Push on a slippery table: every geom's sliding friction is 0.25 (1.0 in the demonstrations), and
    the gripper fingers are held closed. Success: block centre within 3 cm (xy) of the goal.

    As the released ``FetchSlipperyPush-v0``: the demonstrations' scene and gripper start
    (``pick_and_place.xml``, ``gripper_extra_height`` 0.2, so the gripper starts at z = 0.535), their block
    sampling, and the fixed goal (1.316, 0.707, 0.4245).
    """

    sliding_friction = 0.25
    xy_threshold = 0.03
    fixed_goal = np.array([1.316193226, 0.7074910037, 0.4245288])

    def __init__(self, sliding_friction: float | None = None, **kwargs):
        if sliding_friction is not None:  # a shift-severity variant (fetch-slippery-push@sliding_friction=...)
            self.sliding_friction = float(sliding_friction)
        super().__init__(block_gripper=True, **kwargs)

    def edit_scene(self, spec):
        super().edit_scene(spec)
        scene.set_sliding_friction(spec, self.sliding_friction)

    def sample_goal(self):
        return self.fixed_goal.copy()

    def goal_reached(self, achieved_goal, desired_goal):
        return np.linalg.norm(achieved_goal[..., :2] - desired_goal[..., :2], axis=-1) < self.xy_threshold


class FetchPushControlEnv(FetchSlipperyPushEnv):
    """Slippery Push without its shift: the demonstrations' friction, the released fixed goal, fingers held
    closed. The no-shift control rung of the learnability ladder: skills should solve it as they are."""

    def edit_scene(self, spec):
        FetchTaskEnv.edit_scene(self, spec)


class FetchTableCleanupEnv(FetchTaskEnv):
    """Put the block into a tray (a 24 x 24 cm base with four sloped walls) standing on the table.

    The goal is the block's resting pose at the tray's centre (fixed; the released env's fixed goal
    (1.416, 1.075, 0.4245) is 2 cm from that centre, at table height). Success: the block centre lies
    inside the tray's inner footprint and the block rests on the base (its centre within 1.5 cm of the
    resting height). Block start as in the demonstrations (the offset keeps it at y < 0.85, clear of the
    tray's walls).
    """

    tray = scene.TrayGeometry()
    z_tolerance = 0.015
    block_half = 0.025

    def edit_scene(self, spec):
        super().edit_scene(spec)
        scene.add_tray(spec, self.tray)

    def place_objects(self):
        a = self._object_qpos
        xy = self._sample_object_xy()
        # Keep the block clear of the tray's outer walls.
        while xy[1] > self.tray.centre[1] - self.tray.base_half - 0.07:
            xy = self._sample_object_xy()
        self.data.qpos[a:a + 2] = xy

    def sample_goal(self):
        c = self.tray.centre
        return np.array([c[0], c[1], self.tray.base_top + self.block_half])

    def goal_reached(self, achieved_goal, desired_goal):
        d = np.abs(achieved_goal - desired_goal)
        inside = np.max(d[..., :2], axis=-1) < self.tray.inner_half
        return inside & (d[..., 2] < self.z_tolerance)


class FetchPyramidStackEnv(FetchTaskEnv):
    """Stack the 5 cm block on a second, larger block (7 cm, 10 kg) that sits at a random place.

    The goal follows the big block: the small block's resting pose on its top centre. Success: xy within
    2 cm of that and z within 1 cm. Observation: the stock 25 numbers, then 15 for the big block.
    The small block starts as in the demonstrations; the big one as in the released env
    (gripper start + U(-0.10, 0.10) - 0.05 per axis), clear of the small block and the gripper.
    """

    goal_first = False  # the goal is read off the big block once it is placed
    big_range = 0.10

    extra_objects = ("big_block",)
    big_half = 0.035
    big_mass = 10.0
    small_half = 0.025
    xy_threshold = 0.02
    z_threshold = 0.01

    def __init__(self, big_half: float | None = None, **kwargs):
        if big_half is not None:  # a shift-severity variant (fetch-pyramid-stack@big_half=...)
            self.big_half = float(big_half)
        super().__init__(**kwargs)

    def edit_scene(self, spec):
        super().edit_scene(spec)
        scene.add_free_body(spec, "big_block", [1.4, 0.9, scene.TABLE_TOP + self.big_half], scene.BOX,
                            [self.big_half] * 3, self.big_mass, [0.8, 0.6, 0.1, 1.0])

    def place_objects(self):
        super().place_objects()
        a = self._object_qpos
        small = self.data.qpos[a:a + 2].copy()
        grip = self.initial_gripper_xpos[:2]
        offset = np.asarray(self.object_offset)
        while True:
            big = grip + self.np_random.uniform(-self.big_range, self.big_range, size=2) + offset
            if np.linalg.norm(big - small) > 0.1 and np.linalg.norm(big - grip) > 0.06:
                break
        b = self._extra_qpos[0]
        self.data.qpos[b:b + 3] = (*big, scene.TABLE_TOP + self.big_half)
        self.data.qpos[b + 3:b + 7] = (1.0, 0.0, 0.0, 0.0)

    def sample_goal(self):
        return self.current_goal()

    def current_goal(self):
        top = self.data.site_xpos[self._extra_sites[0]].copy()
        top[2] += self.big_half + self.small_half
        return top

    def goal_reached(self, achieved_goal, desired_goal):
        d = achieved_goal - desired_goal
        return (np.linalg.norm(d[..., :2], axis=-1) < self.xy_threshold) & (np.abs(d[..., 2]) < self.z_threshold)

    def skill_state(self, obs):
        # The demonstrations' goal slot holds where the block must end: here the big block's top.
        return np.concatenate([obs["observation"][:25], obs["desired_goal"]])


class FetchComplexHookEnv(FetchHookEnv):
    """The hook task with a random object (box, cylinder or sphere of random size, mass and friction) and
    8-9 small fixed bumps on the table. Object starts at x = 1.8 +- 0.05, y = 0.75 +- 0.05; the goal is
    (1.65, 0.75, 0.42). Success: object within 5 cm of the goal.

    Each reset samples a scene. Recompiling the model for it costs 70-95 ms (the robot's meshes), so a
    model is compiled once per bump count (8 or 9: the number of geoms is fixed at compile time), the first
    time an episode needs it, and each reset writes the episode's object shape, size, mass, friction and
    bump layout into it, with what the compiler derives from them (``scene.set_object``,
    ``scene.set_bumps``, ``mj_setConst``): the model then equals a fresh compile of the episode's scene
    array for array, so the physics is that of the implementation that recompiled at every reset
    (tests/test_hook_scene.py). The robot's settled start is shared.
    """

    shapes = ("box", "cylinder", "sphere")
    geom_types = {"box": scene.BOX, "cylinder": scene.CYLINDER, "sphere": scene.SPHERE}
    size_range = (0.02, 0.035)
    mass_range = (0.5, 3.0)
    friction_range = (0.5, 1.2)
    n_bumps = (8, 9)
    fixed_goal = np.array([1.65, 0.75, 0.42])

    def __init__(self, **kwargs):
        self._variant = None
        self._built_variant = None  # the variant edit_scene last built
        self._compiled: dict[int, tuple[mujoco.MjModel, mujoco.MjData, object]] = {}  # by bump count
        super().__init__(**kwargs)

    # -- the scene variant ------------------------------------------------------------------------
    def sample_variant(self, rng: np.random.Generator) -> dict:
        shape = self.shapes[rng.integers(len(self.shapes))]
        size = rng.uniform(*self.size_range, size=3)
        if shape == "sphere":
            size = size[:1]
        elif shape == "cylinder":
            size = size[:2]  # radius, half-height
        n = int(rng.integers(self.n_bumps[0], self.n_bumps[1] + 1))
        centres, halves = [], []
        keep_clear = [self.object_start, self.hook_start, self.hook_start + [0.2, 0.05]]
        while len(centres) < n:
            c = rng.uniform([1.1, 0.45], [1.85, 1.05])
            if all(np.linalg.norm(c - k) > 0.1 for k in keep_clear) and all(
                    np.linalg.norm(c - o) > 0.06 for o in centres):
                centres.append(c)
                halves.append(rng.uniform([0.01, 0.01, 0.004], [0.025, 0.025, 0.01]))
        return {
            "shape": shape, "size": size, "mass": float(rng.uniform(*self.mass_range)),
            "friction": float(rng.uniform(*self.friction_range)),
            "bump_centres": np.array(centres), "bump_halves": np.array(halves),
        }

    @staticmethod
    def variant_key(v: dict) -> int:
        """What needs its own compiled model: the number of bumps (geoms)."""
        return len(v["bump_centres"])

    def object_half_height(self) -> float:
        v = self._variant
        if v is None or v["shape"] == "sphere":
            return float(v["size"][0]) if v else 0.025
        return float(v["size"][1] if v["shape"] == "cylinder" else v["size"][2])

    def edit_scene(self, spec):
        super().edit_scene(spec)
        v = self._variant or self.sample_variant(np.random.default_rng(0))
        scene.set_object_shape(spec, self.geom_types[v["shape"]], v["size"], v["mass"], v["friction"])
        scene.add_bumps(spec, v["bump_centres"], v["bump_halves"])
        self._built_variant = v

    def compile_variant(self, v: dict) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """A freshly compiled model of variant ``v``'s scene, mocap welds reset as at set-up."""
        current, self._variant = self._variant, v
        try:
            model = self.build_spec().compile()
        finally:
            self._variant = current
        data = mujoco.MjData(model)
        model.vis.global_.offwidth = self.width
        model.vis.global_.offheight = self.height
        self._utils.reset_mocap_welds(model, data)
        return model, data

    def write_variant(self, model: mujoco.MjModel, data: mujoco.MjData, v: dict) -> None:
        """Write variant ``v`` into a model compiled for its number of bumps."""
        scene.set_object(model, self.geom_types[v["shape"]], v["size"], v["mass"], v["friction"])
        scene.set_bumps(model, v["bump_centres"], v["bump_halves"])
        # Subtree masses, invweights, dof_M0, model statistics, as the compiler computes them: from a reset
        # data (mj_setConst reads the mocap bodies' poses from it).
        mujoco.mj_resetData(model, data)
        mujoco.mj_setConst(model, data)

    def _initialize_simulation(self):
        super()._initialize_simulation()
        self._compiled[self.variant_key(self._built_variant)] = (self.model, self.data, self._model_names)

    def _use_variant(self, v: dict) -> None:
        """Make ``self.model`` the episode's scene: the model compiled for its bump count, ``v`` written in."""
        key = self.variant_key(v)
        if key not in self._compiled:
            model, data = self.compile_variant(v)
            self._compiled[key] = (model, data, self._utils.MujocoModelNames(model))
        model, data, names = self._compiled[key]
        self.write_variant(model, data, v)
        if model is self.model:
            return
        self.model, self.data, self._model_names = model, data, names
        self._resolve_addresses()
        if self.mujoco_renderer is not None:
            # The viewers hold the other model's scene and GL context; close() alone keeps them (closed:
            # they render black), so drop them too and let the next render make new ones.
            self.mujoco_renderer.close()
            self.mujoco_renderer._viewers.clear()
            self.mujoco_renderer.viewer = None
            self.mujoco_renderer.model, self.mujoco_renderer.data = self.model, self.data

    def variant(self) -> dict:
        """The object and bumps of the current episode."""
        return dict(self._variant) if self._variant is not None else {}

    def _reset_sim(self):
        self._variant = self.sample_variant(self.np_random)
        self._use_variant(self._variant)
        return super()._reset_sim()

    def sample_goal(self):
        return self.fixed_goal.copy()
