"""Importing hostile or damaged artifact archives: each is refused in one line, and the store is left exactly
as it was (no new folders, no partial files, nothing written outside it); genuine and old archives import.

Every archive is built here with tarfile and gzip: no binaries are committed."""

from __future__ import annotations

import gzip
import hashlib
import io
import json
import os
import subprocess
import sys
import tarfile
import uuid
from pathlib import Path

import pytest

from reskill_bench import archive
from reskill_bench.cli import main
from reskill_bench.errors import UserError
from reskill_bench.store import MANIFEST, ArtifactStore
from reskill_bench.sweep.driver import import_shipped

REPO = Path(__file__).resolve().parent.parent
KIND = "skill-model"
PARAMS = {"task": "fetch-push-control", "episodes": 3}
FILES = {"model.pt": b"\x00weights\x01" * 100, "metrics.csv": b"epoch,loss\n1,0.5\n"}


# -- building archives ------------------------------------------------------------------------------
def _info(name: str, kind: bytes = tarfile.REGTYPE, data: bytes = b"", link: str = "") -> tuple:
    info = tarfile.TarInfo(name)
    info.type, info.size, info.linkname, info.mode = kind, len(data) if kind == tarfile.REGTYPE else 0, link, 0o644
    return info, data


def _gz(raw: bytes, level: int = 9) -> bytes:
    buf = io.BytesIO()
    with gzip.GzipFile(fileobj=buf, mode="wb", mtime=0, compresslevel=level) as gz:
        gz.write(raw)
    return buf.getvalue()


def _tar(members: list[tuple]) -> bytes:
    """The uncompressed tar of ``members`` ((TarInfo, data) pairs)."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w", format=tarfile.PAX_FORMAT) as tar:
        for info, data in members:
            tar.addfile(info, io.BytesIO(data) if info.isreg() else None)
    return buf.getvalue()


def _unterminated(members: list[tuple]) -> bytes:
    """A tar of ``members`` without its end-of-archive blocks (as if cut after the last header)."""
    out = b""
    for info, data in members:
        out += info.tobuf(tarfile.PAX_FORMAT) + data + b"\0" * (-len(data) % tarfile.BLOCKSIZE)
    return out


def _key() -> str:
    return ArtifactStore.key(KIND, PARAMS, 2)


def _manifest(old: bool = False, **change) -> dict:
    m = {"kind": KIND, "key": _key(), "version": 2, "params": dict(PARAMS), "created": "2026-01-01T00:00:00+0000"}
    if not old:
        m["files"] = {rel: {"size": len(d), "sha256": hashlib.sha256(d).hexdigest()} for rel, d in FILES.items()}
        m["unpacked_size"] = sum(len(d) for d in FILES.values())
    m.update(change)
    return m


def _members(manifest: bytes | dict | None = None, files: dict | None = None, top: str | None = None) -> list:
    """A genuine artifact's members (or with ``manifest``/``files``/folder ``top`` replaced)."""
    top = top or f"{KIND}/{_key()}"
    manifest = _manifest() if manifest is None else manifest
    text = manifest if isinstance(manifest, bytes) else json.dumps(manifest, indent=2).encode()
    files = FILES if files is None else files
    return [_info(f"{top}/{MANIFEST}", data=text)] + [_info(f"{top}/{rel}", data=d) for rel, d in files.items()]


def _genuine_bytes(tmp_path: Path) -> bytes:
    """What ``artifacts export`` writes for the artifact of FILES (exported once per test)."""
    if (tmp_path / "src.tar.gz").exists():
        return (tmp_path / "src.tar.gz").read_bytes()
    store = ArtifactStore(tmp_path / "src")

    def builder(tmp):
        for rel, data in FILES.items():
            (tmp / rel).write_bytes(data)

    store.build(KIND, PARAMS, builder, version=2)
    return store.export_artifact(KIND, _key(), tmp_path / "src.tar.gz").read_bytes()


def _flipped(tmp_path: Path) -> bytes:
    raw = bytearray(_genuine_bytes(tmp_path))
    mid = len(raw) // 2
    raw[mid:mid + 64] = bytes(b ^ 0xFF for b in raw[mid:mid + 64])
    return bytes(raw)


def _crc_fails() -> bytes:
    """64 bytes of an old archive's (no file hashes) model flipped in a stored, uncompressed gzip stream:
    everything reads, only the gzip CRC can tell."""
    raw = bytearray(_gz(_tar(_members(manifest=_manifest(old=True))), level=0))
    at = raw.index(FILES["model.pt"][:20]) + 100
    raw[at:at + 64] = bytes(b ^ 0xFF for b in raw[at:at + 64])
    return bytes(raw)


ESCAPE = f"/tmp/reskill-escape-{uuid.uuid4().hex}"
IN = f"{KIND}/{_key()}"
DEEP = b"[" * 200_000 + b"]" * 200_000

# name -> (builder of the archive's bytes from tmp_path, what the refusal must say)
CASES = {
    "dotdot": (lambda t: _gz(_tar(_members() + [_info("../../escape", data=b"x")])), "'..'"),
    "absolute": (lambda t: _gz(_tar(_members() + [_info(str(t / "abs-escape"), data=b"x")])), "absolute"),
    "hidden-kind": (lambda t: _gz(_tar(_members(top=f".hidden/{_key()}"))), "not an artifact kind"),
    "hidden-key": (lambda t: _gz(_tar(_members(top=f"{KIND}/.{_key()}"))), "not an artifact key"),
    "dotdot-inside": (lambda t: _gz(_tar(_members() + [_info(f"{IN}/../../../../escape", data=b"x")])), "'..'"),
    "symlink-absolute": (lambda t: _gz(_tar(_members() + [_info(f"{IN}/out", tarfile.SYMTYPE, link="/tmp"),
                                                          _info(f"{IN}/out/{Path(ESCAPE).name}", data=b"x")])),
                         "symbolic link"),
    "symlink-relative": (lambda t: _gz(_tar(_members() + [_info(f"{IN}/out", tarfile.SYMTYPE, link="../../.."),
                                                          _info(f"{IN}/out/escape", data=b"x")])), "symbolic link"),
    "manifest-symlink": (lambda t: _gz(_tar([_info(f"{IN}/{MANIFEST}", tarfile.SYMTYPE, link="/etc/passwd")]
                                            + _members()[1:])), "symbolic link"),
    "hardlink-etc": (lambda t: _gz(_tar(_members() + [_info(f"{IN}/pw", tarfile.LNKTYPE, link="/etc/passwd")])),
                     "hard link"),
    "hardlink-tmp": (lambda t: _gz(_tar(_members() + [_info(f"{IN}/t", tarfile.LNKTYPE, link=str(t / "victim"))])),
                     "hard link"),
    "device": (lambda t: _gz(_tar(_members() + [_info(f"{IN}/null", tarfile.CHRTYPE)])), "device node"),
    "fifo": (lambda t: _gz(_tar(_members() + [_info(f"{IN}/pipe", tarfile.FIFOTYPE)])), "a fifo"),
    "folder-symlink-dot": (lambda t: _gz(_tar([_info(IN, tarfile.SYMTYPE, link=".")] + _members())), "symbolic link"),
    "folder-symlink-up": (lambda t: _gz(_tar([_info(IN, tarfile.SYMTYPE, link="..")] + _members())), "symbolic link"),
    "manifest-list": (lambda t: _gz(_tar(_members(manifest=b"[1, 2]"))), "not an object"),
    "manifest-string": (lambda t: _gz(_tar(_members(manifest=b'"skill-model"'))), "not an object"),
    "manifest-not-json": (lambda t: _gz(_tar(_members(manifest=b"{kind: 1"))), "damaged manifest"),
    "kind-a-number": (lambda t: _gz(_tar(_members(manifest=_manifest(kind=5)))), "'kind' is not a string"),
    "kind-dotdot": (lambda t: _gz(_tar(_members(manifest=_manifest(kind="../x")))), "manifest"),
    "params-a-list": (lambda t: _gz(_tar(_members(manifest=_manifest(params=[1])))), "'params' is not an object"),
    "nan-parameter": (lambda t: _gz(_tar(_members(manifest=json.dumps(_manifest(params={"x": float("nan")}))
                                                   .encode()))), "NaN is not a number"),
    "infinite-parameter": (lambda t: _gz(_tar(_members(manifest=b'{"params": {"x": 1e400}}'))), "not a finite"),
    "repeated-key": (lambda t: _gz(_tar(_members(manifest=b'{"kind": "a", "kind": "b"}'))), "appears twice"),
    "nested-200000": (lambda t: _gz(_tar(_members(manifest=DEEP))), "nested too deeply"),
    "nested-100": (lambda t: _gz(_tar(_members(manifest=_manifest(extra=json.loads("[" * 100 + "]" * 100))))),
                   "nested more than 64"),
    "manifest-key-mismatch": (lambda t: _gz(_tar(_members(manifest=_manifest(params={"episodes": 4})))),
                              "does not match its key"),
    "files-table-malformed": (lambda t: _gz(_tar(_members(manifest=_manifest(files={"model.pt": 1})))),
                              "is not {size, sha256}"),
    "swapped-model": (lambda t: _gz(_tar(_members(files={**FILES, "model.pt": b"other weights"}))),
                      "does not match the size and SHA-256"),
    "unlisted-file": (lambda t: _gz(_tar(_members(files={**FILES, "extra.bin": b"x"}))), "does not list"),
    "missing-file": (lambda t: _gz(_tar(_members(files={"model.pt": FILES["model.pt"]}))), "does not hold"),
    "duplicate-member": (lambda t: _gz(_tar(_members() + [_info(f"{IN}/model.pt", data=b"x")])), "appears twice"),
    "file-as-folder": (lambda t: _gz(_tar(_members() + [_info(f"{IN}/model.pt/inner", data=b"x")])),
                       "inside something that is a file"),
    "two-folders": (lambda t: _gz(_tar(_members() + [_info(f"{KIND}/{'0' * 16}/x", data=b"x")])), "outside the one"),
    "loose-file": (lambda t: _gz(_tar([_info("loose-file", data=b"x")])), "not an artifact archive"),
    "no-manifest": (lambda t: _gz(_tar(_members()[1:])), "holds no"),
    "control-character": (lambda t: _gz(_tar(_members() + [_info(f"{IN}/a\nb", data=b"x")])), "control character"),
    "pax-record-bomb": (lambda t: _gz(_tar([(_pax(), b"")] + _members())), "tar header record"),
    "data-after-the-end": (lambda t: _gz(_tar(_members()) + b"junk" * 300), "data after"),
    "truncated": (lambda t: _genuine_bytes(t)[: len(_genuine_bytes(t)) // 2], "damaged"),
    "flipped-bytes": (_flipped, "damaged"),
    "flipped-bytes-crc": (lambda t: _crc_fails(), "CRC check failed"),
    "not-gzip": (lambda t: b"not a tarball", "not a .tar.gz"),
    "empty-file": (lambda t: b"", "damaged"),
}


def _pax() -> tarfile.TarInfo:
    info, _ = _info(f"{IN}/metrics.csv.pax")
    info.type = tarfile.DIRTYPE
    info.pax_headers = {"comment": "x" * (2 << 20)}  # 2 MiB of pax record, read into memory by tarfile
    return info


# -- snapshots --------------------------------------------------------------------------------------
def _tree(root: Path) -> dict[str, tuple]:
    """Every path under ``root`` with its type, mode and contents (links not followed)."""
    out: dict[str, tuple] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            st = p.lstat()
            what = os.readlink(p) if p.is_symlink() else p.read_bytes() if p.is_file() else "dir"
            out[str(p.relative_to(root))] = (st.st_mode, what)
    return out


@pytest.fixture
def world(tmp_path, monkeypatch):
    """A store holding one other artifact, a private TMPDIR, and a file a hard link might aim at."""
    import tempfile

    store = ArtifactStore(tmp_path / "deep" / "store")

    def builder(tmp: Path) -> None:
        (tmp / "data.bin").write_bytes(b"data")

    store.build("dataset", {"n": 1}, builder)
    (tmp_path / "tmpdir").mkdir()
    (tmp_path / "victim").write_text("do not touch")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmpdir"))
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmpdir"))
    monkeypatch.setenv("RESKILL_BENCH_CACHE", str(store.root))
    return store


def _refused(store: ArtifactStore, path: Path, expect: str, **kwargs) -> None:
    before = _tree(path.parent)
    with pytest.raises(UserError) as info:
        store.import_artifact(path, **kwargs)
    message = str(info.value)
    assert "\n" not in message and str(path) in message and expect in message, message
    assert _tree(path.parent) == before  # the store and everything beside it, byte for byte
    assert not Path(ESCAPE).exists()


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_hostile_archive_is_refused_and_changes_nothing(world, tmp_path, case):
    build, expect = CASES[case]
    path = tmp_path / f"{case}.tar.gz"
    path.write_bytes(build(tmp_path))
    _refused(world, path, expect)


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_refusal_into_a_missing_store_creates_no_folders(tmp_path, case):
    build, expect = CASES[case]
    path = tmp_path / f"{case}.tar.gz"
    path.write_bytes(build(tmp_path))
    store = ArtifactStore(tmp_path / "none-yet")
    _refused(store, path, expect)
    assert not store.root.exists()


@pytest.mark.parametrize("case", ["truncated", "symlink-absolute", "nan-parameter", "swapped-model"])
def test_the_cli_reports_a_refusal_in_one_line_with_status_2(world, tmp_path, capsys, case):
    build, expect = CASES[case]
    path = tmp_path / f"{case}.tar.gz"
    path.write_bytes(build(tmp_path))
    before = _tree(tmp_path)
    assert main(["artifacts", "import", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and expect in err[0], err
    assert _tree(tmp_path) == before


def test_a_truncated_archive_through_a_subprocess(world, tmp_path):
    path = tmp_path / "cut.tar.gz"
    path.write_bytes(CASES["truncated"][0](tmp_path))
    got = subprocess.run([sys.executable, "-m", "reskill_bench.cli", "artifacts", "import", str(path)],
                         capture_output=True, text=True, timeout=120, env=os.environ.copy())
    assert got.returncode == 2 and len(got.stderr.strip().splitlines()) == 1, got.stderr
    assert "damaged" in got.stderr and got.stdout == ""


def test_a_sweep_stops_on_a_refused_shipped_archive(world, tmp_path):
    out = tmp_path / "results"
    (out / "artifacts").mkdir(parents=True)
    (out / "artifacts" / "bad.tar.gz").write_bytes(CASES["truncated"][0](tmp_path))
    before = _tree(world.root)
    with pytest.raises(UserError, match="bad.tar.gz: damaged"):
        import_shipped(out, world, print)
    assert _tree(world.root) == before


# -- size caps --------------------------------------------------------------------------------------
def test_the_total_cap_from_the_environment(world, tmp_path, monkeypatch):
    path = tmp_path / "big.tar.gz"
    zeros = b"\0" * (2 << 20)  # stands for the 1 GiB of zeros: the cap is set small instead
    files = {**FILES, "zeros.bin": zeros}
    table = {rel: {"size": len(d), "sha256": hashlib.sha256(d).hexdigest()} for rel, d in files.items()}
    manifest = _manifest(files=table, unpacked_size=sum(len(d) for d in files.values()))
    path.write_bytes(_gz(_tar(_members(manifest=manifest, files=files))))
    monkeypatch.setenv(archive.ENV_MAX_BYTES, "1M")
    _refused(world, path, f"more than {1 << 20} bytes")
    monkeypatch.setenv(archive.ENV_MAX_BYTES, "4M")
    assert world.import_artifact(path) == (KIND, _key(), True)  # within the cap: a valid archive imports


def test_the_per_file_cap_is_read_from_the_header_before_the_data(world, tmp_path, monkeypatch):
    """A highly compressible member over the cap is refused on its header: it is never unpacked."""
    path = tmp_path / "bomb.tar.gz"
    path.write_bytes(_gz(_tar(_members() + [_info(f"{IN}/zeros", data=b"\0" * (32 << 20))])))
    assert path.stat().st_size < 100_000
    furthest = []
    read = archive._Budget.read

    def counting(self, n=-1):
        data = read(self, n)
        furthest.append(self.pos)
        return data

    monkeypatch.setattr(archive._Budget, "read", counting)
    _refused(world, path, "over the cap of 1048576 per file", max_file_bytes=1 << 20)
    assert max(furthest) < 1 << 20  # stopped at the header, not after 32 MiB
    # a header that claims a GiB with no data behind it: refused for its size, not as truncated
    claim = tarfile.TarInfo(f"{IN}/huge")
    claim.size = 1 << 30
    path.write_bytes(_gz(_unterminated(_members()) + claim.tobuf(tarfile.PAX_FORMAT)))
    _refused(world, path, "over the cap")


def test_a_bad_cap_setting_is_a_user_error(world, tmp_path, monkeypatch):
    path = tmp_path / "a.tar.gz"
    path.write_bytes(_gz(_tar(_members())))
    monkeypatch.setenv(archive.ENV_MAX_BYTES, "lots")
    with pytest.raises(UserError, match=archive.ENV_MAX_BYTES):
        world.import_artifact(path)
    assert main(["artifacts", "import", "--max-bytes", "0", str(path)]) == 2


def test_a_manifest_over_its_cap(world, tmp_path):
    path = tmp_path / "m.tar.gz"
    path.write_bytes(_gz(_tar(_members(manifest=_manifest(pad="x" * (2 << 20))))))
    _refused(world, path, "per manifest")


def test_the_archive_must_be_a_regular_file(world, tmp_path):
    (tmp_path / "dir.tar.gz").mkdir()
    _refused(world, tmp_path / "dir.tar.gz", "not a regular file")


# -- what imports -----------------------------------------------------------------------------------
def test_a_genuine_export_round_trips(world, tmp_path, capsys):
    path = tmp_path / "good.tar.gz"
    path.write_bytes(_genuine_bytes(tmp_path))
    with tarfile.open(path) as tar:
        manifest = json.loads(tar.extractfile(f"{IN}/{MANIFEST}").read())
    assert manifest["files"] == _manifest()["files"] and manifest["unpacked_size"] == _manifest()["unpacked_size"]
    assert world.import_artifact(path) == (KIND, _key(), True)
    got = world.path(KIND, _key())
    assert {p.name: p.read_bytes() for p in got.iterdir() if p.name != MANIFEST} == FILES
    assert world.manifest(KIND, _key()) == manifest
    assert capsys.readouterr().err == ""  # verified: no note
    assert world.import_artifact(path) == (KIND, _key(), False)


def test_a_damaged_archive_of_a_present_artifact_is_still_refused(world, tmp_path):
    path = tmp_path / "good.tar.gz"
    path.write_bytes(_genuine_bytes(tmp_path))
    world.import_artifact(path)
    path.write_bytes(_flipped(tmp_path))
    _refused(world, path, "damaged")


def test_an_old_archive_without_file_hashes_imports_with_a_note(world, tmp_path):
    path = tmp_path / "old.tar.gz"
    path.write_bytes(_gz(_tar(_members(manifest=_manifest(old=True)))))
    notes: list[str] = []
    assert world.import_artifact(path, note=notes.append) == (KIND, _key(), True)
    assert len(notes) == 1 and "no file hashes" in notes[0] and str(path) in notes[0]
    stored = world.manifest(KIND, _key())
    assert stored["files"] == _manifest()["files"] and stored["unpacked_size"] == _manifest()["unpacked_size"]
    again = world.export_artifact(KIND, _key(), tmp_path / "again.tar.gz")  # now exports with hashes
    fresh = ArtifactStore(tmp_path / "fresh")
    assert fresh.import_artifact(again, note=notes.append) == (KIND, _key(), True) and len(notes) == 1


def test_the_cli_prints_the_note_on_stderr(world, tmp_path, capsys):
    path = tmp_path / "old.tar.gz"
    path.write_bytes(_gz(_tar(_members(manifest=_manifest(old=True)))))
    assert main(["artifacts", "import", str(path)]) == 0
    out, err = capsys.readouterr()
    assert out.startswith("imported: ") and err.startswith("reskill-bench: note: ") and len(err.splitlines()) == 1


COMMITTED = sorted(REPO.glob("results/*/artifacts/*.tar.gz"))


@pytest.mark.parametrize("path", COMMITTED, ids=lambda p: p.name)
def test_a_committed_archive_still_imports(tmp_path, path):
    store = ArtifactStore(tmp_path / "store")
    kind, key, new = store.import_artifact(path, note=lambda text: None)
    assert new and store.exists(kind, key) and f"{kind}-{key}" in path.name
    files = store.manifest(kind, key)["files"]
    assert set(files) == {p.name for p in store.path(kind, key).iterdir()} - {MANIFEST}


def test_a_link_left_in_the_store_by_an_old_import_is_replaced(world, tmp_path):
    """An import before these checks could leave <kind>/<key> as a link to the store itself."""
    (world.root / KIND).mkdir()
    os.symlink(".", world.root / KIND / _key())
    (world.root / KIND / MANIFEST).write_text(json.dumps(_manifest()))  # what that import wrote through it
    path = tmp_path / "good.tar.gz"
    path.write_bytes(_genuine_bytes(tmp_path))
    assert world.import_artifact(path) == (KIND, _key(), True)
    target = world.path(KIND, _key())
    assert not target.is_symlink() and target.is_dir() and (target / "model.pt").read_bytes() == FILES["model.pt"]


def test_a_sweep_refuses_an_old_archive_it_cannot_check(world, tmp_path):
    """A sweep imports shipped archives by itself: one without file hashes is refused, in one line, with the
    store left as it was; the same archive goes in through an explicit import, and is then present."""
    from reskill_bench.sweep.driver import import_shipped

    out = tmp_path / "results"
    (out / "artifacts").mkdir(parents=True)
    path = out / "artifacts" / f"{KIND}-{_key()}.tar.gz"
    path.write_bytes(_gz(_tar(_members(manifest=_manifest(old=True)))))
    before = sorted(world.root.rglob("*"))
    with pytest.raises(UserError, match="lists no file hashes") as err:
        import_shipped(out, world, log=lambda line: None)
    assert "\n" not in str(err.value) and str(path) in str(err.value)
    assert sorted(world.root.rglob("*")) == before and not world.exists(KIND, _key())
    assert world.import_artifact(path, note=lambda line: None)[2]  # explicit: imported, with a note
    assert import_shipped(out, world, log=lambda line: None) == []  # present now: left as it is
