"""The public API: every name in ``reskill_bench.__all__`` resolves, and the README's example runs."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import reskill_bench

ROOT = Path(__file__).resolve().parents[1]


def test_every_public_name_resolves():
    for name in reskill_bench.__all__:
        assert getattr(reskill_bench, name) is not None, name
    assert "build" in reskill_bench.__all__ and "run_trial" in reskill_bench.__all__


def test_readme_example_runs(tmp_path):
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Python API"):]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    (tmp_path / "results").symlink_to(ROOT / "results")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert (tmp_path / "runs" / "demo" / "summary.json").is_file()
    assert "Estimate(value=" in out.stdout
