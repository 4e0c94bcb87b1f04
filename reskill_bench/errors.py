"""User-facing errors.

A :class:`UserError` is a mistake in what the user asked for (an unknown name, a malformed file, a bad flag
value). The CLI prints its message as one line and exits with status 2, never with a traceback. Everything
else is a bug and keeps its traceback.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class UserError(Exception):
    """Bad input from the user: reported as one line, exit status 2."""


def close_matches(name: str, options: Iterable[str], n: int = 3) -> list[str]:
    """The registered names closest to ``name`` (for 'did you mean' hints)."""
    return difflib.get_close_matches(name, list(options), n=n, cutoff=0.4)


def unknown_name(kind: str, name: str, options: Iterable[str]) -> UserError:
    """A :class:`UserError` for an unknown ``kind`` called ``name``, naming the close matches."""
    options = sorted(options)
    matches = close_matches(name, options)
    hint = f"; did you mean {', '.join(repr(m) for m in matches)}?" if matches else ""
    return UserError(f"unknown {kind} {name!r}{hint} (known: {', '.join(options)})")


def first_line(exc: BaseException) -> str:
    """The first non-empty line of ``exc``'s message, or its type name when the message is empty (many
    torch and h5py errors carry none, and ``str(exc).splitlines()[0]`` would itself raise)."""
    for line in str(exc).splitlines():
        if line.strip():
            return line.strip()
    return type(exc).__name__


def os_error_line(exc: OSError, action: str = "") -> str:
    """One line for a failed file operation: the path(s), the system's reason and the errno name
    (``cannot write /r/summary.json: No space left on device [ENOSPC]``)."""
    import errno as errno_mod

    names = [str(p) for p in (exc.filename, exc.filename2) if p is not None]
    where = f"{action} {' -> '.join(names)}".strip() if action else " -> ".join(names)
    code = errno_mod.errorcode.get(exc.errno or -1)
    reason = exc.strerror or first_line(exc)
    return f"{where + ': ' if where else ''}{reason}" + (f" [{code}]" if code else "")
