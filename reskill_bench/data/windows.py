"""H-step (state, action) windows over demonstration episodes: what skill models train on."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Windows:
    """A set of H-step windows.

    ``states[i, t]`` is the skill state at step t of window i and ``actions[i, t]`` the action taken there;
    ``episodes[i]`` is the index of the episode the window was cut from (the train/validation split is by
    episode, so no episode contributes windows to both sides).
    """

    states: np.ndarray  # float32, (N, H, state_dim)
    actions: np.ndarray  # float32, (N, H, action_dim)
    episodes: np.ndarray  # int64, (N,)

    def __post_init__(self) -> None:
        n, h = self.states.shape[:2]
        if self.actions.shape[:2] != (n, h) or self.episodes.shape != (n,):
            raise ValueError(
                f"inconsistent window shapes: states {self.states.shape}, actions {self.actions.shape}, "
                f"episodes {self.episodes.shape}"
            )

    def __len__(self) -> int:
        return int(self.states.shape[0])

    @property
    def horizon(self) -> int:
        return int(self.states.shape[1])

    @property
    def state_dim(self) -> int:
        return int(self.states.shape[2])

    @property
    def action_dim(self) -> int:
        return int(self.actions.shape[2])
