"""Atomic file writes: a crash leaves the old file or the new one, never a torn one."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any


def current_umask() -> int:
    """The process umask, read without changing it where Linux allows (``/proc/self/status``); elsewhere by
    setting and restoring it (not thread-safe, but only there)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to a temp file beside ``path``, fsync it, then rename it over ``path``.

    The file gets the mode an ordinary ``open()`` would give (``0o666`` less the umask), not the ``0o600`` of
    :func:`tempfile.mkstemp`, so a shared results directory stays readable to collaborators. On any failure
    (a full disk, a read-only directory, Ctrl-C) the temp file is removed and ``path`` is left as it was;
    an ``OSError`` names ``path`` (``os.write`` errors carry no file name of their own).
    """
    path = Path(path)
    tmp: str | None = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), 0o666 & ~current_umask())
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        if isinstance(exc, OSError) and (exc.filename is None or exc.filename == tmp):
            exc.filename = str(path)
        raise


def atomic_torch_save(obj: Any, path: str | os.PathLike) -> Path:
    """``torch.save`` that never leaves a torn file: serialise in memory, then write atomically."""
    import torch

    buf = io.BytesIO()
    torch.save(obj, buf)
    atomic_write_bytes(path, buf.getvalue())
    return Path(path)


def load_checkpoint(path: str | os.PathLike, fmt: str | None, what: str, hint: str = "") -> dict[str, Any]:
    """A tensor-only checkpoint dict (``torch.load(weights_only=True)``) whose ``format`` is ``fmt`` (any dict
    when ``fmt`` is None); a torn, foreign or unreadable file is one :class:`~reskill_bench.errors.UserError`
    naming ``what`` it should be, then ``hint`` (what to do about it)."""
    import torch

    from reskill_bench.errors import UserError

    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001
        # torch raises many types for a torn or foreign file (UnpicklingError, RuntimeError, EOFError,
        # BadZipFile, ...); every one of them means the same thing to the user.
        raise UserError(f"{str(path)!r} is not a readable {what} ({type(exc).__name__}){hint}") from None
    if not isinstance(payload, dict) or (fmt is not None and payload.get("format") != fmt):
        raise UserError(f"{str(path)!r} is not a reskill-bench {what}{hint}")
    return payload


def atomic_copy(src: str | os.PathLike, dst: str | os.PathLike) -> None:
    """Copy ``src`` over ``dst`` atomically."""
    atomic_write_bytes(dst, Path(src).read_bytes())


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def atomic_write_json(path: str | os.PathLike, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=str) + "\n")


def atomic_write_csv(path: str | os.PathLike, rows: Iterable[Mapping[str, Any]], first: Iterable[str] = ()) -> None:
    """Rows as CSV, columns ``first`` then every other key in order of appearance."""
    rows = list(rows)
    columns = list(first)
    for row in rows:
        columns += [k for k in row if k not in columns]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, restval="", lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, buf.getvalue())


#: JSON nested deeper than this is a damaged file: nothing the harness writes nests beyond a handful of
#: levels, and a hostile file nested 200,000 deep would otherwise end in a RecursionError traceback
MAX_JSON_DEPTH = 100


def json_depth(obj: Any, limit: int = MAX_JSON_DEPTH) -> int:
    """How deeply lists and objects nest in ``obj`` (a scalar is 0), counted without recursion and without
    looking further than ``limit + 1`` levels."""
    deepest, stack = 0, [(obj, 0)]
    while stack:
        value, depth = stack.pop()
        if isinstance(value, (list, dict)):
            depth += 1
            deepest = max(deepest, depth)
            if depth > limit:
                break
            stack.extend((v, depth) for v in (value.values() if isinstance(value, dict) else value))
    return deepest


def loads_json(text: str | bytes) -> Any:
    """``json.loads`` that refuses JSON nested deeper than :data:`MAX_JSON_DEPTH` with a ValueError (as it
    does any other malformed JSON) instead of a RecursionError from the parser or whoever reads it."""
    try:
        obj = json.loads(text)
    except RecursionError:
        raise ValueError(f"nested deeper than {MAX_JSON_DEPTH} levels") from None
    if json_depth(obj) > MAX_JSON_DEPTH:
        raise ValueError(f"nested deeper than {MAX_JSON_DEPTH} levels")
    return obj


def read_json(path: str | os.PathLike) -> Any:
    """A JSON file's contents; malformed or too deeply nested JSON is a ValueError (see :func:`loads_json`)."""
    with open(path, "rb") as f:
        return loads_json(f.read())
