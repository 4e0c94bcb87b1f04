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
