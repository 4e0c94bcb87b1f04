"""An interrupted skill-model training run continues from its last finished epoch, to the very same model."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from reskill_bench.data.windows import Windows
from reskill_bench.errors import UserError
from reskill_bench.reskill import train as train_module
from reskill_bench.reskill.skill_config import PAPER
from reskill_bench.reskill.train import train_skill_model

CONFIG = dataclasses.replace(PAPER, epochs=3, batch_size=32, lr=1e-3, flow_lr=1e-3)


def _windows(episodes: int, seed: int) -> Windows:
    """Smooth random action windows over drifting states: enough for the losses to move."""
    rng = np.random.default_rng(seed)
    n = episodes * 8
    t = np.linspace(0, 1, CONFIG.horizon, dtype=np.float32)
    actions = np.tanh(rng.normal(size=(n, 1, 4)).astype(np.float32) + t[None, :, None])
    states = rng.normal(size=(n, 1, 10)).astype(np.float32) + t[None, :, None]
    return Windows(states, actions, np.repeat(np.arange(episodes), 8))


@pytest.fixture(scope="module")
def data() -> tuple[Windows, Windows]:
    torch.set_num_threads(1)
    return _windows(12, 0), _windows(3, 1)


class _Interrupted(Exception):
    pass


def _stop_after(epochs: int):
    def on_epoch(row):
        if row["epoch"] == epochs:
            raise _Interrupted
    return on_epoch


def test_a_resumed_run_trains_the_model_an_uninterrupted_run_trains(data, tmp_path):
    train, val = data
    straight, straight_rows = train_skill_model(train, val, CONFIG, progress=False)
    resume = tmp_path / "resume.pt"
    with pytest.raises(_Interrupted):
        train_skill_model(train, val, CONFIG, progress=False, resume_file=resume, on_epoch=_stop_after(2))
    assert resume.is_file()
    replayed = []
    resumed, rows = train_skill_model(train, val, CONFIG, progress=False, resume_file=resume,
                                      on_epoch=replayed.append)
    # The restored rows are handed on first, so a caller's metrics.csv is whole again.
    assert [r["epoch"] for r in replayed] == [1, 2, 3] == [r["epoch"] for r in rows]
    for a, b in zip(rows, straight_rows):
        assert {k: v for k, v in a.items() if k != "wall_s"} == {k: v for k, v in b.items() if k != "wall_s"}
    assert rows[2]["wall_s"] >= rows[1]["wall_s"]  # the clock carries on from the restored rows
    want, got = straight.state_dict(), resumed.state_dict()
    assert want.keys() == got.keys()
    assert all(torch.equal(want[k], got[k]) for k in want)


def test_a_finished_resume_file_trains_nothing_more(data, tmp_path):
    train, val = data
    resume = tmp_path / "resume.pt"
    _, rows = train_skill_model(train, val, CONFIG, progress=False, resume_file=resume)
    before = resume.read_bytes()
    _, again = train_skill_model(train, val, CONFIG, progress=False, resume_file=resume)
    assert again == rows and resume.read_bytes() == before


def test_a_foreign_corrupt_or_mismatched_resume_file_is_one_clear_error(data, tmp_path):
    train, val = data
    resume = tmp_path / "resume.pt"
    resume.write_bytes(b"not a checkpoint")
    with pytest.raises(UserError, match="not a readable skill-training resume file.*remove it"):
        train_skill_model(train, val, CONFIG, progress=False, resume_file=resume)
    assert resume.read_bytes() == b"not a checkpoint"  # nothing it holds is overwritten
    with pytest.raises(_Interrupted):
        train_skill_model(train, val, CONFIG, progress=False, resume_file=resume.with_name("ok.pt"),
                          on_epoch=_stop_after(1))
    other = dataclasses.replace(CONFIG, beta=CONFIG.beta * 10)
    with pytest.raises(UserError, match="another skill config"):
        train_skill_model(train, val, other, progress=False, resume_file=resume.with_name("ok.pt"))


def test_an_interrupted_store_build_resumes_and_then_clears_its_state(tmp_path, monkeypatch):
    from reskill_bench.data import collect_dataset
    from reskill_bench.reskill.build import KIND, RESUME_FILE, build_skill_model
    from reskill_bench.store import ArtifactStore

    store = ArtifactStore(tmp_path / "cache")
    data = collect_dataset("fetch-place-multigoal", 4, seed=0, store=store, progress=False)
    config = dataclasses.replace(CONFIG, epochs=2)
    evaluate, calls = train_module.evaluate, []

    def evaluate_then_die(model, windows):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt  # Ctrl-C in the second epoch's validation
        return evaluate(model, windows)

    monkeypatch.setattr(train_module, "evaluate", evaluate_then_die)
    with pytest.raises(KeyboardInterrupt):
        build_skill_model(data, config, store=store, progress=False)
    assert store.list(KIND) == []
    [partial] = [p for p in (tmp_path / "cache" / KIND).iterdir() if p.name.endswith(".partial")]
    assert (partial / RESUME_FILE).is_file()
    monkeypatch.setattr(train_module, "evaluate", evaluate)
    path, trained = build_skill_model(data, config, store=store, progress=False)
    assert trained and not partial.exists()
    assert [line.split(",")[0] for line in (path / "metrics.csv").read_text().splitlines()[1:]] == ["1", "2"]
