"""Datasets: determinism across worker counts, interruption safety, store reuse, windows, bad files."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

import reskill_bench.data.collect as collect_mod
from reskill_bench.cli import main
from reskill_bench.data import Dataset, Episode, load_dataset, split_episodes, windows_from_dataset
from reskill_bench.data.collect import MIN_STEPS, collect_dataset
from reskill_bench.errors import UserError
from reskill_bench.store import MANIFEST, ArtifactStore

TASK = "fetch-place-multigoal"


def _same_episodes(a: Dataset, b: Dataset) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b):
        for name in ("observation", "achieved_goal", "desired_goal", "actions", "rewards", "terminations",
                     "truncations", "success", "phase"):
            np.testing.assert_array_equal(getattr(x, name), getattr(y, name), err_msg=name)
        assert x.attrs == y.attrs


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """24 episodes collected with one worker (the reference the other runs must reproduce)."""
    out = tmp_path_factory.mktemp("ref") / "ref.hdf5"
    collect_dataset(TASK, 24, seed=3, workers=1, out=out, progress=False)
    return out


def test_dataset_contents_and_metadata(reference):
    ds = load_dataset(reference)
    md = ds.metadata
    assert len(ds) == md["episodes"] == 24
    assert md["task"] == TASK and md["seed"] == 3 and md["noise"] == 0.5
    assert set(md["demonstrators"]) == {"push", "pick-and-place"}
    assert md["harness_version"] and 0.0 <= md["success_rate"] <= 1.0
    assert md["attempts"] == 24 + md["episodes_dropped"]
    assert sum(d["episodes"] for d in md["per_demonstrator"].values()) == 24
    for ep in ds:
        assert len(ep) > MIN_STEPS
        assert ep.observation.shape == (len(ep) + 1, 25) and ep.actions.shape == (len(ep), 4)
        assert ep.terminations[-1] != ep.truncations[-1]  # exactly one way to end
        assert not ep.terminations[:-1].any() and not ep.truncations[:-1].any()
        if ep.terminations[-1]:
            assert ep.success[-1]
        else:
            assert len(ep) == md["horizon"]
    # Minari's per-episode layout, readable with plain h5py.
    with h5py.File(reference) as f:
        g = f["episode_0"]
        assert {"observations", "actions", "rewards", "terminations", "truncations", "infos"} <= set(g)
        assert set(g["observations"]) == {"observation", "achieved_goal", "desired_goal"}
        assert g.attrs["total_steps"] == g["actions"].shape[0]


def test_deterministic_across_worker_counts(reference, tmp_path):
    out = tmp_path / "w2.hdf5"
    collect_dataset(TASK, 24, seed=3, workers=2, out=out, progress=False)
    _same_episodes(load_dataset(reference), load_dataset(out))
    assert out.read_bytes() == reference.read_bytes()  # the very same file
    other = tmp_path / "seed4.hdf5"
    collect_dataset(TASK, 24, seed=4, workers=1, out=other, progress=False)
    assert not np.array_equal(load_dataset(other).episodes[0].actions, load_dataset(reference).episodes[0].actions)


def test_default_episodes_run_to_the_horizon_and_hold_the_goal(reference):
    ds = load_dataset(reference)
    assert ds.metadata["episode_end"] == "horizon"
    for ep in ds:
        assert len(ep) == ds.metadata["horizon"] and ep.truncations[-1] and not ep.terminations.any()
    # the demonstrators hold the block at the goal: a success, once reached, mostly lasts to the end
    held = [ep.success[-1] for ep in ds if ep.success.any()]
    assert np.mean(held) >= 0.9


def test_released_recipe_stops_at_success(tmp_path):
    out = tmp_path / "released.hdf5"
    collect_dataset(TASK, 6, seed=0, workers=1, out=out, progress=False, **collect_mod.RELEASED_RECIPE)
    ds = load_dataset(out)
    assert ds.metadata["episode_end"] == "success" and ds.metadata["noise_period"] == 1000.0
    assert any(ep.terminations[-1] and len(ep) < ds.metadata["horizon"] for ep in ds)



def test_released_noise_is_a_near_constant_offset():
    from reskill_bench.tasks.demonstrators import SmoothNoise

    def spread(period):
        n = SmoothNoise(0.5, period=period)
        n.reset(np.random.default_rng(0))
        path = np.array([n() for _ in range(50)])
        return float(np.abs(path - path[0]).max()), float(np.abs(path).max())

    slow_change, slow_size = spread(1000.0)
    fast_change, _ = spread(25.0)
    assert slow_change < 0.1 * max(slow_size, 1e-9) and fast_change > 5 * slow_change


def test_short_episodes_are_dropped(tmp_path, monkeypatch):
    monkeypatch.setattr(collect_mod, "MIN_STEPS", 30)  # most multigoal demonstrations are shorter
    out = tmp_path / "long.hdf5"
    collect_dataset(TASK, 5, seed=0, workers=1, out=out, progress=False, episode_end="success")
    ds = load_dataset(out)
    assert len(ds) == 5 and all(len(e) > 30 for e in ds)
    assert ds.metadata["episodes_dropped"] > 0
    assert ds.metadata["attempts"] == 5 + ds.metadata["episodes_dropped"]


def _default_sigint() -> None:
    # A child inherits an ignored SIGINT (and Python then installs no KeyboardInterrupt handler): earlier
    # tests in the same pytest process can leave it ignored, so give the CLI the disposition a shell gives.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _cli(*args: str, env_extra: dict | None = None) -> subprocess.Popen:
    env = {**os.environ, "PYTHONWARNINGS": "ignore", **(env_extra or {})}
    return subprocess.Popen([sys.executable, "-m", "reskill_bench.cli", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint)


def _wait_for_chunk(partial: Path, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    t0 = time.time()
    while not list(partial.glob("chunk-*.npz")):
        assert proc.poll() is None, proc.communicate()
        assert time.time() - t0 < timeout, "no chunk written in time"
        time.sleep(0.05)


@pytest.fixture(scope="module")
def reference_long(tmp_path_factory) -> Path:
    """96 episodes with two workers: long enough that an interruption after the first chunk lands mid-run."""
    out = tmp_path_factory.mktemp("ref-long") / "ref.hdf5"
    collect_dataset(TASK, 96, seed=3, workers=2, out=out, progress=False)
    return out


@pytest.mark.parametrize("how", ["kill -9", "ctrl-c"])
def test_interrupted_collection_leaves_no_dataset_and_resumes(how, reference_long, tmp_path):
    out = tmp_path / "int.hdf5"
    partial = Path(f"{out}.partial")
    # One worker, 96 episodes: the signal arrives while most chunks are still to do.
    proc = _cli("collect", TASK, "--episodes", "96", "--seed", "3", "--workers", "1", "--out", str(out))
    _wait_for_chunk(partial, proc)
    if how == "kill -9":
        proc.kill()
        proc.wait()
    else:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130, err
        assert "interrupted" in err
    assert not out.exists(), "an interrupted collection must not leave a dataset"
    assert partial.is_dir()
    with pytest.raises(UserError, match="partial"):
        load_dataset(out)
    # Another collection aimed at the same file is refused, the partial one untouched.
    assert main(["collect", TASK, "--episodes", "30", "--seed", "3", "--out", str(out), "--no-progress"]) == 2
    # The same command resumes it and gives exactly the uninterrupted dataset.
    assert main(["collect", TASK, "--episodes", "96", "--seed", "3", "--workers", "2", "--out", str(out),
                 "--no-progress"]) == 0
    assert not partial.exists()
    _same_episodes(load_dataset(reference_long), load_dataset(out))


def test_store_reuse_and_layout(tmp_path, monkeypatch, capsys):
    store = ArtifactStore(tmp_path / "cache")
    path = collect_dataset(TASK, 12, seed=5, workers=1, store=store, progress=False)
    assert path.name == "data.hdf5" and (path.parent / MANIFEST).is_file()
    assert path.parent.parent == store.root / "dataset"
    assert [p.name for p in (store.root / "dataset").iterdir()] == [path.parent.name]  # no .partial left
    manifest = store.manifest("dataset", path.parent.name)
    assert manifest["params"]["episodes"] == 12 and manifest["episodes"] == 12
    mtime = path.stat().st_mtime_ns

    def must_not_run(job):
        raise AssertionError("collected again instead of reusing the stored dataset")

    monkeypatch.setattr(collect_mod, "run_chunk", must_not_run)
    assert collect_dataset(TASK, 12, seed=5, workers=2, store=store, progress=False) == path
    assert path.stat().st_mtime_ns == mtime
    # The CLI prints the stored path (and reuses it too).
    assert main(["collect", TASK, "--episodes", "12", "--seed", "5", "--cache", str(store.root),
                 "--no-progress"]) == 0
    assert capsys.readouterr().out.strip() == str(path)
    # Other parameters are another artifact.
    assert store.key("dataset", {"a": 1}) != store.key("dataset", {"a": 2})
    assert store.key("dataset", {"a": 1, "b": 2.0}) == store.key("dataset", {"b": 2, "a": 1})


def test_store_never_mistakes_a_partial_build(tmp_path):
    store = ArtifactStore(tmp_path)

    def crash(tmp):
        (tmp / "half.bin").write_bytes(b"x")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        store.build("thing", {"k": 1}, crash)
    key = store.key("thing", {"k": 1})
    assert not store.exists("thing", key) and not store.path("thing", key).exists()
    assert list((tmp_path / "thing").iterdir()) == []
    # Debris without a manifest (e.g. a copy interrupted half-way) is not an artifact and is replaced.
    store.path("thing", key).mkdir(parents=True)
    assert not store.exists("thing", key)
    calls = []
    p = store.build("thing", {"k": 1}, lambda tmp: (calls.append(1), (tmp / "x").write_text("ok"))[0] and None)
    assert store.exists("thing", key) and (p / "x").read_text() == "ok"
    store.build("thing", {"k": 1}, lambda tmp: calls.append(2))
    assert calls == [1]
    assert store.list("thing") == [key]


def _episode(T: int, offset: float, succeeded: bool = True) -> Episode:
    obs = np.arange((T + 1) * 25, dtype=np.float64).reshape(T + 1, 25) + offset
    goal = np.full((T + 1, 3), offset)
    success = np.zeros(T, bool)
    success[-1] = succeeded
    return Episode(observation=obs, achieved_goal=goal, desired_goal=goal,
                   actions=np.arange(T * 4, dtype=np.float32).reshape(T, 4) + offset, rewards=np.zeros(T),
                   terminations=success.copy(), truncations=~success & (np.arange(T) == T - 1),
                   success=success, phase=np.zeros(T, np.int8))


def test_windows_shapes_and_episode_split():
    lengths = [12, 20, 15, 30, 9, 25, 18, 14, 22, 40]
    eps = [_episode(T, 1000.0 * i) for i, T in enumerate(lengths)] + [_episode(30, 1e6, succeeded=False)]
    ds = Dataset(path=Path("mem"), metadata={}, episodes=eps)
    train, val = windows_from_dataset(ds, horizon=10, val_fraction=0.2, seed=0)
    assert train.states.shape[1:] == (10, 28) and train.actions.shape[1:] == (10, 4)
    assert train.states.dtype == np.float32
    tr_eps, va_eps = set(train.episodes.tolist()), set(val.episodes.tolist())
    assert not tr_eps & va_eps, "an episode contributed to both splits"
    assert 10 not in tr_eps | va_eps, "failed episodes are left out by default"
    tr_ids, va_ids = split_episodes(10, 0.2, 0)  # the 10 successful episodes, 2 held out
    assert len(va_ids) == 2 and not set(tr_ids) & set(va_ids)
    assert va_eps == {int(i) for i in va_ids if lengths[i] >= 10}  # too-short episodes give no window
    assert tr_eps == {int(i) for i in tr_ids if lengths[i] >= 10}
    expected = sum(max(0, lengths[i] - 10 + 1) for i in tr_eps)
    assert len(train) == expected
    # Window contents: consecutive steps of one episode, state = observation ++ desired_goal.
    w = 3
    e = int(train.episodes[w])
    ep = eps[e]
    start = int(np.where((ep.actions == train.actions[w, 0]).all(axis=1))[0][0])
    np.testing.assert_array_equal(train.actions[w], ep.actions[start:start + 10])
    np.testing.assert_array_equal(train.states[w, :, :25], ep.observation[start:start + 10].astype(np.float32))
    np.testing.assert_array_equal(train.states[w, :, 25:], ep.desired_goal[start:start + 10].astype(np.float32))
    # Seeded split, horizon configurable, failures on request.
    again, _ = windows_from_dataset(ds, horizon=10, val_fraction=0.2, seed=0)
    np.testing.assert_array_equal(again.episodes, train.episodes)
    long, _ = windows_from_dataset(ds, horizon=25, val_fraction=0.0)
    assert long.horizon == 25 and set(long.episodes.tolist()) == {3, 5, 9}
    all_, _ = windows_from_dataset(ds, horizon=10, val_fraction=0.0, successful_only=False)
    assert 10 in set(all_.episodes.tolist())


def test_windows_from_a_collected_file(reference):
    train, val = windows_from_dataset(reference, horizon=10, val_fraction=0.25, seed=1)
    assert train.state_dim == 28 and train.action_dim == 4 and len(train) > 0 and len(val) > 0
    assert not set(train.episodes.tolist()) & set(val.episodes.tolist())


def test_bad_dataset_files_exit_2(reference, tmp_path, capsys):
    missing = tmp_path / "nope.hdf5"
    corrupt = tmp_path / "corrupt.hdf5"
    corrupt.write_bytes(b"this is not HDF5 at all" * 10)
    foreign = tmp_path / "foreign.hdf5"
    with h5py.File(foreign, "w") as f:
        f.create_dataset("x", data=[1, 2, 3])
    for path, msg in ((missing, "not found"), (corrupt, "corrupt dataset"), (foreign, "not a reskill-bench")):
        with pytest.raises(UserError, match=msg):
            load_dataset(path)
    truncated = tmp_path / "truncated.hdf5"  # a real dataset cut short (a torn copy)
    truncated.write_bytes(reference.read_bytes()[: reference.stat().st_size // 2])
    with pytest.raises(UserError, match="corrupt dataset"):
        load_dataset(truncated)
    capsys.readouterr()
    # At the command line: one line on stderr, exit status 2.
    assert main(["collect", TASK, "--episodes", "5", "--out", str(corrupt), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "not a readable dataset" in err
    assert main(["train-skills", str(corrupt)]) == 2
    assert "corrupt dataset" in capsys.readouterr().err
    assert main(["train-skills", str(missing)]) == 2
    assert main(["collect", "fetch-nope", "--episodes", "5", "--no-progress"]) == 2
    assert main(["collect", TASK, "--episodes", "0", "--no-progress"]) == 2
    assert main(["collect", "fetch-slippery-push", "--episodes", "5", "--noise", "3", "--no-progress"]) == 2


def test_interrupted_store_collection_is_not_an_artifact_and_resumes(reference, tmp_path):
    root = tmp_path / "cache"
    store = ArtifactStore(root)
    proc = _cli("collect", TASK, "--episodes", "24", "--seed", "3", "--workers", "1", "--cache", str(root))
    key = store.key("dataset", collect_mod.dataset_params(TASK, 24, 3), collect_mod.RECIPE_VERSION)
    _wait_for_chunk(store.partial_dir("dataset", key), proc)
    proc.kill()
    proc.wait()
    assert not store.exists("dataset", key) and store.list("dataset") == []
    path = collect_dataset(TASK, 24, seed=3, workers=1, store=store, progress=False)
    assert store.exists("dataset", key) and not store.partial_dir("dataset", key).exists()
    _same_episodes(load_dataset(reference), load_dataset(path))
    # The killed build left its temporary directory (never listed as an artifact); dead builds' leftovers
    # are swept up on request.
    (root / "dataset" / f".{key}.tmp-999999999-x").mkdir()
    removed = store.clean_partial("dataset")
    assert len(removed) == 2 and all(".tmp-" in p.name for p in removed)
    assert [p.name for p in (root / "dataset").iterdir()] == [key]


def test_collect_cli_recipe_flags(tmp_path, capsys):
    out = tmp_path / "rel.hdf5"
    assert main(["collect", TASK, "--episodes", "3", "--episode-end", "success", "--noise-period", "1000",
                 "--workers", "1", "--out", str(out), "--no-progress"]) == 0
    md = load_dataset(out).metadata
    assert (md["episode_end"], md["noise_period"]) == ("success", 1000.0)
    capsys.readouterr()
    assert main(["collect", TASK, "--episodes", "3", "--noise-period", "0", "--out", str(tmp_path / "x.hdf5"),
                 "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "noise-period" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "x.hdf5").exists()
