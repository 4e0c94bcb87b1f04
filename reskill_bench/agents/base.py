"""The agent interface every method implements, so the trial runner can drive any of them.

A method's factory builds an object satisfying :class:`Agent` for (task, config, seed). The runner then
alternates ``learn(chunk)`` with evaluation episodes (``reset_episode`` + ``act``) and checkpoints
(``state_dict``), and logs ``metrics()``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Agent(Protocol):
    """What the trial runner needs from a method's agent."""

    #: env steps of training taken so far (the runner's step counter, checkpoints and curves use it)
    env_steps: int

    def learn(self, env_steps: int, callback: Callable[[int], bool] | None = None) -> None:
        """Advance training by ``env_steps`` env steps on the agent's own training env.

        ``callback(total_env_steps)`` is called at least every ~1000 env steps; training stops early when it
        returns False. Resumable: ``learn(a); learn(b)`` behaves exactly like ``learn(a + b)``, so the
        runner may interleave evaluations and checkpoints at any step count.
        """
        ...

    def reset_episode(self) -> None:
        """Called at the start of each evaluation episode (skill-based agents restart their skill clock)."""
        ...

    def act(self, obs: dict, deterministic: bool = True) -> np.ndarray:
        """One env action for an evaluation env's observation. Does not touch the training state or RNG."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume training exactly: nets, optimisers, RNG states, counters, partial
        rollouts. Only tensors and plain Python containers/scalars, so it loads with
        ``torch.load(weights_only=True)``."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict` into an agent built with the same config; raises ``ValueError``
        with a clear message when the state does not fit."""
        ...

    def metrics(self) -> dict[str, float]:
        """Latest training statistics (losses, env steps/s, method-specific figures)."""
        ...
