"""Directory locks: one sweep at a time on a results directory, one run at a time on a run directory.

Two processes writing the same directory would both train the same trial (and leave duplicate TensorBoard
event files), so a sweep holds ``<out>/.sweep.lock`` (:data:`SWEEP_LOCK`) and a run holds
``<run dir>/.run.lock`` (:data:`RUN_LOCK`) while it works. The locks have different names, so a sweep's
trials (which run through the runner) take their run locks inside the sweep's lock without deadlocking.

A lock file holds the holder's pid, host and start time as JSON (and an optional ``owner``, below); it is
created atomically with its content (written to a temp file, then hard-linked into place, which fails if
the lock exists), so a reader never sees a half-written lock.

A second process refuses with one line naming the holder. A lock left by a process that died without
releasing it (``kill -9``, a power cut) is *stale* when its host is this host and its pid is not alive: it
is taken over with a note on stderr. A lock naming this very process that this process does not hold (a
recycled pid, an earlier attempt of a retried trial in the same worker) is stale too. A lock from another
host cannot be checked from here: the message says to remove the file if that process is known to be gone.
The one exception is a lock recording the same ``owner`` as the process asking for it: a sweep driver runs
one attempt of a trial at a time and submits the next only after the previous one ended, so the attempts
of one sweep's trial pass its run lock on from node to node (the owner is the sweep's own lock,
:func:`owner_token`). A lock is released on errors and Ctrl-C.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from reskill_bench.errors import UserError
from reskill_bench.io import current_umask
from reskill_bench.store import pid_alive

SWEEP_LOCK = ".sweep.lock"
RUN_LOCK = ".run.lock"

# Locks this process holds now: a lock file naming this pid but not listed here is a leftover.
_held: set[str] = set()
_guard = threading.Lock()  # two threads of one process must not both read "mine, not held" and take it


class LockHeld(UserError):
    """Another live process holds the lock (a sweep driver neither retries nor records such a trial)."""


def _me(owner: str | None) -> dict[str, Any]:
    me: dict[str, Any] = {"pid": os.getpid(), "host": socket.gethostname(),
                          "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    if owner:
        me["owner"] = owner
    return me


def read_lock(path: Path) -> dict[str, Any] | None:
    """The holder recorded in a lock file; None if it is gone, ``{}`` if it is unreadable."""
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError, RecursionError):
        return {}
    return data if isinstance(data, dict) else {}


def _key(lock: Path) -> str:
    return str(lock.absolute())


def _mine(holder: dict[str, Any]) -> bool:
    return holder.get("pid") == os.getpid() and holder.get("host") == socket.gethostname()


def _is_stale(holder: dict[str, Any], lock: Path, owner: str | None) -> bool:
    pid = holder.get("pid")
    if holder.get("host") != socket.gethostname():  # cannot be checked from here, unless it is passed on
        return bool(owner) and holder.get("owner") == owner
    if not isinstance(pid, int) or isinstance(pid, bool):
        return False
    if pid == os.getpid():
        return _key(lock) not in _held
    return not pid_alive(pid)


def holder_text(holder: dict[str, Any]) -> str:
    """``pid 12 on host, since ...`` (or that the lock cannot be read), for messages."""
    if not holder:
        return "an unreadable lock"
    return f"pid {holder.get('pid')} on {holder.get('host')}, since {holder.get('started')}"


def _publish(lock: Path, replace: bool, owner: str | None) -> bool:
    """Put a lock naming this process at ``lock``: created only if absent (``replace=False``), else over the
    stale one. Returns whether this process holds it now."""
    tmp = lock.with_name(f"{lock.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(_me(owner)) + "\n")
    os.chmod(tmp, 0o666 & ~current_umask())
    try:
        if replace:
            os.replace(tmp, lock)
        else:
            try:
                os.link(tmp, lock)
            except FileExistsError:
                return False
            except OSError:  # a filesystem without hard links: exclusive creation, content right after
                try:
                    fd = os.open(lock, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
                except FileExistsError:
                    return False
                with os.fdopen(fd, "w") as f:
                    f.write(tmp.read_text())
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    return _mine(read_lock(lock) or {})


def acquire(directory: Path, name: str = SWEEP_LOCK, what: str = "sweep",
            log: Callable[[str], None] | None = None, owner: str | None = None) -> Path:
    """Take ``<directory>/<name>`` or raise :class:`LockHeld` naming its holder (see the module docstring).

    ``what`` names the kind of holder in messages ("another sweep is running on ..."); ``owner`` marks the
    lock as passed on between the attempts of one owner (a sweep's trials)."""
    log = log or (lambda msg: print(msg, file=sys.stderr))
    lock = Path(directory) / name
    with _guard:
        for _ in range(3):  # a lock can vanish or go stale between looking and taking
            if _publish(lock, replace=False, owner=owner):
                _held.add(_key(lock))
                return lock
            holder = read_lock(lock)
            if holder is None:
                continue  # released meanwhile: try again
            if _is_stale(holder, lock, owner):
                if not _mine(holder):
                    gone = "an earlier attempt of this sweep" if owner and holder.get("owner") == owner \
                        else f"a {what} that is gone"
                    log(f"note: {lock} was left by {gone} ({holder_text(holder)}); taking it over")
                if _publish(lock, replace=True, owner=owner):
                    _held.add(_key(lock))
                    return lock
                continue
            raise LockHeld(f"another {what} is running on {directory} ({holder_text(holder)}); wait for it, or "
                           f"remove {lock} if that {what} is known to be gone")
    raise LockHeld(f"could not take the lock {lock}: other processes keep taking it")


def release(lock: Path) -> None:
    """Remove the lock if this process still holds it."""
    with _guard:
        _held.discard(_key(lock))
        if _mine(read_lock(lock) or {}):
            with contextlib.suppress(FileNotFoundError):
                lock.unlink()


@contextlib.contextmanager
def dir_lock(directory: Path, name: str, what: str, log: Callable[[str], None] | None = None,
             owner: str | None = None) -> Iterator[Path]:
    """Hold ``<directory>/<name>`` for the ``with`` block (released on errors and Ctrl-C too)."""
    lock = acquire(directory, name, what, log, owner)
    try:
        yield lock
    finally:
        release(lock)


def sweep_lock(out_dir: Path, log: Callable[[str], None] | None = None) -> contextlib.AbstractContextManager[Path]:
    """The results directory's lock, ``<out>/.sweep.lock``, for the ``with`` block."""
    return dir_lock(out_dir, SWEEP_LOCK, "sweep", log)


def run_lock(run_dir: Path, log: Callable[[str], None] | None = None,
             owner: str | None = None) -> contextlib.AbstractContextManager[Path]:
    """A run directory's lock, ``<run dir>/.run.lock``, for the ``with`` block."""
    return dir_lock(run_dir, RUN_LOCK, "run", log, owner)


def owner_token(lock: Path) -> str:
    """What a lock's holder passes to the locks it hands out (:func:`run_lock`'s ``owner``): its own lock's
    path, pid, host and start time, unique to one sweep invocation."""
    holder = read_lock(lock) or {}
    return f"{lock.absolute()} {holder_text(holder)}"
