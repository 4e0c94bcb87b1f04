"""The local Ray's reaper: when a sweep driver ends, however it ends, no process of its Ray outlives it.

Ray starts the local cluster's GCS and raylet so that the kernel kills them with the driver
(``PR_SET_PDEATHSIG``), but the raylet's own helpers, the ``DashboardAgent`` and the ``RuntimeEnvAgent``, are
not: they notice at once that the raylet is gone (its pipe to them closes), then try to report its death to
the GCS, which is gone too, and that call waits out a fixed 60 s timeout (``publish_error_to_driver`` in
Ray 2.61) before they exit. After a ``kill -9`` of the driver they linger for about a minute (measured: 60
to 65 s). No Ray setting shortens that.

So a driver that starts a local Ray also starts this script, a separate process holding the read end of a
pipe whose write end only the driver has, and told how to recognise the session's processes: the Ray
session's directory (``/tmp/ray/session_<time>_<pid>``), the node's id and the raylet's pid (noted while
the raylet lives). When the driver exits (normally, on an error, or ``kill -9``) the pipe reaches
end-of-file; the reaper then SIGKILLs every process of this user that belongs to the session, and exits.
A process belongs to it when one of its command-line options names the session directory (the GCS, the
raylet, the monitors), or when it is a renamed Ray process (the agents and the workers call themselves
``ray::DashboardAgent``, ``ray::IDLE``, ... and so no longer show the directory) that has a file of the
session open (its log files) or whose environment holds the node's ``RAY_NODE_ID`` or the raylet's
``RAY_RAYLET_PID``. (The environment alone is not enough: renaming a process overwrites the start of what
``/proc/<pid>/environ`` shows.) It sweeps until a round finds nothing, so a process being started at that
moment is caught too. After a normal ``ray.shutdown()`` there is nothing left for it to kill.

The script uses the standard library only and is run by path
(``python -I reaper.py SESSION_DIR [VAR=VALUE ...]``), so it starts in milliseconds and imports nothing of
the harness. It reads ``/proc``: elsewhere it is not started and the agents end on their own after the
timeout above.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path


def _own_processes() -> list[Path]:
    """``/proc/<pid>`` of this user's processes, this one left out."""
    uid, found = os.getuid(), []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and int(entry.name) != os.getpid():
            try:
                if entry.stat().st_uid == uid:
                    found.append(entry)
            except OSError:  # gone meanwhile
                pass
    return found


def _fields(entry: Path, name: str) -> list[bytes]:
    try:
        return (entry / name).read_bytes().split(b"\0")
    except OSError:  # gone meanwhile, or not ours to read
        return []


def _names_session(args: list[bytes], session_dir: bytes) -> bool:
    return any(a.startswith(b"-") and session_dir in a for a in args[1:])


def raylets(session_dir: str) -> set[int]:
    """Pids of the session's raylet processes (one per node started here: one)."""
    needle = session_dir.rstrip("/").encode()
    found = set()
    for entry in _own_processes():
        args = _fields(entry, "cmdline")
        if args and Path(args[0].decode(errors="replace")).name == "raylet" and _names_session(args, needle):
            found.add(int(entry.name))
    return found


def _opens_session(entry: Path, session_dir: str) -> bool:
    try:
        fds = list((entry / "fd").iterdir())
    except OSError:
        return False
    for fd in fds:
        try:
            if os.readlink(fd).startswith(session_dir + "/"):
                return True
        except OSError:  # closed meanwhile
            pass
    return False


def session_processes(session_dir: str, marks: set[str]) -> list[int]:
    """Pids of this user's processes that belong to the session (see the module docstring): an option names
    ``session_dir``, or a renamed Ray process (``ray::...``) has one of its files open or one of ``marks``
    (``VAR=VALUE`` entries, see :func:`markers`) in its environment."""
    session_dir = session_dir.rstrip("/")
    needle, wanted = session_dir.encode(), {m.encode() for m in marks}
    found = []
    for entry in _own_processes():
        args = _fields(entry, "cmdline")
        renamed = bool(args) and args[0].startswith(b"ray::")
        if _names_session(args, needle) or (renamed and (
                wanted & set(_fields(entry, "environ")) or _opens_session(entry, session_dir))):
            found.append(int(entry.name))
    return found


def markers(session_dir: str, node_id: str | None = None) -> set[str]:
    """The environment entries that mark the session's renamed processes: the node's id, and the pid of
    its raylet (looked up now, while it lives)."""
    found = {f"RAY_RAYLET_PID={pid}" for pid in raylets(session_dir)}
    if node_id:
        found.add(f"RAY_NODE_ID={node_id}")
    return found


def reap(session_dir: str, marks: set[str], rounds: int = 10, pause_s: float = 0.3) -> list[int]:
    """SIGKILL every process of the session, round after round until one finds nothing; returns them."""
    killed: list[int] = []
    for _ in range(rounds):
        pids = [p for p in session_processes(session_dir, marks) if p not in killed]
        if not pids:
            break
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        killed += pids
        time.sleep(pause_s)
    return killed


def start(session_dir: str, node_id: str | None = None) -> subprocess.Popen | None:
    """Start the reaper for the session (None where there is no ``/proc``). The raylet is looked up here,
    before the reaper runs, so a driver killed a moment later still has it noted. The reaper runs in its own
    session: a Ctrl-C to the driver's terminal reaches the driver (which stops Ray itself), not the
    reaper."""
    if not session_dir or not Path("/proc/self/cmdline").exists():
        return None
    marks = sorted(markers(session_dir, node_id))
    return subprocess.Popen([sys.executable, "-I", str(Path(__file__).resolve()), session_dir, *marks],
                            stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True, close_fds=True)


def stop(proc: subprocess.Popen | None, timeout_s: float = 10.0) -> None:
    """Tell the reaper the driver is done (the pipe closes) and wait for it to sweep up and exit."""
    if proc is None:
        return
    try:
        if proc.stdin is not None:
            proc.stdin.close()
        proc.wait(timeout=timeout_s)
    except (OSError, subprocess.TimeoutExpired):
        proc.kill()


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    session_dir, marks = argv[1], set(argv[2:])
    try:
        while sys.stdin.buffer.read(65536):  # nothing is ever written: this returns at end-of-file
            pass
    except OSError:
        pass
    reap(session_dir, marks)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
