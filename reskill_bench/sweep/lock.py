"""The results directory's lock: one sweep at a time on one ``--out``.

Two sweeps on the same directory would both run every pending trial into the same run directories (and
write duplicate TensorBoard event files), so a sweep holds ``<out>/.sweep.lock`` while it runs. The file
holds the holder's pid, host and start time as JSON; it is created atomically with its content (written
to a temp file, then hard-linked into place, which fails if the lock exists), so a reader never sees a
half-written lock.

A second sweep refuses with one line naming the holder. A lock left by a sweep that died without
releasing it (``kill -9``, a power cut) is *stale* when its host is this host and its pid is not alive: it
is taken over with a note on stderr. A lock from another host cannot be checked from here: the message
says to remove the file if that sweep is known to be gone.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from reskill_bench.errors import UserError
from reskill_bench.io import current_umask
from reskill_bench.store import pid_alive

LOCK_NAME = ".sweep.lock"


def _me() -> dict[str, Any]:
    return {"pid": os.getpid(), "host": socket.gethostname(), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


def read_lock(path: Path) -> dict[str, Any] | None:
    """The holder recorded in a lock file; None if it is gone, ``{}`` if it is unreadable."""
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _is_stale(holder: dict[str, Any]) -> bool:
    pid = holder.get("pid")
    return (holder.get("host") == socket.gethostname() and isinstance(pid, int) and not isinstance(pid, bool)
            and pid != os.getpid() and not pid_alive(pid))


def _holder_text(holder: dict[str, Any]) -> str:
    if not holder:
        return "an unreadable lock"
    return f"pid {holder.get('pid')} on {holder.get('host')}, since {holder.get('started')}"


def _publish(out_dir: Path, lock: Path, replace: bool) -> bool:
    """Put a lock naming this process at ``lock``: created only if absent (``replace=False``), else over the
    stale one. Returns whether this process holds it now."""
    tmp = out_dir / f".sweep.lock.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(_me()) + "\n")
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
    holder = read_lock(lock) or {}
    return holder.get("pid") == os.getpid() and holder.get("host") == socket.gethostname()


def acquire(out_dir: Path, log: Callable[[str], None] | None = None) -> Path:
    """Take ``<out_dir>/.sweep.lock`` or raise a UserError naming its holder (see the module docstring)."""
    log = log or (lambda msg: print(msg, file=sys.stderr))
    lock = out_dir / LOCK_NAME
    for _ in range(3):  # a lock can vanish or go stale between looking and taking
        if _publish(out_dir, lock, replace=False):
            return lock
        holder = read_lock(lock)
        if holder is None:
            continue  # released meanwhile: try again
        if _is_stale(holder):
            log(f"note: {lock} was left by a sweep that is gone ({_holder_text(holder)}); taking it over")
            if _publish(out_dir, lock, replace=True):
                return lock
            continue
        raise UserError(f"another sweep is running on {out_dir} ({_holder_text(holder)}); wait for it, or "
                        f"remove {lock} if that sweep is known to be gone")
    raise UserError(f"could not take the lock {lock}: other sweeps keep taking it")


def release(lock: Path) -> None:
    """Remove the lock if this process still holds it."""
    holder = read_lock(lock)
    if holder and holder.get("pid") == os.getpid() and holder.get("host") == socket.gethostname():
        with contextlib.suppress(FileNotFoundError):
            lock.unlink()


@contextlib.contextmanager
def sweep_lock(out_dir: Path, log: Callable[[str], None] | None = None) -> Iterator[Path]:
    """Hold the results directory's lock for the ``with`` block (released on errors and Ctrl-C too)."""
    lock = acquire(out_dir, log)
    try:
        yield lock
    finally:
        release(lock)
