"""Where the report writes: ``--out`` checked before any work, and every file written all or nothing.

The report renders every table and plot in memory first; :func:`write_outputs` then writes them into a
staging directory inside ``--out`` and renames each into place. A write that fails (a read-only or full
disk) removes the staging directory and any directory it created, and becomes one :class:`UserError`
line: the files of an earlier report are left as they were, and no partial file is left behind.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path

from reskill_bench.errors import UserError


def _nearest_existing(path: Path) -> Path:
    """``path`` itself or its closest ancestor that exists (``/`` at worst)."""
    p = path
    while not (p.exists() or p.is_symlink()) and p != p.parent:
        p = p.parent
    return p


def check_out_dir(out: Path) -> None:
    """A :class:`UserError` unless ``out`` is a writable directory or one that can be created."""
    out = Path(out)
    try:
        if out.exists() and not out.is_dir():
            raise UserError(f"--out {out}: exists and is not a directory")
        base = _nearest_existing(out.absolute())
        if not base.is_dir():
            raise UserError(f"--out {out}: {base} is a file, not a directory")
        if not os.access(base, os.W_OK | os.X_OK):
            raise UserError(f"--out {out}: {base} is not writable")
    except OSError as exc:
        raise UserError(f"--out {out}: {exc.strerror or exc}") from None


def _write_file(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def _created_dirs(out: Path) -> list[Path]:
    """The directories ``out.mkdir(parents=True)`` would create, outermost first."""
    missing = []
    p = out.absolute()
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    return missing[::-1]


def write_outputs(out: Path, files: Mapping[str, bytes]) -> list[Path]:
    """Write ``files`` (relative path -> bytes) under ``out``, all or nothing; returns the written paths."""
    out = Path(out)
    check_out_dir(out)
    created = _created_dirs(out)
    stage: Path | None = None
    written: list[Path] = []
    try:
        out.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=".report-", dir=out))
        for rel, data in files.items():
            _write_file(stage / rel, data)
        for parent in sorted({(out / rel).parent for rel in files}):
            parent.mkdir(parents=True, exist_ok=True)
        for rel in files:  # renames within one directory tree: these do not fail for want of space
            os.replace(stage / rel, out / rel)
            written.append(out / rel)
        return written
    except OSError as exc:
        if stage is not None:
            shutil.rmtree(stage, ignore_errors=True)
            stage = None
        for d in reversed(created):  # only what this call created, and only if still empty
            try:
                d.rmdir()
            except OSError:
                break
        done = f"{len(written)} of {len(files)} files replaced" if written else "nothing was written"
        raise UserError(f"--out {out}: cannot write the report: {exc.strerror or exc}; {done}") from None
    finally:
        if stage is not None:
            shutil.rmtree(stage, ignore_errors=True)


__all__ = ["check_out_dir", "write_outputs"]
