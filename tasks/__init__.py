"""The task suites: scenes, observation projections, success tests and scripted demonstrators.

Installed as ``reskill_bench.tasks``. Use :func:`get_task` / :func:`list_tasks`; every task is also a
Gymnasium id (``gymnasium.make("reskill_bench/FetchSlipperyPush-v0")`` after ``import reskill_bench``).
"""

from reskill_bench.tasks.registry import ROLES, TaskSpec, get_task, list_tasks, make_task, register_task


def register_gym_ids() -> None:
    """Register every suite's tasks with Gymnasium (called on ``import reskill_bench``)."""
    list_tasks()


__all__ = ["ROLES", "TaskSpec", "get_task", "list_tasks", "make_task", "register_task", "register_gym_ids"]
