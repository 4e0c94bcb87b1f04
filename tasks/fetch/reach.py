"""Stock FetchReach-v4 with the harness's goal test: the flat baselines' sanity task.

The dynamics, rewards (-1/0) and goal sampling are Gymnasium-Robotics' own; the only addition is
:meth:`goal_reached`, the vectorised success test that goal-relabelling methods (HAC) call.
"""

from __future__ import annotations

import numpy as np
from gymnasium_robotics.envs.fetch.reach import MujocoFetchReachEnv


class FetchReachStockEnv(MujocoFetchReachEnv):
    """``FetchReach-v4`` unchanged, plus ``goal_reached``."""

    def goal_reached(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        """Success test from goals alone (within ``distance_threshold``), vectorised over leading axes."""
        return np.linalg.norm(achieved_goal - desired_goal, axis=-1) < self.distance_threshold
