"""The content-addressed artifact store (datasets, skill models and priors, built once).

Datasets, skill models, BC policies and behavioural priors are *artifacts*: each is determined by its kind,
its parameters and the version of the recipe that builds it, so it is stored under the hash of exactly
those, built once, and reused by every later command that asks for the same thing.

Layout under the root (default: :func:`default_root`)::

    <root>/<kind>/<key>/            one artifact (a directory; its files are the builder's business)
    <root>/<kind>/<key>/ARTIFACT.json   the manifest, written last: its presence means "complete"
    <root>/<kind>/.<key>.tmp-<pid>@<host>-<rand>/   a build in progress (never read as an artifact)
    <root>/<kind>/.<key>.partial/       finished steps of a resumable build (see :meth:`partial_dir`)

A build writes into a temporary directory next to the target and renames it into place in one
``os.rename``, after writing the manifest inside it. So a crash (Ctrl-C, ``kill -9``, power loss) leaves at
worst a temporary directory, which :meth:`ArtifactStore.exists` never reports; a directory without a
manifest is never mistaken for a complete artifact. Opening a store removes the stale temporary directories
(see :func:`is_stale_tmp`: their builder, on this host, is gone; or nothing touched them for a week), and
:meth:`ArtifactStore.clean_partial` removes those of dead builders on request. On a multi-node cluster
the root must be shared storage (rename is atomic within one filesystem).

An artifact moves between machines as a ``.tar.gz`` (:meth:`ArtifactStore.export_artifact`,
:meth:`ArtifactStore.import_artifact`); the format and the checks an import makes before anything lands in
the store are in :mod:`reskill_bench.archive` and ``docs/artifacts.md``.

Example::

    store = ArtifactStore()
    path = store.build("dataset", {"task": "fetch-hook", "episodes": 2000, "seed": 0},
                       lambda tmp: write_dataset(tmp / "data.hdf5"))
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import socket
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from reskill_bench import archive
from reskill_bench.errors import UserError
from reskill_bench.io import current_umask

__all__ = ["ArtifactStore", "canonical_json", "default_root", "MANIFEST", "ENV_VAR", "ARCHIVE_SUFFIX"]

ENV_VAR = "RESKILL_BENCH_CACHE"
MANIFEST = archive.MANIFEST


#: what ``export_artifact`` writes and ``import_artifact`` reads
ARCHIVE_SUFFIX = ".tar.gz"
#: an artifact's TensorBoard logs are a record of its build, not part of it: archives leave them out
ARCHIVE_SKIP = ("tb",)

#: a temporary build directory nothing has touched for this long is debris whoever made it
STALE_TMP_AGE_S = 7 * 24 * 3600.0


def default_root() -> Path:
    """The one cache root of every command (artifacts and trial checkpoints): ``$RESKILL_BENCH_CACHE`` if
    set and not empty, else ``$XDG_CACHE_HOME/reskill-bench`` if that is an absolute path (the XDG rule),
    else ``~/.cache/reskill-bench``."""
    env = os.environ.get(ENV_VAR, "").strip()
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    if xdg and Path(xdg).is_absolute():
        return Path(xdg) / "reskill-bench"
    return Path.home() / ".cache" / "reskill-bench"


def _plain(value: Any) -> Any:
    """JSON-able form of a parameter value (numpy scalars/arrays, tuples, paths)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float) and value.is_integer():
        # 1.0 and 1 mean the same parameter; hash them the same way.
        return int(value)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"artifact parameter of type {type(value).__name__} cannot be hashed: {value!r}")


def canonical_json(obj: Any) -> str:
    """Deterministic JSON (sorted keys, no whitespace) of plain parameter values."""
    return json.dumps(_plain(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)


def digest(obj: Any, *, plain: bool = True) -> str:
    """The project's one content hash: sha256 over sorted-key, compact JSON, its first 16 hex digits (64 bits:
    collisions are not a practical concern here).

    ``plain`` (artifact keys): the values are normalised first (:func:`canonical_json`: 1.0 and 1 hash alike,
    numpy values and paths as plain JSON, NaN refused). ``plain=False`` (trial config hashes): the JSON as
    ``json.dumps`` writes it, other objects by ``str``; the committed trials' hashes were computed so."""
    text = canonical_json(obj) if plain else json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class ArtifactStore:
    """A directory of content-addressed artifacts.

    ``kind`` names the recipe (``dataset``, ``skill-model``, ...); ``params`` is everything that
    determines the result; ``version`` is the recipe's code version (bump it when the builder's output
    changes for the same params, so old artifacts are not reused).
    """

    def __init__(self, root: str | os.PathLike | None = None, clean: bool = True):
        self.root = Path(root).expanduser() if root is not None else default_root()
        if clean:
            self._remove_stale_tmp()

    def _remove_stale_tmp(self) -> None:
        """Remove stale temporary build directories (see :func:`is_stale_tmp`); a store that cannot be
        listed is left alone (the command that needs it reports why)."""
        try:
            kinds = [p for p in self.root.iterdir() if p.is_dir()] if self.root.is_dir() else []
            for d in kinds:
                for p in d.iterdir():
                    if is_stale_tmp(p):
                        shutil.rmtree(p, ignore_errors=True)
        except OSError:
            pass

    def __repr__(self) -> str:
        return f"ArtifactStore({str(self.root)!r})"

    # -- addressing -----------------------------------------------------------------------------
    @staticmethod
    def key(kind: str, params: Mapping[str, Any], version: str | int = 1) -> str:
        """The artifact's key: sha256 over the canonical JSON of (kind, version, params), 16 hex digits
        shown (64 bits: collisions are not a practical concern for a cache)."""
        _check_kind(kind)
        return digest({"kind": kind, "version": version, "params": params})

    def path(self, kind: str, key: str) -> Path:
        """Where the artifact ``key`` of ``kind`` lives (whether or not it exists yet)."""
        _check_kind(kind)
        return self.root / kind / key

    def partial_dir(self, kind: str, key: str) -> Path:
        """Scratch space for a *resumable* build of ``key``: a builder that works in steps (a dataset's
        chunks) keeps finished steps here, so a rerun after an interruption picks up where it stopped.
        It is never an artifact; the builder removes it once the artifact is complete."""
        _check_kind(kind)
        return self.root / kind / f".{key}.partial"

    def exists(self, kind: str, key: str) -> bool:
        """True only for a complete artifact (its manifest is present)."""
        return (self.path(kind, key) / MANIFEST).is_file()

    def manifest(self, kind: str, key: str) -> dict[str, Any]:
        """The manifest of a complete artifact (kind, key, version, params, created, plus builder info)."""
        p = self.path(kind, key) / MANIFEST
        try:
            return json.loads(p.read_text())
        except FileNotFoundError:
            raise UserError(f"no complete {kind} artifact {key} in {self.root}") from None
        except json.JSONDecodeError as exc:
            raise UserError(f"corrupt artifact manifest {p}: {exc}") from None

    def list(self, kind: str) -> list[str]:
        """Keys of the complete artifacts of ``kind``."""
        d = self.root / kind
        if not d.is_dir():
            return []
        return sorted(p.name for p in d.iterdir() if not p.name.startswith(".") and (p / MANIFEST).is_file())

    # -- building -------------------------------------------------------------------------------
    def build(
        self,
        kind: str,
        params: Mapping[str, Any],
        builder: Callable[[Path], Mapping[str, Any] | None],
        version: str | int = 1,
    ) -> Path:
        """The artifact for (kind, params, version): reused if complete, else built now.

        ``builder(tmp_dir)`` writes the artifact's files into ``tmp_dir`` (an empty directory on the same
        filesystem as the target) and may return a dict of extra manifest entries (counts, metrics). The
        manifest is written last, then the directory is renamed into place. If two processes build the
        same artifact at once, the first rename wins and the other's copy is discarded.
        """
        key = self.key(kind, params, version)
        target = self.path(kind, key)
        if self.exists(kind, key):
            return target
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{key}.tmp-{os.getpid()}@{_host()}-", dir=target.parent))
        try:
            os.chmod(tmp, 0o777 & ~current_umask())  # mkdtemp's 0o700 would hide the artifact from others
            extra = builder(tmp) or {}
            manifest = {
                "kind": kind, "key": key, "version": version, "params": _plain(params),
                "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **_plain(dict(extra)),
            }
            _write_atomic(tmp / MANIFEST, json.dumps(manifest, indent=2, sort_keys=True) + "\n")
            if target.exists() and not self.exists(kind, key):
                shutil.rmtree(target)  # a directory without a manifest is debris, not an artifact
            try:
                os.rename(tmp, target)
            except OSError:
                if not self.exists(kind, key):  # lost a race only if the winner is complete
                    raise
                shutil.rmtree(tmp, ignore_errors=True)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return target

    # -- moving artifacts between stores ------------------------------------------------------------
    def export_artifact(self, kind: str, key: str, out_file: str | os.PathLike) -> Path:
        """Write the complete artifact ``kind/key`` to ``out_file`` (a ``.tar.gz`` of ``<kind>/<key>/``
        without its TensorBoard logs; members sorted, times zeroed, so the same artifact gives the same bytes).
        The archive's manifest is the artifact's plus each file's size and SHA-256 and the total unpacked
        size (the format: :mod:`reskill_bench.archive`), so an import can tell a damaged or swapped file.

        Why: an artifact that is expensive or not bit-reproducible across machines (a trained skill model)
        can be shipped with committed results and imported on a fresh machine, instead of rebuilt."""
        src = self.path(kind, key)
        if not self.exists(kind, key):
            raise UserError(f"no complete {kind} artifact {key} in {self.root}")
        out = Path(out_file)
        if out.exists():
            raise UserError(f"{out} exists; not overwriting it")
        files = _archived_files(src)
        manifest = {**self.manifest(kind, key), **archive.file_table(src, files)}
        text = (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode()
        tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
        try:
            archive.write_archive(tmp, f"{kind}/{key}", text, files)
            os.replace(tmp, out)
        finally:
            tmp.unlink(missing_ok=True)
        return out

    def import_artifact(self, archive_file: str | os.PathLike, *, max_bytes: int | None = None,
                        max_file_bytes: int | None = None, note: Callable[[str], None] | None = None,
                        require_hashes: bool = False) -> tuple[str, str, bool]:
        """Add the artifact in ``archive_file`` (written by :meth:`export_artifact`) to this store.

        The whole archive is read and checked before anything lands in the store (the checks:
        :mod:`reskill_bench.archive`): gzip CRC, member types and names, sizes against the caps
        (``max_bytes`` in all and ``max_file_bytes`` per file, else ``$RESKILL_BENCH_ARCHIVE_MAX_BYTES`` and
        ``$RESKILL_BENCH_ARCHIVE_MAX_FILE_BYTES``, else 512 and 256 MiB), the manifest's shape, every file
        against the size and SHA-256 its manifest records, and the manifest's key against its own kind,
        params and version, so an imported artifact is exactly what the store would have built under that
        key. Only then is it unpacked into a temporary folder beside its place, checked again as written,
        and renamed into place; a refusal is a one-line :class:`UserError` and leaves the store as it was.

        An archive from before file hashes were recorded is imported with the hashes of what it holds
        written into the stored manifest, and ``note`` (default: a line on stderr) is told that its files
        could not be checked; with ``require_hashes`` (what a sweep asks of the archives it imports by itself)
        such an archive is refused instead, unless the store already holds its artifact, which is left as it
        is (as any artifact already in the store is). Returns (kind, key, whether it was imported now)."""
        path = Path(archive_file)
        limits = archive.Limits.resolve(max_bytes, max_file_bytes)
        try:
            found = archive.read_archive(path, limits)
            manifest = archive.parse_manifest(found.manifest_bytes)
            _check_claim(found, manifest)
            hashed = archive.check_files(manifest, found)
        except archive.ArchiveError as exc:
            raise UserError(f"cannot import artifact archive {path}: {exc}; nothing imported") from None
        kind, key = found.kind, found.key
        if self._complete(kind, key):
            return kind, key, False
        if require_hashes and not hashed:
            raise UserError(f"cannot import artifact archive {path}: its manifest lists no file hashes (exported "
                            f"before they were recorded), so its files cannot be checked; `reskill-bench "
                            f"artifacts import` takes it unchecked, and `artifacts export` then writes it with "
                            f"them; nothing imported")
        new = self._unpack(path, limits, found, None if hashed else manifest)
        if new and not hashed:
            (note or _note)(f"{path} has no file hashes (exported before they were recorded), so its files could "
                            f"not be checked against them; imported, with the hashes of what it held recorded")
        return kind, key, new

    def _complete(self, kind: str, key: str) -> bool:
        """A complete artifact, and not through a link (the store never holds one; an old import could
        have left one, which is debris)."""
        return not self.path(kind, key).is_symlink() and self.exists(kind, key)

    def _unpack(self, path: Path, limits: archive.Limits, found: archive.Contents,
                unhashed: dict[str, Any] | None) -> bool:
        """Unpack the checked archive beside its place and rename it in; False if another process won the
        race. ``unhashed``: the manifest of an archive without file hashes, written back with them."""
        kind, key = found.kind, found.key
        parent = self.root / kind
        made = _make_dirs(parent)
        tmp: Path | None = None
        placed = False
        try:
            tmp = Path(tempfile.mkdtemp(prefix=f".{key}.tmp-{os.getpid()}@{_host()}-", dir=parent))
            try:
                again = archive.read_archive(path, limits, dest=tmp)
            except archive.ArchiveError as exc:
                raise UserError(f"cannot import artifact archive {path}: {exc}; nothing imported") from None
            if again.files != found.files:
                raise UserError(f"cannot import artifact archive {path}: it changed while being imported; "
                                f"nothing imported")
            if unhashed is not None:
                rels = [rel for rel in found.files if rel != MANIFEST]
                complete = {**unhashed, **archive.file_table(tmp, rels)}
                _write_atomic(tmp / MANIFEST, json.dumps(complete, indent=2, sort_keys=True) + "\n")
            os.chmod(tmp, 0o777 & ~current_umask())  # mkdtemp's 0o700 would hide the artifact from others
            target = self.path(kind, key)
            if not self._complete(kind, key):  # another import may have just finished: that one stays
                _remove_debris(target)
            try:
                os.rename(tmp, target)
                placed = True
            except OSError:
                if not self._complete(kind, key):  # lost a race only if the winner is complete
                    raise
            return placed
        finally:
            if not placed:
                if tmp is not None:
                    shutil.rmtree(tmp, ignore_errors=True)
                for d in reversed(made):  # a refusal leaves no new empty <kind>/ (or root) behind
                    _rmdir_quiet(d)

    def clean_partial(self, kind: str | None = None, older_than_s: float = 0.0) -> list[Path]:
        """Remove leftover temporary build directories (of dead builds) and manifest-less debris.

        Only directories whose builder process is gone (or that are older than ``older_than_s`` when the
        pid cannot be checked) are removed; returns what was removed.
        """
        kinds = [kind] if kind else [p.name for p in self.root.iterdir() if p.is_dir()] if self.root.is_dir() else []
        removed = []
        for k in kinds:
            d = self.root / k
            if not d.is_dir():
                continue
            for p in d.iterdir():
                if p.name.startswith(".") and ".tmp-" in p.name:
                    pid = _tmp_pid(p.name)
                    alive = pid is not None and pid_alive(pid)
                    if not alive and time.time() - p.stat().st_mtime >= older_than_s:
                        shutil.rmtree(p, ignore_errors=True)
                        removed.append(p)
        return removed


def _archived_files(src: Path) -> dict[str, Path]:
    """The files of the artifact at ``src`` an archive holds (relative path -> file): all but the manifest
    (written separately) and the TensorBoard logs. Refused: a link, or a name import would refuse."""
    files = {}
    for p in sorted(src.rglob("*")):
        rel = p.relative_to(src).as_posix()
        if rel.split("/")[0] in ARCHIVE_SKIP or rel == MANIFEST or (p.is_dir() and not p.is_symlink()):
            continue
        if p.is_symlink() or not p.is_file():
            raise UserError(f"{p} is not a regular file; an artifact archive holds regular files only")
        try:
            archive.split_name(rel)
        except archive.ArchiveError as exc:
            raise UserError(f"{p}: cannot go in an artifact archive: {exc}") from None
        files[rel] = p
    return files


def _check_claim(found: archive.Contents, manifest: Mapping[str, Any]) -> None:
    """The manifest names the archive's folder and its params hash to that key."""
    kind, key = manifest["kind"], manifest["key"]
    try:
        actual = ArtifactStore.key(kind, manifest["params"], manifest["version"])
    except (TypeError, ValueError) as exc:  # a kind _check_kind refuses, a value canonical_json cannot hash
        raise archive.ArchiveError(f"damaged manifest {MANIFEST} ({exc})") from None
    if (kind, key) != (found.kind, found.key) or actual != key:
        raise archive.ArchiveError(f"its manifest does not match its key (folder {found.kind}/{found.key}, "
                                   f"manifest {ascii(kind)[:80]}/{ascii(key)[:80]}, params hash to {actual})")


def _make_dirs(d: Path) -> list[Path]:
    """``mkdir -p d``; returns the folders it created, outermost first, so a refusal can remove them."""
    missing = []
    while not d.exists() and d != d.parent:
        missing.append(d)
        d = d.parent
    made = []
    for m in reversed(missing):
        try:
            m.mkdir()
            made.append(m)
        except FileExistsError:
            pass  # another process made it: theirs, not ours to remove
    return made


def _rmdir_quiet(d: Path) -> None:
    try:
        d.rmdir()  # only if empty: something another process put there stays
    except OSError:
        pass


def _remove_debris(target: Path) -> None:
    """What sits where a complete artifact is about to go: a link, a file, or a folder without a manifest."""
    if target.is_symlink() or target.is_file():
        target.unlink()
    elif target.exists():
        shutil.rmtree(target)  # a directory without a manifest is debris, not an artifact


def _note(text: str) -> None:
    print(f"reskill-bench: note: {text}", file=sys.stderr)


def _check_kind(kind: str) -> None:
    if not kind or "/" in kind or kind.startswith("."):
        raise ValueError(f"artifact kind must be a plain name, got {kind!r}")


def _host() -> str:
    return (socket.gethostname() or "host").replace("/", "_")[:64]


def _tmp_pid(name: str) -> int | None:
    try:
        return int(name.split(".tmp-", 1)[1].split("-", 1)[0].split("@", 1)[0])
    except (IndexError, ValueError):
        return None


def _tmp_host(name: str) -> str | None:
    """The builder's host recorded in a temporary directory's name (None in names from before hosts were)."""
    rest = name.split(".tmp-", 1)[1] if ".tmp-" in name else ""
    if "@" not in rest:
        return None
    return rest.split("@", 1)[1].rsplit("-", 1)[0]


def is_stale_tmp(p: Path, now: float | None = None) -> bool:
    """Whether ``p`` is a temporary build directory (``.<key>.tmp-<pid>@<host>-<rand>``) that no live build
    owns: made on this host by a process that is gone, or (another host's, or an older name without a
    host, whose process this host cannot check) untouched for :data:`STALE_TMP_AGE_S`. A name without a
    host whose pid is not alive here counts as stale after a day."""
    if not (p.name.startswith(".") and ".tmp-" in p.name):
        return False
    try:
        age = (now or time.time()) - p.stat().st_mtime
    except OSError:
        return False
    if age >= STALE_TMP_AGE_S:
        return True
    pid, host = _tmp_pid(p.name), _tmp_host(p.name)
    if pid is None:
        return False
    if host == _host():
        return not pid_alive(pid)
    return host is None and age >= 24 * 3600.0 and not pid_alive(pid)


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists on this host (one of another user's counts)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except PermissionError:
        return True
    except (ProcessLookupError, OverflowError, ValueError):
        return False
    return True


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
