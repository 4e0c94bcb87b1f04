"""Shipping artifacts with results: export to a .tar.gz, import with the key checked, a sweep's auto-import."""

from __future__ import annotations

import hashlib
import io
import json
import tarfile

import pytest

from reskill_bench.cli import main
from reskill_bench.errors import UserError
from reskill_bench.store import MANIFEST, ArtifactStore
from reskill_bench.sweep.driver import import_shipped

PARAMS = {"task": "fetch-push-control", "episodes": 3}


def _built(root):
    store = ArtifactStore(root)

    def builder(tmp):
        (tmp / "model.pt").write_bytes(b"\x00weights\x01" * 100)
        (tmp / "tb").mkdir()
        (tmp / "tb" / "events").write_text("training log")
        return {"final": {"loss": 0.5}}

    path = store.build("skill-model", PARAMS, builder, version=2)
    return store, path.name


def test_round_trip_is_exact_and_reproducible(tmp_path):
    store, key = _built(tmp_path / "a")
    first = store.export_artifact("skill-model", key, tmp_path / "one.tar.gz")
    store.export_artifact("skill-model", key, tmp_path / "two.tar.gz")
    assert first.read_bytes() == (tmp_path / "two.tar.gz").read_bytes()  # same artifact, same bytes
    fresh = ArtifactStore(tmp_path / "b")
    assert fresh.import_artifact(first) == ("skill-model", key, True)
    got = fresh.path("skill-model", key)
    assert (got / "model.pt").read_bytes() == (store.path("skill-model", key) / "model.pt").read_bytes()
    size = len((got / "model.pt").read_bytes())
    files = {"model.pt": {"size": size, "sha256": hashlib.sha256((got / "model.pt").read_bytes()).hexdigest()}}
    # the store's manifest, plus each file's size and hash and the total, which the archive records
    assert fresh.manifest("skill-model", key) == {**store.manifest("skill-model", key), "files": files,
                                                  "unpacked_size": size}
    assert not (got / "tb").exists()  # build logs stay behind
    assert fresh.import_artifact(first) == ("skill-model", key, False)


def test_export_never_overwrites(tmp_path):
    store, key = _built(tmp_path / "a")
    out = tmp_path / "x.tar.gz"
    out.write_text("keep me")
    with pytest.raises(UserError, match="not overwriting"):
        store.export_artifact("skill-model", key, out)
    assert out.read_text() == "keep me"


def _tampered(src, dst, change):
    """A copy of archive ``src`` whose manifest is edited by ``change``."""
    with tarfile.open(src, "r:gz") as tin, tarfile.open(dst, "w:gz") as tout:
        for m in tin.getmembers():
            data = tin.extractfile(m).read()
            if m.name.endswith(MANIFEST):
                manifest = json.loads(data)
                change(manifest)
                data = json.dumps(manifest).encode()
                m.size = len(data)
            tout.addfile(m, io.BytesIO(data))
    return dst


def test_an_archive_whose_contents_do_not_match_its_key_is_refused(tmp_path):
    store, key = _built(tmp_path / "a")
    good = store.export_artifact("skill-model", key, tmp_path / "good.tar.gz")
    bad = _tampered(good, tmp_path / "bad.tar.gz", lambda m: m["params"].update(episodes=4))
    fresh = ArtifactStore(tmp_path / "b")
    with pytest.raises(UserError, match="does not match its key"):
        fresh.import_artifact(bad)
    assert fresh.list("skill-model") == []
    assert not (tmp_path / "b" / "skill-model").exists()  # no debris, not even an empty <kind>/


def test_bad_archives_are_one_line_errors(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("RESKILL_BENCH_CACHE", str(tmp_path / "cache"))
    junk = tmp_path / "junk.tar.gz"
    junk.write_bytes(b"not a tarball")
    assert main(["artifacts", "import", str(junk)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot import artifact archive" in err[0] and "not a .tar.gz" in err[0]
    flat = tmp_path / "flat.tar.gz"
    with tarfile.open(flat, "w:gz") as tar:
        tar.addfile(tarfile.TarInfo("loose-file"), io.BytesIO(b""))
    assert main(["artifacts", "import", str(flat)]) == 2
    assert "not an artifact archive" in capsys.readouterr().err


def test_a_sweep_imports_the_archives_shipped_beside_its_results(tmp_path):
    store, key = _built(tmp_path / "a")
    out = tmp_path / "results" / "sweep"
    (out / "artifacts").mkdir(parents=True)
    store.export_artifact("skill-model", key, out / "artifacts" / "skills.tar.gz")
    fresh = ArtifactStore(tmp_path / "b")
    logged = []
    assert import_shipped(out, fresh, logged.append) == [("skill-model", key)]
    assert fresh.exists("skill-model", key) and "imported skill-model" in logged[0]
    assert import_shipped(out, fresh, logged.append) == []  # already there: nothing to do
