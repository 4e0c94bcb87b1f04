"""The task suites: scenes, observation projections, success tests and scripted demonstrators.

Installed as ``reskill_bench.tasks``. Use :func:`get_task` / :func:`list_tasks`; every task is also a
Gymnasium id (``gymnasium.make("reskill_bench/FetchSlipperyPush-v0")`` after ``import reskill_bench``).

The layers, each importing only those below it: :mod:`.registry` (the tasks) and :mod:`.demonstrators` (the
demonstrator protocol, its noise and the demonstrator registry) know no suite; each suite (:mod:`.fetch`,
:mod:`.metaworld`, :mod:`.robosuite`, third-party ones) registers its tasks and demonstrators into them;
this package loads the suites (:func:`load_suites`, run on ``import reskill_bench``).
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import metadata

from reskill_bench.tasks import fetch as _fetch
from reskill_bench.tasks.registry import (ROLES, Shift, TaskSpec, get_task, list_tasks, make_task, register_task,
                                         split_variant, variant_name)

_LOADED = False


def load_suites() -> None:
    """Run every suite's ``register()`` once: the ``reskill_bench.tasks`` entry points (the built-in suites'
    and third-party ones), then the built-in Fetch suite's even when the distribution's metadata is absent
    (a bare checkout; registering it again is a no-op)."""
    global _LOADED
    if _LOADED:
        return
    _LOADED = True
    seen: set[Callable[[], None]] = set()
    for ep in metadata.entry_points(group="reskill_bench.tasks"):
        fn = ep.load()
        if fn not in seen:
            seen.add(fn)
            fn()
    _fetch.register()


__all__ = ["ROLES", "Shift", "TaskSpec", "get_task", "list_tasks", "load_suites", "make_task", "register_task",
           "split_variant", "variant_name"]
