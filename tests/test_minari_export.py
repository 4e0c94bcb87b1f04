"""Minari export: the directory and metadata.json Minari 0.5.3's reader needs (checked without Minari), the
refusals, the CLI verb, and, when Minari is installed, ``minari.load_dataset`` on the export."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec

from reskill_bench.cli import main
from reskill_bench.data import Episode, load_dataset
from reskill_bench.data.collect import collect_dataset
from reskill_bench.data.dataset import write_dataset
from reskill_bench.data.minari_export import MINARI_VERSION, export_to_minari, parse_dataset_id
from reskill_bench.errors import UserError
from reskill_bench.tasks import get_task

TASK = "fetch-place-multigoal"
DATASET_ID = "reskill/fetch-place-multigoal/expert-v0"


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    """6 real demonstration episodes (about a second to collect)."""
    out = tmp_path_factory.mktemp("src") / "demos.hdf5"
    collect_dataset(TASK, 6, seed=5, workers=1, out=out, progress=False)
    return out


@pytest.fixture(scope="module")
def exported(source, tmp_path_factory) -> tuple[Path, Path, str]:
    root = tmp_path_factory.mktemp("minari")
    before = _sha(source)
    target = export_to_minari(source, DATASET_ID, root=root)
    assert _sha(source) == before  # the source is never modified
    return root, target, before


def _space_from(desc: dict) -> spaces.Space:
    """Rebuild a space from its description by Minari's rules (Box: dtype, shape, low, high; Dict: subspaces)."""
    if desc["type"] == "Dict":
        return spaces.Dict({k: _space_from(v) for k, v in desc["subspaces"].items()})
    assert desc["type"] == "Box"
    return spaces.Box(np.array(desc["low"], dtype=desc["dtype"]), np.array(desc["high"], dtype=desc["dtype"]),
                      shape=tuple(desc["shape"]), dtype=desc["dtype"])


def test_directory_layout(exported):
    root, target, sha = exported
    assert target == root / DATASET_ID
    # load_dataset(ID) reads <root>/<ID>/data/{metadata.json, main_data.hdf5}; nothing else is left behind
    assert sorted(p.name for p in (target / "data").iterdir()) == ["main_data.hdf5", "metadata.json"]
    assert sorted(p.name for p in target.iterdir()) == ["data"]
    for ns in ("reskill", "reskill/fetch-place-multigoal"):  # Minari's namespace markers
        assert json.loads((root / ns / "namespace_metadata.json").read_text()) == {}
    assert not [p for p in root.rglob(".*")], "a staging directory was left behind"
    assert _sha(target / "data" / "main_data.hdf5") == sha  # copied unchanged


def test_metadata_json_has_what_minari_reads(exported, source):
    _, target, _ = exported
    md = json.loads((target / "data" / "metadata.json").read_text())
    ds = load_dataset(source)
    assert md["dataset_id"] == DATASET_ID and md["data_format"] == "hdf5"
    assert md["minari_version"] == MINARI_VERSION == "0.5.3"
    assert isinstance(md["total_episodes"], int) and md["total_episodes"] == len(ds) == 6
    assert isinstance(md["total_steps"], int) and md["total_steps"] == ds.total_steps
    assert isinstance(md["dataset_size"], float)  # `minari list local` prints it
    assert md["reskill_bench"] == ds.metadata
    # the spaces: JSON strings of Minari's space descriptions, equal to the task's spaces once rebuilt
    env = get_task(TASK).make()
    assert isinstance(md["observation_space"], str) and isinstance(md["action_space"], str)
    assert _space_from(json.loads(md["observation_space"])) == env.observation_space
    assert _space_from(json.loads(md["action_space"])) == env.action_space
    spec = EnvSpec.from_json(md["env_spec"])  # what MinariDataset does with it
    assert spec.id == get_task(TASK).gym_id and spec.max_episode_steps == get_task(TASK).horizon
    env.close()


def test_episode_groups_match_the_spaces(exported, source):
    _, target, _ = exported
    md = json.loads((target / "data" / "metadata.json").read_text())
    obs = json.loads(md["observation_space"])["subspaces"]
    act = json.loads(md["action_space"])
    ds = load_dataset(source)
    with h5py.File(target / "data" / "main_data.hdf5", "r") as f:
        assert sorted(k for k in f if k.startswith("episode_")) == sorted(f"episode_{i}" for i in range(len(ds)))
        for i, ep in enumerate(ds):
            g = f[f"episode_{i}"]
            T = len(ep)
            assert int(g.attrs["id"]) == i and int(g.attrs["total_steps"]) == T
            assert int(g.attrs["seed"]) == ep.attrs["seed"]
            assert set(g["observations"]) == set(obs)
            for k, d in obs.items():
                assert g["observations"][k].shape == (T + 1, *d["shape"])
            assert g["actions"].shape == (T, *act["shape"]) and g["actions"].dtype == act["dtype"]
            for k in ("rewards", "terminations", "truncations"):
                assert g[k].shape == (T,)
            assert isinstance(g["infos"], h5py.Group)


def test_dataset_ids_follow_minaris_rules():
    assert parse_dataset_id(DATASET_ID) == ("reskill/fetch-place-multigoal", "expert", 0)
    assert parse_dataset_id("fpm-human-v3") == (None, "fpm-human", 3)
    for bad in ("reskill/fpm", "fpm", "x/fpm-v0", "ns//fpm-v0", "/ns/fpm-v0", "ns/fpm-v0/", "ns/../fpm-v0",
                "ns/f.pm-v0", "ns/fpm-v-1", ""):
        with pytest.raises(UserError, match="bad Minari dataset id"):
            parse_dataset_id(bad)


def test_refusals(exported, source, tmp_path):
    root, target, _ = exported
    stamp = (target / "data" / "metadata.json").stat().st_mtime_ns
    with pytest.raises(UserError, match="already exists"):
        export_to_minari(source, DATASET_ID, root=root)
    assert (target / "data" / "metadata.json").stat().st_mtime_ns == stamp
    with pytest.raises(UserError, match="is itself a Minari dataset"):
        export_to_minari(source, DATASET_ID + "/sub-v0", root=root)
    with pytest.raises(UserError, match="not found"):
        export_to_minari(tmp_path / "missing.hdf5", "ns/x-v0", root=tmp_path / "r")
    with pytest.raises(UserError, match="not a directory"):
        export_to_minari(source, "ns/x-v0", root=source)
    with pytest.raises(UserError, match="not a writable directory"):
        export_to_minari(source, "ns/x-v0", root=source / "under-a-file")
    cut = tmp_path / "cut.hdf5"
    cut.write_bytes(source.read_bytes()[:4096])
    with pytest.raises(UserError, match="corrupt"):
        export_to_minari(cut, "ns/x-v0", root=tmp_path / "r")
    # arrays that do not fit the task's spaces (another version of the task) are refused, not exported
    T = 12
    ep = Episode(observation=np.zeros((T + 1, 7)), achieved_goal=np.zeros((T + 1, 3)),
                 desired_goal=np.zeros((T + 1, 3)), actions=np.zeros((T, 4), np.float32), rewards=np.zeros(T),
                 terminations=np.zeros(T, bool), truncations=np.arange(T) == T - 1, success=np.zeros(T, bool),
                 phase=np.zeros(T, np.int8), attrs={"seed": 1})
    odd = write_dataset(tmp_path / "odd.hdf5", [ep], {"task": TASK, "episodes": 1})
    with pytest.raises(UserError, match="observations/observation"):
        export_to_minari(odd, "ns/x-v0", root=tmp_path / "r")
    assert not (tmp_path / "r" / "ns" / "x-v0").exists()
    assert not [p for p in (tmp_path / "r").rglob(".*")]


def test_cli(source, tmp_path, capsys):
    assert main(["export-minari", str(source), "--id", "ns/cli-v1", "--root", str(tmp_path)]) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "ns" / "cli-v1")
    assert main(["export-minari", str(source), "--id", "ns/cli-v1", "--root", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "already exists" in err
    assert main(["export-minari", str(source), "--id", "cli", "--root", str(tmp_path)]) == 2
    assert "bad Minari dataset id" in capsys.readouterr().err
    assert main(["export-minari", str(tmp_path / "none.hdf5"), "--id", "ns/none-v0", "--root", str(tmp_path)]) == 2
    assert "dataset not found" in capsys.readouterr().err


def test_minari_loads_the_export(exported, source, monkeypatch):
    """Minari's own reader (installed with ``pip install 'reskill-bench[minari]'``; skipped otherwise)."""
    minari = pytest.importorskip("minari")
    root, _, _ = exported
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    mds = minari.load_dataset(DATASET_ID)
    ds = load_dataset(source)
    assert mds.id == DATASET_ID and len(mds) == len(ds) and mds.total_steps == ds.total_steps
    env = get_task(TASK).make()
    assert mds.observation_space == env.observation_space and mds.action_space == env.action_space
    for ep, ref in zip(mds.iterate_episodes(), ds):
        for k in ("observation", "achieved_goal", "desired_goal"):
            np.testing.assert_array_equal(ep.observations[k], getattr(ref, k))
        for k in ("actions", "rewards", "terminations", "truncations"):
            np.testing.assert_array_equal(getattr(ep, k), getattr(ref, k))
        np.testing.assert_array_equal(ep.infos["success"], ref.success)
        np.testing.assert_array_equal(ep.infos["phase"], ref.phase)
    seed = next(iter(mds.storage.get_episode_metadata([0])))["seed"]
    recovered = mds.recover_environment()  # rebuilt from env_spec; reset with the episode's seed replays its start
    obs, _ = recovered.reset(seed=seed)
    for k, v in obs.items():
        np.testing.assert_allclose(v, getattr(ds.episodes[0], k)[0])
    recovered.close()
    env.close()
