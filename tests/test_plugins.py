"""The example plugin package (tests/plugin_example): pip-installed into this environment, it is listed by
`reskill-bench methods` with its distribution, runs through `reskill-bench run` and a sweep; a method named
as package.module:Class runs from a path the user names, without any entry point."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).parent / "plugin_example"
DIST = "reskill-bench-example-plugin"
CLI = [sys.executable, "-m", "reskill_bench.cli"]
RUN = ["run", "--task", "fetch-slippery-push", "--steps", "300", "--eval-every", "150", "--eval-episodes", "2",
       "--quiet"]


def sh(args, **kw) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1", **kw.pop("env", {})}
    return subprocess.run(args, capture_output=True, text=True, timeout=300, env=env, **kw)


def steps_of(run_dir: Path) -> list[int]:
    with open(run_dir / "metrics.csv") as f:
        return [int(r["env_steps"]) for r in csv.DictReader(f)]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    # Build from a copy so the source tree gets no build/ or egg-info; --no-index: must work offline.
    src = tmp_path_factory.mktemp("plugin") / "plugin_example"
    shutil.copytree(EXAMPLE, src)
    pip = [sys.executable, "-m", "pip"]
    done = sh(pip + ["install", "--no-deps", "--no-build-isolation", "--no-index", "-q", str(src)])
    assert done.returncode == 0, done.stderr
    try:
        yield src
    finally:
        sh(pip + ["uninstall", "-y", "-q", DIST])


def test_listed_with_its_distribution(installed):
    done = sh(CLI + ["methods", "--json"])
    assert done.returncode == 0, done.stderr
    rows = {r["name"]: r for r in json.loads(done.stdout)}
    row = rows["zero-action"]
    assert row["source"] == DIST and row["target"] == "reskill_bench_example_plugin:ZeroAction"
    assert "error" not in row and row["requires"] == []
    assert rows["ppo"]["source"] == "reskill-bench"  # built-ins register through the same group
    text = sh(CLI + ["methods"]).stdout
    assert any(line.startswith("zero-action") and DIST in line for line in text.splitlines())


def test_runs_through_reskill_bench_run(installed, tmp_path):
    out = tmp_path / "run"
    done = sh(CLI + RUN + ["--method", "zero-action", "--set", "gripper=-1", "--out", str(out)])
    assert done.returncode == 0, done.stderr
    assert steps_of(out) == [0, 150, 300]
    config = json.loads((out / "config.json").read_text())
    assert config["method_class"] == "reskill_bench_example_plugin:ZeroAction"
    assert config["method_config"] == {"gripper": -1.0}
    bad = sh(CLI + RUN + ["--method", "zero-action", "--set", "griper=1", "--out", str(tmp_path / "bad")])
    assert bad.returncode == 2 and "did you mean 'gripper'" in bad.stderr


def test_runs_through_a_sweep(installed, tmp_path):
    spec = tmp_path / "plugin.yaml"
    spec.write_text(
        "name: plugin\ntasks: [fetch-slippery-push]\n"
        "methods:\n  zero-action: {}\n  zero-open: {method: zero-action, set: {gripper: 1.0}}\n"
        "seeds: 1\nbudget: {env_steps: 200, eval_every: 100, eval_episodes: 2}\n")
    out = tmp_path / "results"
    done = sh(CLI + ["sweep", str(spec), "--out", str(out), "--parallel", "2", "--quiet"])
    assert done.returncode == 0, done.stderr[-2000:]
    for label in ("zero-action", "zero-open"):
        run = out / "runs" / "fetch-slippery-push" / label / "seed-0"
        assert json.loads((run / "summary.json").read_text())["status"] == "complete"
        assert steps_of(run) == [0, 100, 200]


def test_module_class_path_runs_without_installing(tmp_path):
    # A copy under a name no distribution declares: only the path the user names can load it.
    shutil.copytree(EXAMPLE / "reskill_bench_example_plugin", tmp_path / "lib" / "path_only_plugin")
    out = tmp_path / "run"
    env = {"PYTHONPATH": os.pathsep.join([str(tmp_path / "lib"), os.environ.get("PYTHONPATH", "")])}
    done = sh(CLI + RUN + ["--method", "path_only_plugin:ZeroAction", "--out", str(out)], env=env, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert steps_of(out) == [0, 150, 300]
    missing = sh(CLI + RUN + ["--method", "no_such_pkg.mod:Thing", "--out", str(tmp_path / "x")], cwd=tmp_path)
    assert missing.returncode == 2 and "cannot load method 'no_such_pkg.mod:Thing'" in missing.stderr
    assert len(missing.stderr.strip().splitlines()) == 1
