"""The ladder's file is a pure function of the committed runs: `python experiments/ladder.py` gives it back."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _ladder_module():
    spec = importlib.util.spec_from_file_location("ladder_experiment", ROOT / "experiments" / "ladder.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_ladder_file_regenerates_byte_for_byte(tmp_path: Path, capsys):
    """On a clean checkout (a working tree with unfinished runs lists their progress, which is not committed)."""
    out = tmp_path / "ladder.json"
    assert _ladder_module().main(["--out", str(out)]) == 0
    assert out.read_bytes() == (ROOT / "results" / "ladder" / "ladder.json").read_bytes()
    printed = capsys.readouterr().out
    assert "rung 5 " in printed and "reach_task" in printed  # rung 5's second figure has a verdict of its own


def test_bad_rung_list_is_refused_with_status_2(capsys):
    assert _ladder_module().main(["--run", "two"]) == 2
    assert "--run 'two'" in capsys.readouterr().err
    assert _ladder_module().main(["--run", "99"]) == 2
