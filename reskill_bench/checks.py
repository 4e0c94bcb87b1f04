"""Checks at the boundary, shared by the verbs and the sweep spec: numeric ranges, safe path components and
output paths, so a bad input is refused (one line, exit 2) before any work starts.

Every numeric flag has a stated range, and its error names it: ``argument --seed: must be an integer in
[0, 4294967295], got -1``. Integers are written as integers (``100000`` or ``100_000``; not ``1e5``, which
is a float, as in the sweep spec's YAML); numbers are finite (no ``nan`` or ``inf``). Labels that become a
path component (method labels, sweep names) are plain names: see :func:`check_label`.
"""

from __future__ import annotations

import argparse
import math
import numbers
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import pydantic

from reskill_bench.errors import UserError

#: seeds are drawn from [0, 2**32): what numpy's legacy seeding and most simulators accept
SEED_MAX = 2**32 - 1
#: the largest budget (env steps, evaluation spacing) anything here can mean: far beyond any real run
MAX_STEPS = 10**10
MAX_EPISODES = 10**7
MAX_THREADS = 1024

_LABEL = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.:+@=-]*$")
LABEL_MAX = 100
LABEL_RULE = (f"a plain name of at most {LABEL_MAX} letters, digits and _ . : + @ = - "
              "(not starting with '.' or '-', no '..')")


def span(lo: float | None, hi: float | None, lo_open: bool = False, hi_open: bool = False) -> str:
    """``[1, 10]``, ``(0, 10]``, ``>= 0``: how the messages state a range."""
    if hi is None:
        return f"> {lo}" if lo_open else f">= {lo}"
    if lo is None:
        return f"< {hi}" if hi_open else f"<= {hi}"
    return f"{'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"


def parse_int(text: str) -> int:
    """An integer from text (``12``, ``-3``, ``1_000``); ValueError for anything else (``1e5``, ``1.0``)."""
    return int(text.strip(), 10)


def int_range(lo: int, hi: int | None = None) -> Callable[[str], int]:
    """An argparse ``type``: an integer in [lo, hi]; the error names the range."""
    where = span(lo, hi)

    def parse(text: str) -> int:
        try:
            value = parse_int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer in {where}, got {text!r}") from None
        if value < lo or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"must be an integer in {where}, got {value}")
        return value

    parse.__name__ = "integer"
    return parse


def float_range(lo: float | None, hi: float | None, lo_open: bool = False,
                hi_open: bool = False) -> Callable[[str], float]:
    """An argparse ``type``: a finite number in the range (open or closed at each end)."""
    where = span(lo, hi, lo_open, hi_open)

    def parse(text: str) -> float:
        try:
            value = float(text.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number in {where}, got {text!r}") from None
        bad = not math.isfinite(value)
        if lo is not None:
            bad |= value <= lo if lo_open else value < lo
        if hi is not None:
            bad |= value >= hi if hi_open else value > hi
        if bad:
            raise argparse.ArgumentTypeError(f"must be a number in {where}, got {text.strip()}")
        return value

    parse.__name__ = "number"
    return parse


seed_type = int_range(0, SEED_MAX)


# -------------------------------------------------------------------------------------------------
# The same ranges in pydantic schemas (sweep specs, trial configs)
# -------------------------------------------------------------------------------------------------
def int_problem(value: Any, lo: int, hi: int | None) -> str | None:
    """Why ``value`` is not an integer in [lo, hi] (booleans and floats are not integers); None if it is."""
    where = span(lo, hi)
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        return f"must be an integer in {where}, got {type(value).__name__} {value!r}"[:200]
    if value < lo or (hi is not None and value > hi):
        return f"must be an integer in {where}, got {value}"[:200]
    return None


def bounded_int(lo: int, hi: int | None = None) -> Any:
    """A pydantic field type: a strict integer in [lo, hi] (``true`` or ``1.5`` or ``"3"`` are refused)."""

    def check(value: Any) -> int:
        problem = int_problem(value, lo, hi)
        if problem:
            raise ValueError(problem)
        return int(value)

    return Annotated[int, pydantic.PlainValidator(check, json_schema_input_type=int)]


def bounded_float(lo: float, hi: float) -> Any:
    """A pydantic field type: a finite number (an integer will do, a boolean will not) in [lo, hi]."""

    def check(value: Any) -> float:
        ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
        if not ok or not math.isfinite(value) or not lo <= value <= hi:
            raise ValueError(f"must be a number in {span(lo, hi)}, got {value!r}"[:200])
        return float(value)

    return Annotated[float, pydantic.PlainValidator(check, json_schema_input_type=float)]


SeedInt = bounded_int(0, SEED_MAX)
StepsInt = bounded_int(1, MAX_STEPS)
EpisodesInt = bounded_int(1, MAX_EPISODES)


def nonempty(text: str) -> str:
    """An argparse ``type``: any non-blank string (names, paths)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    return text


def label_problem(text: object) -> str | None:
    """Why ``text`` is not a safe path component (None if it is one)."""
    if not isinstance(text, str):
        return f"must be a string, got {type(text).__name__} {text!r}"
    if not text:
        return "must not be empty"
    if len(text) > LABEL_MAX or not _LABEL.match(text) or ".." in text:
        return f"must be {LABEL_RULE}, got {text[:LABEL_MAX + 10]!r}"
    return None


def check_label(text: object, what: str) -> str:
    """``text`` if it is a safe path component (it names a directory under --out), else a UserError."""
    problem = label_problem(text)
    if problem:
        raise UserError(f"{what} {problem}")
    return text  # type: ignore[return-value]


# -------------------------------------------------------------------------------------------------
# Output paths
# -------------------------------------------------------------------------------------------------
def _writable(d: Path) -> bool:
    return os.access(d, os.W_OK | os.X_OK)


def _check_parents(p: Path, what: str) -> None:
    """The nearest existing ancestor of ``p`` is a writable directory (what creating ``p`` needs)."""
    for parent in p.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise UserError(f"{what} {p}: {parent} is a file, not a directory")
            if not p.exists() and not _writable(parent):
                raise UserError(f"{what} {p}: cannot create it, {parent} is not writable")
            return
        if parent.is_symlink():
            raise UserError(f"{what} {p}: {parent} is a broken symbolic link")


def check_output_dir(path: str | os.PathLike, what: str = "--out") -> Path:
    """Refuse, before any work, a directory that cannot be written: an empty path, an existing file, a path
    under a file, a dangling link, or one (or its nearest existing ancestor) that is not writable."""
    if not str(path).strip():
        raise UserError(f"{what} is empty; give a directory")
    p = Path(path).expanduser()
    if p.is_symlink() and not p.exists():
        raise UserError(f"{what} {p} is a broken symbolic link")
    if p.exists() and not p.is_dir():
        raise UserError(f"{what} {p} exists and is not a directory")
    _check_parents(p, what)
    if p.is_dir() and not _writable(p):
        raise UserError(f"{what} {p} is not writable")
    return p


def check_output_file(path: str | os.PathLike, what: str = "--out") -> Path:
    """Refuse, before any work, a file path that cannot be written atomically: an empty path, a directory,
    something that is not a regular file (a device, a socket), a path under a file, or an unwritable
    directory. An existing regular file is fine: it is replaced."""
    if not str(path).strip():
        raise UserError(f"{what} is empty; give a file path")
    p = Path(path).expanduser()
    if p.is_dir():
        raise UserError(f"{what} {p} is a directory; give a file path such as {p / 'out.json'}")
    if p.exists() and not p.is_file():
        raise UserError(f"{what} {p} exists and is not a regular file")
    if p.is_symlink() and not p.exists():
        raise UserError(f"{what} {p} is a broken symbolic link")
    _check_parents(p, what)
    if p.exists() and not _writable(p.parent):
        raise UserError(f"{what} {p}: its directory {p.parent} is not writable")
    return p
