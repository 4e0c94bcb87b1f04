"""Reading and writing artifact archives: the ``.tar.gz`` files ``reskill-bench artifacts export`` writes.

Format. One gzip stream holding one tar archive holding one folder ``<kind>/<key>/`` of regular files, among
them the manifest ``<kind>/<key>/ARTIFACT.json``. Besides the store's own manifest fields (kind, key, version,
params, created, the builder's extras) the exported manifest records::

    "files": {"model.pt": {"size": 774745, "sha256": "<64 hex digits>"}, ...}   every other file
    "unpacked_size": 776758                                                    the sum of those sizes

Neither enters the artifact's key (a key hashes kind, version and params only), so an archive written before
these fields existed names the same artifact.

An archive is checked in full before anything of it lands in a store (:func:`read_archive`): the gzip
stream to its end (its CRC and length), the tar to its end-of-archive marker with nothing but zeros after
it, every member's type (regular files and folders only: no symbolic or hard links, devices or fifos), its
name (relative, UTF-8, no ``.``/``..``/empty components, no control characters or backslashes, all inside
one ``<kind>/<key>/`` folder whose kind and key are plain names and never hidden, no name used twice or as
both file and folder), its size against the caps (:class:`Limits`) read from its header before its data is
read, and the manifest's shape (:func:`parse_manifest`). :func:`check_files` then compares every file with
the manifest's ``files`` table.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import math
import os
import re
import stat
import tarfile
import zlib
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from reskill_bench.errors import UserError
from reskill_bench.io import json_depth

MANIFEST = "ARTIFACT.json"

#: the cap on an archive's unpacked size, all files together (bytes; K, M, G suffixes allowed)
ENV_MAX_BYTES = "RESKILL_BENCH_ARCHIVE_MAX_BYTES"
#: the cap on any one file in an archive
ENV_MAX_FILE_BYTES = "RESKILL_BENCH_ARCHIVE_MAX_FILE_BYTES"
DEFAULT_MAX_BYTES = 512 << 20
DEFAULT_MAX_FILE_BYTES = 256 << 20
#: fixed caps: a shipped artifact is a few files and a manifest of a few KB; more is not one of ours
MAX_MEMBERS = 10_000
MAX_MANIFEST_BYTES = 1 << 20
MAX_MANIFEST_DEPTH = 64
MAX_NAME_PARTS = 32
#: tar headers, pax records and padding a member may add to its data before tarfile hands it over
HEADER_BUDGET = 1 << 20

KIND_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
KEY_RE = re.compile(r"[0-9a-f]{16}")
SHA_RE = re.compile(r"[0-9a-f]{64}")
_BAD_CHARS = re.compile(r"[\x00-\x1f\x7f\\]")
_CHUNK = 1 << 20


class ArchiveError(Exception):
    """Why an archive is refused (one line, without the archive's name: the caller adds it)."""


@dataclass(frozen=True)
class Limits:
    """Size caps an archive must keep to; checked on each member's header, before its data is read."""

    max_bytes: int = DEFAULT_MAX_BYTES
    max_file_bytes: int = DEFAULT_MAX_FILE_BYTES

    @classmethod
    def resolve(cls, max_bytes: int | None = None, max_file_bytes: int | None = None) -> Limits:
        """The caps given, else those in :data:`ENV_MAX_BYTES` / :data:`ENV_MAX_FILE_BYTES`, else the
        defaults (512 MiB in all, 256 MiB per file)."""
        total = max_bytes if max_bytes is not None else _env_size(ENV_MAX_BYTES, DEFAULT_MAX_BYTES)
        one = max_file_bytes if max_file_bytes is not None else _env_size(ENV_MAX_FILE_BYTES, DEFAULT_MAX_FILE_BYTES)
        for name, value in (("max_bytes", total), ("max_file_bytes", one)):
            if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
                raise ValueError(f"{name} must be a positive number of bytes, got {value!r}")
        return cls(total, one)


def parse_size(text: str) -> int:
    """``"512M"`` -> 536870912: a byte count, optionally with a K, M or G (binary) suffix."""
    m = re.fullmatch(r"\s*(\d+)\s*([KMG]?)i?B?\s*", text, re.IGNORECASE)
    if not m or int(m.group(1)) <= 0:
        raise ValueError(f"{text!r} is not a size (a positive number of bytes, or one with K, M or G)")
    return int(m.group(1)) << {"": 0, "K": 10, "M": 20, "G": 30}[m.group(2).upper()]


def _env_size(var: str, default: int) -> int:
    text = os.environ.get(var, "").strip()
    if not text:
        return default
    try:
        return parse_size(text)
    except ValueError as exc:
        raise UserError(f"{var}: {exc}") from None


@dataclass(frozen=True)
class FileEntry:
    size: int
    sha256: str

    def as_json(self) -> dict[str, Any]:
        return {"size": self.size, "sha256": self.sha256}


@dataclass
class Contents:
    """What :func:`read_archive` found: the artifact's folder, its files (path relative to the folder,
    ``/``-separated, the manifest included) and the manifest's bytes."""

    kind: str = ""
    key: str = ""
    files: dict[str, FileEntry] = field(default_factory=dict)
    manifest_bytes: bytes = b""


# -- names ------------------------------------------------------------------------------------------
def split_name(name: str) -> tuple[str, ...]:
    """The components of a member name, refused unless it is a plain relative path."""
    shown = ascii(name)[:200]
    try:
        name.encode("utf-8")
    except UnicodeError:
        raise ArchiveError(f"member {shown} has a name that is not UTF-8") from None
    if not name:
        raise ArchiveError("a member has an empty name")
    if name.startswith("/"):
        raise ArchiveError(f"member {shown} is an absolute path")
    if _BAD_CHARS.search(name):
        raise ArchiveError(f"member {shown} has a control character or backslash in its name")
    parts = tuple(name.split("/"))
    if any(p in ("", ".", "..") for p in parts):
        raise ArchiveError(f"member {shown} has an empty, '.' or '..' component (it could point outside "
                           f"the artifact's folder)")
    if len(parts) > MAX_NAME_PARTS or any(len(p.encode()) > 255 for p in parts):
        raise ArchiveError(f"member {shown} is nested too deeply or has a component over 255 bytes")
    return parts


def check_folder(kind: str, key: str) -> None:
    """The two top components must be a plain kind and a 16-hex-digit key (a hidden one would be a
    temporary or partial build's name in the store)."""
    if not KIND_RE.fullmatch(kind):
        raise ArchiveError(f"{ascii(kind)} is not an artifact kind (a plain name, not hidden): not an artifact "
                           f"archive")
    if not KEY_RE.fullmatch(key):
        raise ArchiveError(f"{ascii(key)} is not an artifact key (16 hex digits): not an artifact archive")


class _Layout:
    """Tracks members' paths inside the artifact folder: one folder, no duplicates, no file used as a folder."""

    def __init__(self) -> None:
        self.kind: str | None = None
        self.key: str | None = None
        self.files: set[tuple[str, ...]] = set()
        self.dirs: set[tuple[str, ...]] = set()

    def add(self, name: str, is_dir: bool) -> tuple[str, ...]:
        parts = split_name(name)
        top = parts[:2]
        if self.kind is None:
            self.kind = parts[0]
        if self.key is None and len(parts) >= 2:
            self.key = parts[1]
            check_folder(self.kind, self.key)
        if top != (self.kind, self.key)[: len(top)] or (not is_dir and len(parts) < 3):
            raise ArchiveError(f"member {ascii(name)[:200]} is outside the one <kind>/<key>/ folder: "
                               f"not an artifact archive")
        rel = parts[2:]
        if rel in self.files or (not is_dir and rel in self.dirs):
            raise ArchiveError(f"member {ascii(name)[:200]} appears twice or as both a file and a folder")
        if any(rel[:i] in self.files for i in range(len(rel))):
            raise ArchiveError(f"member {ascii(name)[:200]} is inside something that is a file")
        self.dirs.update(rel[:i] for i in range(len(rel)))
        (self.dirs if is_dir else self.files).add(rel)
        return rel


# -- the stream -------------------------------------------------------------------------------------
class _Budget:
    """The decompressed stream tarfile reads: counts bytes against a total cap (a gzip bomb stops here),
    allows at most :data:`HEADER_BUDGET` between two members (a pax or long-name record claiming a GiB is
    read into memory by tarfile before it returns the member), and keeps the last bytes for the end check."""

    TAIL = 1 << 16

    def __init__(self, gz: IO[bytes], limit: int):
        self._gz, self._left, self.pos = gz, limit, 0
        self._stop: int | None = None
        self._tail = bytearray()

    @property
    def tail(self) -> bytes:
        return bytes(self._tail[-self.TAIL:])

    def headers_only(self, on: bool) -> None:
        self._stop = self.pos + HEADER_BUDGET if on else None

    def read(self, n: int = -1) -> bytes:
        n = self._left + 1 if n is None or n < 0 else min(n, self._left + 1)
        data = self._gz.read(n)
        self.pos += len(data)
        self._left -= len(data)
        if self._left < 0:
            raise ArchiveError("it unpacks to more than the size cap allows (headers included)")
        if self._stop is not None and self.pos > self._stop:
            raise ArchiveError("a tar header record (or a folder's data) is larger than any artifact needs")
        self._tail += data
        if len(self._tail) > 4 * self.TAIL:  # trimmed now and then: cheap even for 10 KB reads
            del self._tail[:-self.TAIL]
        return data


def _check_type(m: tarfile.TarInfo) -> None:
    if not m.issparse() and (m.isdir() or m.type in (tarfile.REGTYPE, tarfile.AREGTYPE)):
        return
    what = {tarfile.SYMTYPE: "a symbolic link", tarfile.LNKTYPE: "a hard link", tarfile.CHRTYPE: "a device node",
            tarfile.BLKTYPE: "a device node", tarfile.FIFOTYPE: "a fifo"}.get(m.type, "not a regular file")
    what = "a sparse file" if m.issparse() else what
    raise ArchiveError(f"member {ascii(m.name)[:200]} is {what} (only regular files and folders are allowed)")


def _check_size(m: tarfile.TarInfo, rel: tuple[str, ...], total: int, limits: Limits) -> None:
    cap = MAX_MANIFEST_BYTES if rel == (MANIFEST,) else limits.max_file_bytes
    if m.size > cap:
        raise ArchiveError(f"member {ascii(m.name)[:200]} is {m.size} bytes, over the cap of {cap} per "
                           f"{'manifest' if rel == (MANIFEST,) else 'file'} (set {ENV_MAX_FILE_BYTES} to raise it)")
    if total > limits.max_bytes:
        raise ArchiveError(f"it unpacks to more than {limits.max_bytes} bytes, the cap (set {ENV_MAX_BYTES} "
                           f"to raise it)")


def _copy(src: IO[bytes], size: int, out: IO[bytes] | None, keep: bool) -> tuple[str, bytes]:
    """Read exactly ``size`` bytes, hashing them (and writing them to ``out``); the bytes if ``keep``."""
    h, kept, left = hashlib.sha256(), [], size
    while left:
        chunk = src.read(min(_CHUNK, left))
        if not chunk:
            raise ArchiveError("it ends in the middle of a file (truncated)")
        h.update(chunk)
        left -= len(chunk)
        if out is not None:
            out.write(chunk)
        if keep:
            kept.append(chunk)
    return h.hexdigest(), b"".join(kept)


#: what a damaged stream raises inside gzip, zlib and tarfile
_DAMAGE = (tarfile.TarError, EOFError, zlib.error, gzip.BadGzipFile, ValueError, OverflowError, UnicodeError)


def read_archive(path: Path, limits: Limits, dest: Path | None = None) -> Contents:
    """Read the archive at ``path`` to its end, checking everything its bytes can show; raises
    :class:`ArchiveError`. With ``dest`` (an empty folder), its files are also written there (mode from the
    umask, never the archive's); without, nothing is written anywhere."""
    try:
        st = os.stat(path)
    except OSError as exc:
        raise ArchiveError(f"cannot read it ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        raise ArchiveError("it is not a regular file")
    try:
        with open(path, "rb") as raw, gzip.GzipFile(fileobj=raw, mode="rb") as gz:
            return _read_stream(gz, limits, dest)
    except ArchiveError:
        raise
    except RecursionError:
        raise ArchiveError("damaged (nested too deeply to read)") from None
    except _DAMAGE as exc:
        raise ArchiveError(f"damaged or not a .tar.gz ({_line(exc)})") from None
    except OSError as exc:
        if dest is not None:
            raise  # the store's disk (full, read-only): the CLI reports it as one line
        raise ArchiveError(f"damaged or unreadable ({_line(exc)})") from None


def _read_stream(gz: IO[bytes], limits: Limits, dest: Path | None) -> Contents:
    stream = _Budget(gz, limits.max_bytes + MAX_MEMBERS * 2048 + HEADER_BUDGET)
    layout, found, total, count = _Layout(), Contents(), 0, 0
    stream.headers_only(True)
    with tarfile.open(fileobj=stream, mode="r|") as tar:  # type: ignore[call-overload]
        while (m := tar.next()) is not None:
            stream.headers_only(False)
            count += 1
            if count > MAX_MEMBERS:
                raise ArchiveError(f"it has more than {MAX_MEMBERS} members")
            _check_type(m)
            rel = layout.add(m.name, m.isdir())
            if m.isdir():
                if dest is not None and rel:
                    (dest.joinpath(*rel)).mkdir(parents=True, exist_ok=True)
                stream.headers_only(True)
                continue
            total += m.size
            _check_size(m, rel, total, limits)
            src = tar.extractfile(m)
            assert src is not None  # a regular file always has data
            out = _create(dest, rel) if dest is not None else None
            try:
                digest, kept = _copy(src, m.size, out, keep=rel == (MANIFEST,))
            finally:
                if out is not None:
                    out.close()
            found.files["/".join(rel)] = FileEntry(m.size, digest)
            if rel == (MANIFEST,):
                found.manifest_bytes = kept
            stream.headers_only(True)
        end = tar.offset
    _check_end(stream, end)
    if layout.key is None or MANIFEST not in found.files:
        raise ArchiveError(f"it holds no <kind>/<key>/{MANIFEST}: not an artifact archive")
    found.kind, found.key = layout.kind or "", layout.key
    return found


def _create(dest: Path, rel: tuple[str, ...]) -> IO[bytes]:
    target = dest.joinpath(*rel)
    target.parent.mkdir(parents=True, exist_ok=True)
    # O_EXCL | O_NOFOLLOW: only ever a new regular file (the folder is fresh and holds no links anyway)
    fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o666)
    return os.fdopen(fd, "wb")


def _check_end(stream: _Budget, end: int) -> None:
    """After the last member: only zeros (the end-of-archive blocks and padding) up to the end of the gzip
    stream, which is read to its end so that its CRC and length are checked. tarfile stops quietly at a
    damaged header, so trailing data means a damaged or doctored archive."""
    seen = stream.pos - end
    if seen > len(stream.tail):
        raise ArchiveError("damaged (the tar stream ends early)")
    rest, zeros = stream.tail[len(stream.tail) - seen:] if seen else b"", seen
    if rest.strip(b"\0"):
        raise ArchiveError("damaged (data after the last readable member: a broken tar header?)")
    while chunk := stream.read(_CHUNK):
        zeros += len(chunk)
        if chunk.strip(b"\0"):
            raise ArchiveError("damaged (data after the end of the tar archive)")
    if zeros < 2 * tarfile.BLOCKSIZE:
        raise ArchiveError("truncated (no end-of-archive marker)")


def _line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


# -- the manifest -----------------------------------------------------------------------------------
def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number JSON allows")


def _finite(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"{text} is not a finite number")
    return value


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise ValueError(f"key {k!r} appears twice")
        out[k] = v
    return out


def parse_manifest(data: bytes) -> dict[str, Any]:
    """The manifest as a dict, refused unless it is UTF-8 JSON (no NaN or infinities, no repeated keys,
    nested at most :data:`MAX_MANIFEST_DEPTH` deep) of the expected fields and types."""
    try:
        value = json.loads(data.decode("utf-8"), parse_constant=_no_constant, parse_float=_finite,
                           object_pairs_hook=_unique_keys)
    except RecursionError:
        raise ArchiveError(f"damaged manifest {MANIFEST} (nested too deeply to read)") from None
    except ValueError as exc:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise ArchiveError(f"damaged manifest {MANIFEST} ({_line(exc)})") from None
    if not isinstance(value, dict):
        raise ArchiveError(f"damaged manifest {MANIFEST} (a JSON {type(value).__name__}, not an object)")
    if json_depth(value, MAX_MANIFEST_DEPTH) > MAX_MANIFEST_DEPTH:
        raise ArchiveError(f"damaged manifest {MANIFEST} (nested more than {MAX_MANIFEST_DEPTH} deep)")
    _check_fields(value)
    return value


def _check_fields(m: dict[str, Any]) -> None:
    def bad(why: str) -> ArchiveError:
        return ArchiveError(f"damaged manifest {MANIFEST} ({why})")

    for name, types, what in (("kind", str, "a string"), ("key", str, "a string"), ("params", dict, "an object"),
                              ("version", (int, str), "an integer or a string")):
        if name not in m:
            raise bad(f"no {name!r}")
        if not isinstance(m[name], types) or isinstance(m[name], bool):
            raise bad(f"{name!r} is not {what} but {ascii(m[name])[:40]}")
    if "created" in m and not isinstance(m["created"], str):
        raise bad("'created' is not a string")
    if ("files" in m) != ("unpacked_size" in m):
        raise bad("'files' and 'unpacked_size' come together")
    if "files" not in m:
        return
    files, size = m["files"], m["unpacked_size"]
    if not isinstance(files, dict) or not isinstance(size, int) or isinstance(size, bool) or size < 0:
        raise bad("'files' is not a table of files or 'unpacked_size' not a byte count")
    for rel, entry in files.items():
        split_name(rel)
        ok = isinstance(entry, dict) and set(entry) == {"size", "sha256"} and isinstance(entry["size"], int) \
            and not isinstance(entry["size"], bool) and entry["size"] >= 0 \
            and isinstance(entry["sha256"], str) and SHA_RE.fullmatch(entry["sha256"])
        if not ok:
            raise bad(f"the entry for {ascii(rel)[:200]} is not {{size, sha256}}")


def check_files(manifest: dict[str, Any], found: Contents) -> bool:
    """Whether the manifest lists file hashes (archives written before they were recorded do not); when
    it does, every file must be listed, with its size and SHA-256, and nothing else."""
    if "files" not in manifest:
        return False
    listed = {rel: FileEntry(e["size"], e["sha256"]) for rel, e in manifest["files"].items()}
    actual = {rel: e for rel, e in found.files.items() if rel != MANIFEST}
    for rel in sorted(set(listed) | set(actual)):
        if rel not in actual:
            raise ArchiveError(f"its manifest lists {ascii(rel)[:200]}, which it does not hold")
        if rel not in listed:
            raise ArchiveError(f"it holds {ascii(rel)[:200]}, which its manifest does not list")
        if listed[rel] != actual[rel]:
            raise ArchiveError(f"{ascii(rel)[:200]} does not match the size and SHA-256 in its manifest "
                               f"(damaged or replaced)")
    if manifest["unpacked_size"] != sum(e.size for e in actual.values()):
        raise ArchiveError("its manifest's unpacked_size is not the sum of its files' sizes")
    return True


# -- writing ----------------------------------------------------------------------------------------
def hash_file(path: Path) -> FileEntry:
    h, size = hashlib.sha256(), 0
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            h.update(chunk)
            size += len(chunk)
    return FileEntry(size, h.hexdigest())


def file_table(root: Path, rels: Iterable[str]) -> dict[str, Any]:
    """The manifest fields ``files`` and ``unpacked_size`` for the files ``rels`` under ``root``."""
    files = {rel: hash_file(root / rel) for rel in sorted(rels)}
    return {"files": {rel: e.as_json() for rel, e in files.items()},
            "unpacked_size": sum(e.size for e in files.values())}


def write_archive(out: Path, folder: str, manifest: bytes, files: dict[str, Path]) -> None:
    """Write ``out``: ``folder/ARTIFACT.json`` (``manifest``) and ``folder/<rel>`` for each of ``files``,
    sorted, as regular files with zeroed times and owners and a fixed mode, so the same artifact gives the
    same bytes."""
    import io

    names = sorted([MANIFEST, *files])
    with open(out, "wb") as raw, gzip.GzipFile(filename="", fileobj=raw, mode="wb", mtime=0) as gz, \
            tarfile.open(fileobj=gz, mode="w") as tar:
        for rel in names:
            info = tarfile.TarInfo(f"{folder}/{rel}")
            info.mode = 0o644  # mtime, uid, gid and owner names default to 0 and "": nothing of this machine
            if rel == MANIFEST:
                info.size = len(manifest)
                tar.addfile(info, io.BytesIO(manifest))
                continue
            with open(files[rel], "rb") as fh:
                info.size = os.fstat(fh.fileno()).st_size
                tar.addfile(info, fh)
