"""Worker processes that end with the process that started them, so a killed command leaves none behind.

``kill -9`` runs no cleanup, so a pool's workers cannot be stopped by their parent; they must notice it is
gone. :func:`die_with_parent` does what can be done from the worker: on Linux it asks the kernel to SIGKILL
the worker the moment its parent exits (``prctl(PR_SET_PDEATHSIG)``), and everywhere it starts a watchdog
thread that exits the worker once it has been re-parented (``os.getppid()`` changes the moment the parent
exits) or once the command it watches has exited.

That last watch is the one a fork-server pool needs: its workers are children of the fork server, and the
fork server outlives the command for as long as any worker lives (every worker holds the write end of the
pipe whose end-of-file tells the fork server its clients are gone), so neither the parent-death signal nor
the re-parenting ever comes. The command is watched through a pidfd where Linux has one (readable the
moment the process exits); elsewhere by polling, counting a zombie as gone (``os.kill(pid, 0)`` alone
counts it alive until its own parent reaps it, which for a shell that has not waited yet is never).
"""

from __future__ import annotations

import ctypes
import os
import select
import signal
import sys
import threading
import time
from collections.abc import Callable

PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>


def set_parent_death_signal(sig: int = signal.SIGKILL) -> bool:
    """Linux: the kernel sends ``sig`` to this process when its parent exits. Whether it is set (False on
    other systems, or where libc has no ``prctl``)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _zombie(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except (OSError, IndexError):
        return False


def exited(pid: int) -> bool:
    """Whether process ``pid`` has exited (a zombie has; one of another user's has not)."""
    from reskill_bench.store import pid_alive

    return not pid_alive(pid) or _zombie(pid)


def _exit_watch(pid: int) -> Callable[[float], bool]:
    """A function that waits up to its argument (seconds) for ``pid`` to exit and says whether it has."""
    try:
        fd = os.pidfd_open(pid)  # type: ignore[attr-defined]  (Linux 5.3+)
    except (AttributeError, OSError):
        def poll(timeout_s: float) -> bool:
            if exited(pid):
                return True
            time.sleep(timeout_s)
            return False
        return poll
    return lambda timeout_s: bool(select.select([fd], [], [], timeout_s)[0])


def die_with_parent(watch_pid: int | None = None, poll_s: float = 0.5) -> None:
    """End this process (``os._exit(1)``, no cleanup: a worker's half-done work is redone) when its parent
    exits, or when ``watch_pid`` (the command that started the pool) has exited. Call it first thing in a
    worker."""
    parent = os.getppid()
    set_parent_death_signal()
    if watch_pid is not None and exited(watch_pid):
        os._exit(1)
    wait = _exit_watch(watch_pid) if watch_pid is not None else (lambda t: time.sleep(t) or False)

    def watch() -> None:
        while not wait(poll_s) and os.getppid() == parent:
            pass
        os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()
