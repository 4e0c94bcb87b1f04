"""Scene edits on the stock Gymnasium-Robotics Fetch assets, through ``mujoco.MjSpec``.

Every Fetch scene starts from one of the installed stock models (``push.xml`` or ``pick_and_place.xml``,
which include the installed ``robot.xml``/``shared.xml`` and meshes) and is edited in memory: the assets are
referenced where pip put them, never copied into this repository. Scenes that change every episode
(Complex Hook) are written into an already compiled model instead (the runtime edits at the end).
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

try:  # gymnasium_robotics prints a notice about its Adroit envs on import; none of them is used here
    import farama_notifications

    farama_notifications.notifications.pop("gymnasium_robotics", None)
except ImportError:
    pass
import gymnasium_robotics  # noqa: E402

FETCH_ASSETS = os.path.join(os.path.dirname(gymnasium_robotics.__file__), "envs", "assets", "fetch")

# The suite's larger table (docs/tasks.md): centre (1.35, 0.75, 0.2), half-size 0.35 x 0.55 x 0.2, top at z = 0.4.
LARGE_TABLE = ((1.35, 0.75, 0.2), (0.35, 0.55, 0.2))
# The hook tasks also need table under x = 1.85, where the object starts.
HOOK_TABLE = ((1.45, 0.75, 0.2), (0.45, 0.55, 0.2))
TABLE_TOP = 0.4

BOX, SPHERE, CYLINDER = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CYLINDER


def stock_path(name: str) -> str:
    """Path of an installed stock Fetch model, e.g. ``stock_path("push.xml")``."""
    return os.path.join(FETCH_ASSETS, name)


def load_stock(name: str) -> mujoco.MjSpec:
    """Parse an installed stock Fetch model into an editable spec."""
    return mujoco.MjSpec.from_file(stock_path(name))


def set_table(spec: mujoco.MjSpec, centre: Sequence[float], half_size: Sequence[float]) -> None:
    """Move and resize the stock table (body ``table0`` and its one box geom)."""
    table = spec.body("table0")
    table.pos = list(centre)
    table.geoms[0].size = list(half_size)


def set_sliding_friction(spec: mujoco.MjSpec, sliding: float) -> None:
    """Set the sliding friction coefficient of every geom in the scene (torsional and rolling kept)."""
    for geom in spec.geoms:
        geom.friction = [sliding, geom.friction[1], geom.friction[2]]


def add_free_body(
    spec: mujoco.MjSpec,
    name: str,
    pos: Sequence[float],
    geom_type: mujoco.mjtGeom,
    size: Sequence[float],
    mass: float,
    rgba: Sequence[float],
    friction: float = 1.0,
) -> mujoco.MjsBody:
    """A free-floating single-geom object with a site at its centre, laid out like the stock ``object0``."""
    body = spec.worldbody.add_body(name=name, pos=list(pos))
    body.add_freejoint(name=f"{name}:joint")
    body.joints[0].damping = 0.01
    body.add_geom(
        name=name, type=geom_type, size=_pad3(size), mass=mass, rgba=list(rgba), condim=3,
        friction=[friction, 0.005, 0.0001],
    )
    body.add_site(name=name, pos=[0, 0, 0], size=[0.02, 0.02, 0.02], rgba=[1, 0, 0, 0], type=SPHERE)
    return body


def set_object_shape(
    spec: mujoco.MjSpec, geom_type: mujoco.mjtGeom, size: Sequence[float], mass: float, friction: float
) -> None:
    """Replace the stock ``object0`` cube by another primitive (box, sphere or cylinder)."""
    geom = spec.geom("object0")
    geom.type = geom_type
    geom.size = _pad3(size)
    geom.mass = mass
    geom.friction = [friction, geom.friction[1], geom.friction[2]]


@dataclass(frozen=True)
class TrayGeometry:
    """A square tray: a flat base and four walls sloping outwards from its edges."""

    centre: tuple[float, float, float] = (1.4, 1.06, 0.41)  # centre of the base box
    base_half: float = 0.12  # 24 x 24 cm base
    base_half_thickness: float = 0.01
    wall_height: float = 0.05
    wall_half_thickness: float = 0.005
    slope: float = math.radians(30.0)  # outward tilt of each wall from vertical

    @property
    def base_top(self) -> float:
        return self.centre[2] + self.base_half_thickness

    @property
    def inner_half(self) -> float:
        """Half-width of the flat footprint inside the walls' feet."""
        return self.base_half - 2 * self.wall_half_thickness


def add_tray(spec: mujoco.MjSpec, tray: TrayGeometry) -> mujoco.MjsBody:
    """A fixed tray (base and four sloped walls, all colliding) on the table."""
    body = spec.worldbody.add_body(name="tray", pos=list(tray.centre))
    rgba = [0.55, 0.4, 0.25, 1.0]
    body.add_geom(
        name="tray:base", type=BOX, size=[tray.base_half, tray.base_half, tray.base_half_thickness], rgba=rgba,
        condim=3,
    )
    half_h = tray.wall_height / 2
    # Each wall is a thin box whose foot sits on the base edge, rotated about the edge by `slope`.
    # The wall's centre is half a wall up its (tilted) length, so it leans outwards.
    out = half_h * math.sin(tray.slope)
    up = half_h * math.cos(tray.slope)
    edge = tray.base_half - tray.wall_half_thickness
    for name, (dx, dy), axis in (
        ("x+", (1, 0), (0, 1, 0)),
        ("x-", (-1, 0), (0, -1, 0)),
        ("y+", (0, 1), (-1, 0, 0)),
        ("y-", (0, -1), (1, 0, 0)),
    ):
        pos = [dx * (edge + out), dy * (edge + out), tray.base_half_thickness + up]
        size = [tray.wall_half_thickness, tray.base_half + out, half_h] if dx else [
            tray.base_half + out, tray.wall_half_thickness, half_h]
        half_angle = tray.slope / 2
        quat = [math.cos(half_angle), *(math.sin(half_angle) * a for a in axis)]
        body.add_geom(name=f"tray:wall{name}", type=BOX, size=size, pos=pos, quat=quat, rgba=rgba, condim=3)
    return body


@dataclass(frozen=True)
class HookGeometry:
    """An L-shaped hook lying flat: a shaft along x and a head along +y at the shaft's far (+x) end."""

    shaft_length: float = 0.4
    head_length: float = 0.1
    half_thickness: float = 0.015  # square cross-section, 3 cm: graspable by the Fetch fingers
    mass: float = 0.5

    @property
    def head_offset(self) -> np.ndarray:
        """Centre of the head in the hook frame (the frame's origin is the shaft's centre)."""
        return np.array([self.shaft_length / 2 - self.half_thickness, self.head_length / 2, 0.0])


def add_hook(spec: mujoco.MjSpec, hook: HookGeometry, pos: Sequence[float]) -> mujoco.MjsBody:
    """A free L-shaped hook; its site ``hook`` marks the shaft centre."""
    body = spec.worldbody.add_body(name="hook", pos=list(pos))
    body.add_freejoint(name="hook:joint")
    body.joints[0].damping = 0.01
    t = hook.half_thickness
    rgba = [0.2, 0.3, 0.8, 1.0]
    shaft_mass = hook.mass * hook.shaft_length / (hook.shaft_length + hook.head_length)
    body.add_geom(name="hook:shaft", type=BOX, size=[hook.shaft_length / 2, t, t], rgba=rgba, condim=4,
                  mass=shaft_mass)
    body.add_geom(name="hook:head", type=BOX, size=[t, hook.head_length / 2, t], pos=list(hook.head_offset),
                  rgba=rgba, condim=4, mass=hook.mass - shaft_mass)
    body.add_site(name="hook", pos=[0, 0, 0], size=[0.01, 0.01, 0.01], rgba=[1, 0, 0, 0], type=SPHERE)
    return body


def add_bumps(spec: mujoco.MjSpec, centres: np.ndarray, half_sizes: np.ndarray) -> None:
    """Small fixed boxes resting on the table top ("bumps" the object and hook must pass over or around)."""
    for k, (c, h) in enumerate(zip(centres, half_sizes)):
        spec.worldbody.add_geom(
            name=f"bump{k}", type=BOX, size=list(h), pos=[c[0], c[1], TABLE_TOP + h[2]],
            rgba=[0.3, 0.3, 0.3, 1.0], condim=3,
        )


def _pad3(size: Sequence[float]) -> list[float]:
    size = list(size)
    return size + [0.0] * (3 - len(size))


# -------------------------------------------------------------------------------------------------
# Runtime edits of a compiled model
# -------------------------------------------------------------------------------------------------
# Changing a geom's size, mass or position in a compiled model is only half the job: the compiler derived
# more arrays from them (bounding sphere and box, body inertia, the body's bounding-volume hierarchy used
# by the collision midphase, and the constants mj_setConst computes). The functions below write a value
# together with everything the compiler derives from it, with the compiler's own arithmetic (MuJoCo 3.3,
# src/user/user_objects.cc), so the edited model equals a fresh compile array for array; then call
# ``mujoco.mj_setConst``. tests/test_hook_scene.py checks the equality against fresh compiles.
_MJ_EPS = 1e-14  # the compiler's mjEPS
_MJ_MAXVAL = 1e10  # mjMAXVAL, where the compiler starts a node's bounds


def primitive_bounds(geom_type: int, size: Sequence[float]) -> tuple[float, list[float]]:
    """(rbound, aabb as centre and half-size) of a box, sphere or cylinder, as the compiler computes them."""
    s0, s1, s2 = (float(s) for s in size)
    if geom_type == SPHERE:
        rbound, top = s0, (s0, s0, s0)
    elif geom_type == CYLINDER:
        rbound, top = math.sqrt(s0 * s0 + s1 * s1), (s0, s0, s1)
    elif geom_type == BOX:
        rbound, top = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2), (s0, s1, s2)
    else:
        raise ValueError(f"runtime edits support box, sphere and cylinder geoms, not type {geom_type}")
    low = [-t for t in top]
    return rbound, [(t + lo) / 2 for t, lo in zip(top, low)] + [(t - lo) / 2 for t, lo in zip(top, low)]


def primitive_inertia(geom_type: int, size: Sequence[float], mass: float) -> list[float]:
    """Principal moments of a solid box, sphere or cylinder of ``mass``, as the compiler computes them."""
    s0, s1, s2 = (float(s) for s in size)
    if geom_type == SPHERE:
        return [2 * mass * s0 * s0 / 5] * 3
    if geom_type == CYLINDER:
        height = 2 * s1
        side = mass * (3 * s0 * s0 + height * height) / 12
        return [side, side, mass * s0 * s0 / 2]
    if geom_type == BOX:
        s00, s11, s22 = s0 * s0, s1 * s1, s2 * s2
        return [mass * (s11 + s22) / 3, mass * (s00 + s22) / 3, mass * (s00 + s11) / 3]
    raise ValueError(f"runtime edits support box, sphere and cylinder geoms, not type {geom_type}")


def set_geom_size(model: mujoco.MjModel, geom: int, size: Sequence[float]) -> None:
    """Resize a primitive geom, with its bounding sphere and box (call :func:`rebuild_body_bvh` after)."""
    size = _pad3(size)
    model.geom_size[geom] = size
    model.geom_rbound[geom], model.geom_aabb[geom] = primitive_bounds(model.geom_type[geom], size)


def set_single_geom_body(model: mujoco.MjModel, geom: int, geom_type: int, size: Sequence[float], mass: float,
                         friction: float) -> None:
    """Make a body's only geom a box, sphere or cylinder of ``size``, ``mass`` and sliding ``friction``; the
    body's inertia and bounding-volume hierarchy follow (the compiler copies a lone geom's inertia to its
    body). A primitive's type has no compiled data of its own, so it can change here too."""
    body = model.geom_bodyid[geom]
    if model.body_geomnum[body] != 1:
        raise ValueError("set_single_geom_body needs a body with exactly one geom")
    if model.geom_type[geom] not in (BOX, SPHERE, CYLINDER):
        raise ValueError(f"geom {geom} is not a box, sphere or cylinder")
    model.geom_type[geom] = geom_type
    set_geom_size(model, geom, size)
    model.geom_friction[geom, 0] = friction
    model.body_mass[body] = mass
    model.body_inertia[body] = primitive_inertia(model.geom_type[geom], model.geom_size[geom], mass)
    rebuild_body_bvh(model, body)


def set_static_box(model: mujoco.MjModel, geom: int, pos: Sequence[float], half_size: Sequence[float]) -> None:
    """Move and resize a box geom (call :func:`rebuild_body_bvh` on its body after)."""
    model.geom_pos[geom] = pos
    set_geom_size(model, geom, half_size)


def set_object(model: mujoco.MjModel, geom_type: int, size: Sequence[float], mass: float, friction: float) -> None:
    """:func:`set_object_shape` on a compiled model."""
    geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "object0")
    set_single_geom_body(model, geom, geom_type, size, mass, friction)


def set_bumps(model: mujoco.MjModel, centres: np.ndarray, half_sizes: np.ndarray) -> None:
    """:func:`add_bumps` on a compiled model that already has that many bumps: move and resize them."""
    body = None
    for k, (c, h) in enumerate(zip(centres, half_sizes)):
        geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"bump{k}")
        set_static_box(model, geom, [c[0], c[1], TABLE_TOP + h[2]], h)
        body = model.geom_bodyid[geom]
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"bump{len(centres)}") != -1:
        raise ValueError(f"the model has more than {len(centres)} bumps")
    if body is not None:
        rebuild_body_bvh(model, body)


def rebuild_body_bvh(model: mujoco.MjModel, body: int) -> None:
    """Rebuild a body's bounding-volume hierarchy from its geoms' current poses and boxes, as the compiler
    builds it: each node bounds its geoms; a node splits its geoms at the median along its longest axis.

    Supports bodies whose inertial frame and geoms are not rotated (the world body here, and the object).
    """
    adr, num = model.body_bvhadr[body], model.body_bvhnum[body]
    if num <= 0:
        return
    ipos = model.body_ipos[body].tolist()
    first, count = model.body_geomadr[body], model.body_geomnum[body]
    geoms = [g for g in range(first, first + count) if model.geom_contype[g] or model.geom_conaffinity[g]]
    if list(model.body_iquat[body]) != [1, 0, 0, 0] or any(list(model.geom_quat[g]) != [1, 0, 0, 0]
                                                           for g in geoms):
        raise ValueError("rebuild_body_bvh supports unrotated geoms and inertial frames only")
    # Each geom's box corners in the body's inertial frame, and its centre there (the split key).
    corners, centre = {}, {}
    for g in geoms:
        c, h = model.geom_aabb[g].tolist()[:3], model.geom_aabb[g].tolist()[3:]
        offset = [p - q for p, q in zip(model.geom_pos[g].tolist(), ipos)]
        corners[g] = ([c[i] - h[i] + offset[i] for i in range(3)], [c[i] + h[i] + offset[i] for i in range(3)])
        centre[g] = offset
    aabb, child, nodeid, depth = [], [], [], []

    def make(elements: list[int], level: int) -> int:
        low = [min(_MJ_MAXVAL, *(corners[g][0][i] for g in elements)) for i in range(3)]
        high = [max(-_MJ_MAXVAL, *(corners[g][1][i] for g in elements)) for i in range(3)]
        for i in range(3):  # inflate flat boxes
            if abs(low[i] - high[i]) < _MJ_EPS:
                low[i], high[i] = low[i] - _MJ_EPS, high[i] + _MJ_EPS
        index = len(aabb)
        aabb.append([(high[i] + low[i]) / 2 for i in range(3)] + [(high[i] - low[i]) / 2 for i in range(3)])
        child.append([-1, -1])
        nodeid.append(-1)
        depth.append(level)
        if len(elements) == 1:
            nodeid[index] = elements[0]
            return index
        edges = [high[i] - low[i] for i in range(3)]
        axis = 0
        if edges[1] >= edges[0] + _MJ_EPS:
            axis = 1
        if edges[2] >= edges[axis] + _MJ_EPS:
            axis = 2
        # the compiler's order: by centre along the axis (closer than mjEPS counts as equal), then geom order
        order = sorted(elements, key=functools.cmp_to_key(lambda a, b: _split_order(centre, axis, a, b)))
        half = len(order) // 2
        child[index] = [make(order[:half], level + 1), make(order[half:], level + 1)]
        return index

    make(geoms, 0)
    if len(aabb) != num:
        raise ValueError(f"body {body}: rebuilt {len(aabb)} BVH nodes, the model has {num}")
    model.bvh_aabb[adr:adr + num] = aabb
    model.bvh_child[adr:adr + num] = child
    model.bvh_nodeid[adr:adr + num] = nodeid
    model.bvh_depth[adr:adr + num] = depth


def _split_order(centre: dict, axis: int, a: int, b: int) -> int:
    """The compiler's BVH element comparison: centre along ``axis`` beyond mjEPS, else geom order."""
    if abs(centre[a][axis] - centre[b][axis]) > _MJ_EPS:
        return -1 if centre[a][axis] < centre[b][axis] else 1
    return (a > b) - (a < b)
