"""Scripted demonstrators for the Fetch suite: push, pick-and-place and hook.

Each demonstrator is a small state machine over the goal-env observation dict. It reads only

* the first 25 numbers of ``obs["observation"]`` (the stock Gymnasium-Robotics layout: grip pos 3, object
  pos 3, object rel pos 3, fingers 2, object euler 3, object velp 3, object velr 3, grip velp 3, finger vel 2),
* ``obs["desired_goal"]``,
* and, for ``hook``, the hook block that follows (numbers 25..40: position, position relative to the
  gripper, euler angles, linear and angular velocity),

so the same controllers run unchanged on every task that keeps that layout: the demonstration tasks they
collect data on and the downstream tasks where they serve as the evaluation-only ``scripted`` baseline.

Exploration noise is the shared smooth noise (:class:`~reskill_bench.tasks.demonstrators.SmoothNoise`), added
to the xyz part of the action. The controllers are closed-loop, so noise bends the path without breaking the
task; phases where a few millimetres matter (closing on an object) scale the noise down. ``noise=0`` gives
the noise-free controller.

The Fetch suite registers them (:data:`FETCH_DEMONSTRATORS`) with the suite-neutral registry of
:mod:`reskill_bench.tasks.demonstrators`; get one by name with its ``get_demonstrator``. A change to a
controller's behaviour bumps that module's ``VERSION`` (datasets in the artifact store are keyed by it).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from reskill_bench.tasks.demonstrators import DEFAULT_NOISE, Demonstrator, SmoothNoise

__all__ = ["PushDemonstrator", "PickAndPlaceDemonstrator", "HookDemonstrator", "FETCH_DEMONSTRATORS"]

# Indices into the stock 25-d observation.
GRIP = slice(0, 3)
OBJ = slice(3, 6)
FINGERS = slice(9, 11)
# The hook block appended after it (40-d hook observations).
HOOK_POS = slice(25, 28)
HOOK_EULER = slice(31, 34)

OPEN, CLOSE = 1.0, -1.0


class _ScriptedBase:
    """Shared machinery: the phase, the noise path, and the action assembly."""

    name = "base"
    #: every phase of the state machine, in order (datasets record the phase index of each step)
    phases: tuple[str, ...] = ("start",)
    final_phases: tuple[str, ...] = ()
    first_phase = "start"
    #: proportional gain from a position error (m) to an action (1 = 5 cm): 10 closes ~half the gap a step
    gain = 10.0
    max_speed = 1.0
    #: distance (m) to a phase's target below which the noise fades linearly to zero
    noise_fade = 0.05

    def __init__(self, noise: float = DEFAULT_NOISE, noise_period: float = 25.0):
        self.noise = float(noise)
        self._noise = SmoothNoise(self.noise, period=noise_period)
        self._phase = self.first_phase
        self._steps_in_phase = 0
        self.t = 0

    def reset(self, rng: np.random.Generator) -> None:
        self._noise.reset(rng)
        self._phase = self.first_phase
        self._steps_in_phase = 0
        self.t = 0
        self._reset_state()

    def _reset_state(self) -> None:
        """Controller-specific per-episode state."""

    @property
    def phase(self) -> str:
        return self._phase

    @property
    def in_final_phase(self) -> bool:
        return self._phase in self.final_phases

    @property
    def phase_index(self) -> int:
        return self.phases.index(self._phase)

    def _go(self, phase: str) -> None:
        if phase != self._phase:
            self._phase, self._steps_in_phase = phase, 0

    def _move(self, grip: np.ndarray, target: np.ndarray, speed: float | None = None) -> np.ndarray:
        """xyz action moving the gripper towards ``target`` (a P-controller with a per-axis speed cap)."""
        err = np.asarray(target) - grip
        self._target_dist = float(np.linalg.norm(err))
        cap = self.max_speed if speed is None else speed
        # Clip per axis rather than rescale: a long horizontal move keeps full authority over height.
        return np.clip(self.gain * err, -cap, cap)

    def act(self, obs: dict) -> np.ndarray:
        o = np.asarray(obs["observation"], dtype=np.float64)
        goal = np.asarray(obs["desired_goal"], dtype=np.float64)
        self._target_dist = np.inf
        xyz, grip_cmd, noise_gain = self._control(o, goal)
        # Fade the noise in the last few cm to a phase's target: the path varies, the endpoint does not
        # (a P-controller would otherwise settle noise/gain away from it, up to 5 cm at amplitude 0.5).
        noise = self._noise() * noise_gain * min(1.0, self._target_dist / self.noise_fade)
        self.t += 1
        self._steps_in_phase += 1
        action = np.empty(4, dtype=np.float32)
        action[:3] = np.clip(xyz + noise, -1.0, 1.0)
        action[3] = grip_cmd
        return action

    def _control(self, o: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, float, float]:
        """(xyz action before noise, gripper command, noise gain) for this step; may change the phase."""
        raise NotImplementedError


class PushDemonstrator(_ScriptedBase):
    """Push the block along the table to the goal with closed fingers.

    Phases: ``approach`` (above the point behind the block, on the far side from the goal), ``descend``
    (down to block height there), ``push`` (drive through the block towards the goal, steering so the
    block stays on the gripper-goal line). If the block slips off the gripper's line it goes back to
    ``approach``. Works with the fingers held closed (slippery push) since it never opens them.
    """

    name = "push"
    phases = ("approach", "descend", "push")
    first_phase = "approach"
    final_phases = ("push",)
    #: gripper-to-block-centre distance behind the block when pushing (half block + finger)
    contact = 0.045
    hover = 0.08  # travel height above the block centre: 5.5 cm over its top, clear of the noise's dips
    clear = 0.045  # below this height above the block centre, next to it, rise before travelling
    push_speed = 0.8  # action units (0.8 = 4 cm per step)
    hold_radius = 0.015  # block this close to the goal (xy): hold still
    steer_gain = 15.0

    def _control(self, o, goal):
        grip, block = o[GRIP], o[OBJ]
        to_goal = goal[:2] - block[:2]
        dist = float(np.linalg.norm(to_goal))
        u = to_goal / dist if dist > 1e-6 else np.array([1.0, 0.0])
        behind = np.r_[block[:2] - u * (self.contact + 0.02), block[2]]
        lateral = float(abs(np.cross(u, grip[:2] - block[:2])))
        along = float(np.dot(grip[:2] - block[:2], u))  # negative when behind the block

        if self._phase == "approach":
            if np.linalg.norm(grip[:2] - behind[:2]) < 0.02:
                self._go("descend")
            elif np.linalg.norm(grip[:2] - block[:2]) < 0.07 and grip[2] < block[2] + self.clear:
                # Low beside the block but not behind it: rise in place (smoothly) before travelling.
                return self._move(grip, np.r_[grip[:2], block[2] + self.hover]), CLOSE, 0.3
            return self._move(grip, behind + [0.0, 0.0, self.hover]), CLOSE, 1.0
        if self._phase == "descend":
            if grip[2] - block[2] < 0.015:
                self._go("push")
            elif np.linalg.norm(grip[:2] - behind[:2]) > 0.04:
                self._go("approach")
            return self._move(grip, behind), CLOSE, 0.3
        # push: drive forwards along u from just behind the block, steering back onto the block-goal line.
        if dist < self.hold_radius:
            # There: stop pushing so the block is not carried past the goal, and hold still to the horizon.
            return np.zeros(3), CLOSE, 0.0
        if lateral > 0.035 or along > -0.01:
            self._go("approach")
            return self._move(grip, np.r_[grip[:2], block[2] + self.hover]), CLOSE, 0.3
        speed = min(self.push_speed, 0.15 + 5.0 * dist)
        line = np.r_[block[:2] - u * self.contact, block[2]]
        forward = np.r_[u * speed, 0.0]
        return np.clip(forward + self.steer_gain * (line - grip), -1.0, 1.0), CLOSE, 0.4


class PickAndPlaceDemonstrator(_ScriptedBase):
    """Grasp the block, carry it above the goal at a safe height, lower it and let go.

    Phases: ``approach`` (above the block, fingers open), ``descend``, ``grasp`` (close), ``lift``,
    ``carry`` (to above the goal), ``lower`` (to the goal), ``release`` (open, back off upwards). A block
    lost on the way sends it back to ``approach``. The carry height clears tray walls and stacked blocks,
    so the same controller serves table cleanup and pyramid stacking.
    """

    name = "pick-and-place"
    phases = ("approach", "descend", "grasp", "lift", "carry", "lower", "release")
    first_phase = "approach"
    final_phases = ("lower", "release")
    hover = 0.06
    carry_clearance = 0.08
    retreat = 0.08  # gripper height above the released block while holding still
    #: let go once the block is at the goal; False keeps holding it there (a goal in the air: lifting)
    release_at_goal = True
    release_wait = 2  # steps with the fingers opening before backing off

    def _reset_state(self) -> None:
        self._lost = 0
        self._grasp_z = 0.0

    def _control(self, o, goal):
        grip, block, fingers = o[GRIP], o[OBJ], o[FINGERS]
        rel = block - grip
        width = float(fingers.sum())
        held = np.linalg.norm(rel) < 0.03 and 0.02 < width < 0.07
        p = self._phase
        if p in ("lift", "carry", "lower") and not held:
            self._lost += 1
            if self._lost > 2:  # dropped it: start over
                self._go("approach")
                p = self._phase
        else:
            self._lost = 0

        if p == "approach":
            above = block + [0.0, 0.0, self.hover]
            if np.linalg.norm(grip[:2] - block[:2]) < 0.015:
                self._go("descend")
            # Stay high while travelling so the open fingers never sweep the block away.
            target = above if grip[2] > block[2] + 0.03 or np.linalg.norm(grip[:2] - block[:2]) > 0.04 else grip
            return self._move(grip, target), OPEN, 1.0
        if p == "descend":
            target = block.copy()
            if np.linalg.norm(rel[:2]) > 0.03:
                self._go("approach")
            if abs(rel[2]) < 0.008 or (self._steps_in_phase > 8 and abs(rel[2]) < 0.02):
                self._go("grasp")
            return self._move(grip, target), OPEN, 0.15
        if p == "grasp":
            if self._steps_in_phase >= 3:
                self._grasp_z = float(block[2])
                self._go("lift")
            return self._move(grip, block), CLOSE, 0.0
        carry_z = max(goal[2], self._grasp_z) + self.carry_clearance
        if p == "lift":
            if block[2] > self._grasp_z + 0.03 or block[2] > carry_z - 0.02:
                self._go("carry")
            return np.array([0.0, 0.0, 1.0]) * 0.8, CLOSE, 0.2
        if p == "carry":
            # Carry high only when the goal is far: near the goal, go straight there.
            far = np.linalg.norm(goal[:2] - block[:2]) > 0.04
            target = np.r_[goal[:2] - rel[:2], carry_z - rel[2]] if far else goal - rel
            if not far:
                self._go("lower")
            return self._move(grip, target), CLOSE, 1.0
        if p == "lower":
            target = goal - rel
            if np.linalg.norm(block - goal) < 0.01 and self.release_at_goal:
                self._go("release")
            if np.linalg.norm(goal[:2] - block[:2]) > 0.06:
                self._go("carry")
            return self._move(grip, target, 0.6), CLOSE, 0.3
        # release: open, then back off to ``retreat`` above the block and hold still there, so a run to the
        # horizon keeps the block at the goal (collection records the steps after success too).
        if self._steps_in_phase <= self.release_wait:
            return np.zeros(3), OPEN, 0.0
        return self._move(grip, np.r_[grip[:2], block[2] + self.retreat], 0.5), OPEN, 0.0


class HookDemonstrator(_ScriptedBase):
    """Grasp the L-shaped hook, lift it over the block, put its head behind the block and sweep the
    block back to the goal.

    Reads the hook block of a 40-d observation (numbers 25..40; the shaft centre and its euler angles).
    The hook's head points +y at the shaft's +x end, so the block is swept by the head's inner face while
    the shaft, on the block's -y side, can also nudge it +y towards the goal.

    Phases: ``approach`` (above the grasp point on the shaft, fingers open), ``descend``, ``grasp``,
    ``lift``, ``reach`` (hook head past the block, shaft beside it), ``lower``, ``sweep`` (pull back
    along -x, steering y), then holding still in ``sweep`` once the block is there.
    """

    name = "hook"
    #: its own dataset version (see ``tasks.demonstrators.version``): 4 holds the gripper at its grasp height
    #: in the sweep (0.89 -> 0.96 of fetch-hook, noise-free)
    version = 4
    phases = ("approach", "descend", "grasp", "lift", "reach", "lower", "sweep")
    first_phase = "approach"
    final_phases = ("sweep",)
    #: grasp point on the shaft, measured from the shaft centre towards the robot (-x)
    grasp_offset = 0.165
    #: shaft centre relative to the block when the head is set behind it
    reach_offset = np.array([-0.125, -0.058])
    lift_height = 0.10  # hook centre above the table while travelling over the block
    #: how far (m) from the goal the sweep drives the block, along x
    head_to_block = 0.04

    def _reset_state(self) -> None:
        self._grip_to_hook = None
        self._shaft_y = None
        self._extra_reach = 0.0

    def _grasp_point(self, hook, yaw):
        axis = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        return hook - axis * self.grasp_offset

    def _control(self, o, goal):
        if o.shape[0] < 34:
            raise ValueError("the hook demonstrator needs the 40-d hook observation (hook pose at 25..34)")
        grip, block, fingers = o[GRIP], o[OBJ], o[FINGERS]
        hook, yaw = o[HOOK_POS], float(o[HOOK_EULER][2])
        p = self._phase
        if p == "approach":
            gp = self._grasp_point(hook, yaw)
            self._hook_rest_z = hook[2]  # the hook lies on the table here: its resting height
            above = gp + [0.0, 0.0, 0.06]
            if np.linalg.norm(grip[:2] - gp[:2]) < 0.012:
                self._go("descend")
            return self._move(grip, above), OPEN, 1.0
        if p == "descend":
            gp = self._grasp_point(hook, yaw)
            if np.linalg.norm(grip[:2] - gp[:2]) > 0.03:
                self._go("approach")
            if grip[2] - gp[2] < 0.006 or (self._steps_in_phase > 10 and grip[2] - gp[2] < 0.015):
                self._go("grasp")
            return self._move(grip, gp), OPEN, 0.1
        if p == "grasp":
            if self._steps_in_phase >= 4:
                self._grip_to_hook = hook - grip
                self._go("lift")
            return np.zeros(3), CLOSE, 0.0
        offset = hook - grip  # the hook's pose in the hand, as it actually sits now
        held = fingers.sum() > 0.02 and np.linalg.norm(offset - self._grip_to_hook) < 0.05
        if not held:
            self._go("approach")
            self._grip_to_hook = None
            return np.array([0.0, 0.0, 0.5]), OPEN, 0.0
        rest_z = self._hook_rest_z
        if p == "lift":
            if hook[2] > rest_z + self.lift_height - 0.02:
                self._go("reach")
            return self._move(grip, np.r_[grip[:2], rest_z + self.lift_height - offset[2]]), CLOSE, 0.2
        # The hook target: head behind the block, shaft beside it on its -y side (lower if the goal is +y).
        if self._shaft_y is None:
            self._shaft_y = block[1] + self.reach_offset[1]
        hook_target = np.array([block[0] + self.reach_offset[0] + self._extra_reach, self._shaft_y, rest_z])
        if p == "reach":
            t = hook_target + [0.0, 0.0, self.lift_height]
            err = t[:2] - hook[:2]
            # The head must be clear of the block before it comes down: never lower while short in x.
            slack = 0.006 if self._steps_in_phase < 15 else 0.012  # the arm lags most at full stretch
            if err[0] < slack and abs(err[1]) < 0.012:
                self._go("lower")
            return self._move(grip, t - offset), CLOSE, 0.6
        if p == "lower":
            if hook[2] < rest_z + 0.01:
                self._go("sweep")
            elif self._steps_in_phase > 12:  # the head came down on the block: lift, reach further, retry
                self._extra_reach += 0.015
                self._go("reach")
            return self._move(grip, hook_target - offset, 0.6), CLOSE, 0.2
        # sweep: drive the block towards the goal with the head (x) and the shaft (+y).
        err = goal[:2] - block[:2]
        # +y: the shaft pushes the block; -y: the head's face drags it along by friction.
        target = np.array([hook[0] + np.clip(err[0], -0.04, 0.0), hook[1] + np.clip(err[1], -0.02, 0.02), rest_z])
        target -= offset
        # Hold the gripper at its grasp height, not at "hook at rest" through the current offset: when the
        # hook pitched in the grasp (head up) that pressed the fingertips into the table, whose drag pitched
        # it further until the head rode over the block.
        target[2] = rest_z - self._grip_to_hook[2]
        return self._move(grip, target, 0.5), CLOSE, 0.3


FETCH_DEMONSTRATORS: dict[str, Callable[..., Demonstrator]] = {
    "push": PushDemonstrator,
    "pick-and-place": PickAndPlaceDemonstrator,
    "hook": HookDemonstrator,
}
