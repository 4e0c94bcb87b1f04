"""What every suite's scripted demonstrators share: the protocol, the exploration noise and the registry.

A demonstrator is a scripted controller (:class:`Demonstrator`): ``reset(rng)`` at the start of an episode,
then ``act(obs)`` every step. The suites bring their own (``reskill_bench.tasks.fetch.demonstrators``: push,
pick-and-place and hook; the Meta-World experts; the robosuite retunes of Fetch's pick-and-place) and add
them to this registry when they register their tasks (every suite's ``register()``, run on
``import reskill_bench``), so :func:`get_demonstrator` finds any suite's controller by name.

Exploration noise is temporally smooth (:class:`SmoothNoise`, multi-octave value noise, like the Perlin
noise of the original ReSkill collection) and is added to the xyz part of the action; ``noise=0`` gives the
noise-free controller.

Usage::

    demo = get_demonstrator("push", noise=0.5)
    demo.reset(np.random.default_rng(0))
    obs, _ = env.reset(seed=0)
    while True:
        obs, reward, terminated, truncated, info = env.step(demo.act(obs))
        if (info["is_success"] and demo.in_final_phase) or terminated or truncated:
            break
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from reskill_bench.errors import unknown_name

__all__ = [
    "Demonstrator", "SmoothNoise", "DEFAULT_NOISE", "VERSION", "DEMONSTRATORS", "get_demonstrator", "version",
    "list_demonstrators", "register_demonstrator",
]

#: bump when a controller's behaviour (any suite's) or the noise changes: datasets in the artifact store are
#: keyed by it (2: Fetch pick-and-place backs off to a fixed height above the released block and holds still
#: there; 3: Fetch push travels 8 cm above the block and rises smoothly, not by a bang-bang step, when caught
#: low)
#: A change to one controller may instead give that class a later ``version`` of its own (see below).
VERSION = 3


def version(names) -> int:
    """The version a dataset made by the controllers ``names`` is keyed by: :data:`VERSION`, or a later one a
    controller class declares as its own ``version`` (a change to one controller re-keys only its datasets)."""
    return max([VERSION, *(getattr(DEMONSTRATORS[n], "version", VERSION) for n in names)])

#: default exploration amplitude, in action units (1 = 5 cm of mocap displacement): the original's x 0.5
DEFAULT_NOISE = 0.5


@runtime_checkable
class Demonstrator(Protocol):
    """A scripted controller: ``reset(rng)`` at the start of an episode, then ``act(obs)`` every step.

    ``phase`` names the current state of the machine; ``in_final_phase`` is true once the controller is in
    the phase that finishes the task (collection ends an episode when the task succeeds in that phase).
    """

    name: str
    noise: float
    phases: tuple[str, ...]

    def reset(self, rng: np.random.Generator) -> None: ...

    def act(self, obs: dict) -> np.ndarray: ...

    @property
    def phase(self) -> str: ...

    @property
    def in_final_phase(self) -> bool: ...


class SmoothNoise:
    """Temporally correlated noise in ``dims`` dimensions, bounded by ``amplitude``.

    Multi-octave 1-D value noise per dimension: octave k places uniform random values in [-1, 1] every
    ``period / 2**k`` steps and interpolates them with a smoothstep, weighted by ``persistence**k``; the sum
    is divided by the total weight, so ``|noise| <= amplitude``. Consecutive steps are strongly correlated
    (the base period is many steps long), unlike white noise, so a noisy demonstration is a different
    smooth path rather than a jittery copy of the noise-free one.
    """

    def __init__(self, amplitude: float = DEFAULT_NOISE, dims: int = 3, octaves: int = 3, period: float = 25.0,
                 persistence: float = 0.5, max_steps: int = 1024):
        self.amplitude = float(amplitude)
        self.dims, self.octaves, self.period, self.persistence = dims, octaves, float(period), persistence
        self.max_steps = max_steps
        self._table = np.zeros((max_steps, dims))
        self._t = 0

    def reset(self, rng: np.random.Generator) -> None:
        """Draw a fresh noise path (all of it, up front, so it depends only on ``rng``)."""
        self._t = 0
        if self.amplitude == 0.0:
            self._table[:] = 0.0
            return
        t = np.arange(self.max_steps, dtype=np.float64)
        total = np.zeros((self.max_steps, self.dims))
        weight = 0.0
        for k in range(self.octaves):
            period = self.period / 2 ** k
            x = t / period
            i0 = np.floor(x).astype(int)
            knots = rng.uniform(-1.0, 1.0, size=(int(i0[-1]) + 2, self.dims))
            f = x - i0
            s = (f * f * (3.0 - 2.0 * f))[:, None]  # smoothstep: continuous slope at the knots
            w = self.persistence ** k
            total += w * ((1.0 - s) * knots[i0] + s * knots[i0 + 1])
            weight += w
        self._table = self.amplitude * total / weight

    def __call__(self) -> np.ndarray:
        """The next value of the path."""
        v = self._table[min(self._t, self.max_steps - 1)]
        self._t += 1
        return v


#: name -> factory, in registration order (the Fetch suite's first, then the other suites' as they register)
DEMONSTRATORS: dict[str, Callable[..., Demonstrator]] = {}


def register_demonstrator(name: str, factory: Callable[..., Demonstrator]) -> None:
    """Add a controller under ``name`` (each suite registers its own when it registers its tasks).

    ``factory(noise=..., **kwargs)`` builds a fresh :class:`Demonstrator`; it should import heavy
    simulators lazily, since registration happens on ``import reskill_bench``. Registering the same factory
    again is a no-op; another factory under a taken name is a ValueError.
    """
    if DEMONSTRATORS.get(name, factory) is not factory:
        raise ValueError(f"demonstrator {name!r} is already registered differently")
    DEMONSTRATORS[name] = factory


def list_demonstrators() -> list[str]:
    """Names of the registered scripted controllers (every suite's)."""
    return list(DEMONSTRATORS)


def get_demonstrator(name: str, noise: float = DEFAULT_NOISE, **kwargs) -> Demonstrator:
    """A fresh demonstrator by name (``push``, ``pick-and-place``, ``hook``, ...); ``noise=0`` is noise-free.

    Unknown names raise :class:`~reskill_bench.errors.UserError` naming the close matches.
    """
    if name not in DEMONSTRATORS:
        raise unknown_name("demonstrator", name, DEMONSTRATORS)
    if noise < 0:
        raise ValueError(f"noise amplitude must be >= 0, got {noise}")
    return DEMONSTRATORS[name](noise=noise, **kwargs)
