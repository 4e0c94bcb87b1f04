"""The results directory's lock: one sweep at a time on one ``--out`` (``<out>/.sweep.lock``).

The lock itself is :mod:`reskill_bench.lock`, shared with the run directory's lock (``.run.lock``); this
module keeps the sweep's names where they have always been.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from reskill_bench import lock as _lock
from reskill_bench.lock import LockHeld, read_lock, release, sweep_lock

LOCK_NAME = _lock.SWEEP_LOCK


def acquire(out_dir: Path, log: Callable[[str], None] | None = None) -> Path:
    """Take ``<out_dir>/.sweep.lock`` or raise a :class:`LockHeld` naming its holder."""
    return _lock.acquire(out_dir, LOCK_NAME, "sweep", log)


__all__ = ["LOCK_NAME", "LockHeld", "acquire", "read_lock", "release", "sweep_lock"]
