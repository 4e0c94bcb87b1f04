"""Scripted demonstrators for the robosuite port: the Fetch pick-and-place state machine on the Panda.

The robosuite tasks keep the first 11 observation numbers in the Fetch layout (eef 3, cube 3, cube minus
eef 3, two finger openings) and the same action semantics (xyz x 5 cm, gripper positive opens), so the
Fetch :class:`~reskill_bench.tasks.fetch.demonstrators.PickAndPlaceDemonstrator` runs on them; the
subclasses only retune it for the Panda's OSC arm, which lags its target more than Fetch's mocap does,
and for robosuite's smaller cubes (4 cm).

* ``robosuite-lift``: grasp the cube and carry it to the goal 6 cm above its start (Lift succeeds above 4 cm).
* ``robosuite-pick-place``: grasp, carry, put it down at the goal and let go (also the scripted row of
  every robosuite downstream task: Stack, slippery, obstacle).
"""

from __future__ import annotations

import numpy as np

from reskill_bench.tasks.demonstrators import DEFAULT_NOISE
from reskill_bench.tasks.fetch.demonstrators import PickAndPlaceDemonstrator


class RobosuitePickAndPlace(PickAndPlaceDemonstrator):
    """Pick-and-place retuned for the Panda under OSC position control."""

    name = "robosuite-pick-place"
    gain = 8.0  # the OSC target already leads the hand: a softer gain avoids overshoot
    hover = 0.05
    carry_clearance = 0.06
    #: how far below the cube centre the descent aims: the OSC arm stops short of its target (gravity,
    #: finite gain), and a grasp 1.5 cm high holds only the cube's top edge
    grasp_depth = 0.015
    release_wait = 8  # the Panda's fingers open slower than Fetch's: back off only once they have let go

    def _move(self, grip, target, speed=None):
        if self._phase in ("descend", "grasp"):
            target = np.asarray(target, dtype=np.float64) - [0.0, 0.0, self.grasp_depth]
        return super()._move(grip, target, speed)


class RobosuiteLift(RobosuitePickAndPlace):
    """Grasp and lift: the same machine with a goal in the air, held there to the horizon (never released)."""

    name = "robosuite-lift"
    release_at_goal = False


def make_pick_place(noise: float = DEFAULT_NOISE, **kwargs) -> RobosuitePickAndPlace:
    return RobosuitePickAndPlace(noise=noise, **kwargs)


def make_lift(noise: float = DEFAULT_NOISE, **kwargs) -> RobosuiteLift:
    return RobosuiteLift(noise=noise, **kwargs)


FACTORIES = {"robosuite-lift": make_lift, "robosuite-pick-place": make_pick_place}
