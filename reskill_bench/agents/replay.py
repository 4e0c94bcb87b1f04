"""The replay buffer of the harness's own off-policy learners (SPiRL's SAC in z space, HAC's two DDPG levels).

(The SB3-based methods keep SB3's buffers; ReSkill's PPO has its on-policy :class:`~.ppo.RolloutBuffer`.)
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch


class ReplayBuffer:
    """A ring buffer of transitions: one preallocated float32 array per named field; once full, the oldest
    rows are overwritten.

    ``fields`` maps each field's name to the shape of one row: ``()`` for a scalar, ``(d,)`` for a vector.
    ``data[name]`` is the ``(capacity, *shape)`` array, ``size`` (``len``) how many rows are filled and ``pos``
    where the next one goes. A checkpoint (:meth:`state_dict`) holds the filled rows as tensors.
    """

    def __init__(self, capacity: int, fields: Mapping[str, tuple[int, ...]]):
        self.capacity = int(capacity)
        self.data = {k: np.zeros((self.capacity, *shape), np.float32) for k, shape in fields.items()}
        self.pos, self.size = 0, 0

    def __len__(self) -> int:
        return self.size

    def add(self, row: Mapping[str, Any]) -> None:
        """Store one transition: a value for every field."""
        for k, arr in self.data.items():
            arr[self.pos] = row[k]
        self.pos = (self.pos + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def extend(self, rows: Mapping[str, np.ndarray]) -> None:
        """Store a batch: for every field an array of ``n`` rows, written in order (as ``n`` calls of :meth:`add`
        would: a batch longer than the buffer leaves its last ``capacity`` rows)."""
        n = len(next(iter(rows.values())))
        if n == 0:
            return
        first = max(0, n - self.capacity)
        idx = (self.pos + np.arange(first, n)) % self.capacity
        for k, arr in self.data.items():
            arr[idx] = np.asarray(rows[k])[first:]
        self.pos = (self.pos + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def sample(self, n: int, rng: np.random.Generator | torch.Generator) -> dict[str, torch.Tensor]:
        """``n`` rows drawn uniformly with replacement, by the learner's own random stream (NumPy's or torch's)."""
        if isinstance(rng, torch.Generator):
            idx = torch.randint(self.size, (n,), generator=rng).numpy()
        else:
            idx = rng.integers(0, self.size, size=n)
        return {k: torch.from_numpy(v[idx]) for k, v in self.data.items()}

    def state_dict(self) -> dict[str, Any]:
        return {"pos": self.pos, "size": self.size,
                **{k: torch.from_numpy(v[: self.size].copy()) for k, v in self.data.items()}}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        # A checkpoint of SPiRL's former buffer says "full" (then it held ``capacity`` rows) instead of "size".
        size = int(state["size"]) if "size" in state else len(state[next(iter(self.data))])
        for k, arr in self.data.items():
            saved = state[k].numpy()
            if len(saved) != size or size > self.capacity or saved.shape[1:] != arr.shape[1:]:
                raise ValueError(f"saved replay buffer field {k} has shape {tuple(saved.shape)}, this buffer "
                                 f"holds {self.capacity} x {arr.shape[1:]}")
        for k, arr in self.data.items():
            arr[:size] = state[k].numpy()
        self.pos, self.size = int(state["pos"]), size
