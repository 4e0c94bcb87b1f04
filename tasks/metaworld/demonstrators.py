"""Meta-World's own expert policies as suite demonstrators.

``metaworld.policies`` holds a scripted expert for every Meta-World task; each reads the flat 39-d
observation. A task's ``skill_state(obs)`` (observation ++ desired goal) is exactly that vector, so the
expert runs on the goal-env dict unchanged. Exploration noise is the demonstrators' shared smooth noise
(:class:`~reskill_bench.tasks.demonstrators.SmoothNoise`) added to the xyz action, so noisy
demonstrations are different smooth paths rather than jitter.

The experts are closed-loop policies without exposed phases: each demonstrator has the single phase
``expert``, which is also its final phase, so collection ends an episode at the task's first success.
"""

from __future__ import annotations

import importlib

import numpy as np

from reskill_bench.tasks.demonstrators import DEFAULT_NOISE, SmoothNoise

#: demonstrator name -> the expert policy class in ``metaworld.policies``
EXPERTS = {
    "metaworld-push": "SawyerPushV3Policy",
    "metaworld-pick-place": "SawyerPickPlaceV3Policy",
    "metaworld-push-wall": "SawyerPushWallV3Policy",
    "metaworld-pick-place-wall": "SawyerPickPlaceWallV3Policy",
    "metaworld-shelf-place": "SawyerShelfPlaceV3Policy",
}


class MetaWorldExpert:
    """A Meta-World expert policy plus smooth xyz exploration noise (``noise=0``: the expert as shipped)."""

    phases = ("expert",)
    final_phases = ("expert",)
    #: distance (m) to the object or goal below which the noise fades linearly to zero
    noise_fade = 0.05

    def __init__(self, name: str, noise: float = DEFAULT_NOISE, noise_period: float = 25.0):
        if name not in EXPERTS:
            raise KeyError(name)
        policies = importlib.import_module("metaworld.policies")  # lazy: metaworld loads only when used
        self.name = name
        self.noise = float(noise)
        self.policy = getattr(policies, EXPERTS[name])()
        self._noise = SmoothNoise(self.noise, period=noise_period)
        self.t = 0

    def reset(self, rng: np.random.Generator) -> None:
        self._noise.reset(rng)
        self.t = 0
        self._rest_z = None

    @property
    def phase(self) -> str:
        return "expert"

    @property
    def phase_index(self) -> int:
        return 0

    @property
    def in_final_phase(self) -> bool:
        return True

    def act(self, obs: dict) -> np.ndarray:
        flat = np.concatenate([np.asarray(obs["observation"], np.float64), np.asarray(obs["desired_goal"], np.float64)])
        action = np.clip(np.asarray(self.policy.get_action(flat), dtype=np.float64), -1.0, 1.0)
        # Fade the noise within a few cm of the expert's two targets, the object (to grasp or touch it) and
        # the goal (to settle there), as the Fetch controllers do near a phase's target: the path varies,
        # the grasp and the endpoint do not. Hand-to-object counts in xy (the experts line up above the
        # object, then descend) and only while the object rests, or the noise would be off for the carry.
        hand, obj, goal = flat[0:3], flat[4:7], flat[-3:]
        if self._rest_z is None:
            self._rest_z = float(obj[2])  # the object's height at rest, where the episode starts it
        resting = obj[2] < self._rest_z + 0.02
        near = min(float(np.linalg.norm(hand[:2] - obj[:2])) if resting else np.inf,
                   float(np.linalg.norm(obj - goal)))
        action[:3] = np.clip(action[:3] + self._noise() * min(1.0, near / self.noise_fade), -1.0, 1.0)
        self.t += 1
        return action.astype(np.float32)


def factory(name: str):
    """A ``get_demonstrator``-style constructor for expert ``name``."""
    def make(noise: float = DEFAULT_NOISE, **kwargs) -> MetaWorldExpert:
        return MetaWorldExpert(name, noise=noise, **kwargs)
    make.__name__ = f"make_{name.replace('-', '_')}"
    return make
