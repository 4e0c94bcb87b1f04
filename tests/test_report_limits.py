"""The report at the edges of its input: JSON nested past any parser, env steps that are infinite or far past
the budget, and results directories with no runs at all."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_report import TASKS, make_sweep

from reskill_bench.analysis.curves import load_runs, overshoot_allowance
from reskill_bench.cli import main
from reskill_bench.io import MAX_JSON_DEPTH, loads_json

FAST_ARGS = ["--no-plots", "--reps", "20"]
REL = f"runs/{TASKS[0]}/spirl/seed-1"
NESTED = "[" * 200_000


@pytest.fixture
def sweep(tmp_path) -> Path:
    return make_sweep(tmp_path / "synth")


def _status(sweep: Path) -> tuple[str, str]:
    run = next(r for r in load_runs(sweep)[1] if r.path.as_posix() == REL)
    return run.status, run.reason


def _report(sweep: Path, out: Path, *extra: str) -> int:
    return main(["report", str(sweep), "--out", str(out), *FAST_ARGS, *extra])


def _rewrite_steps(run: Path, steps: list[float], config: dict | None = None) -> None:
    """``run``'s metrics.csv evaluated at ``steps`` (success 1.0 throughout), and a summary agreeing."""
    lines = ["env_steps,wall_s,success_rate"] + [f"{s},{i},1.0" for i, s in enumerate(steps)]
    (run / "metrics.csv").write_text("\n".join(lines) + "\n")
    (run / "summary.json").write_text(json.dumps({"status": "complete", "final_success_rate": 1.0,
                                                  "env_steps": steps[-1], "evaluations": len(steps)}))
    if config:
        cfg = json.loads((run / "config.json").read_text())
        (run / "config.json").write_text(json.dumps({**cfg, **config}))


# ---------------------------------------------------------------------------------------------------
# nested JSON
# ---------------------------------------------------------------------------------------------------
def test_json_depth_limit():
    assert loads_json("[" * MAX_JSON_DEPTH + "]" * MAX_JSON_DEPTH) is not None
    for text in ("[" * (MAX_JSON_DEPTH + 1) + "]" * (MAX_JSON_DEPTH + 1), NESTED, '{"a": ' * 300_000):
        with pytest.raises(ValueError, match="nested deeper than"):
            loads_json(text)


@pytest.mark.parametrize("name", ["config.json", "summary.json"])
def test_deeply_nested_run_file_is_damaged_not_a_traceback(sweep, tmp_path, capsys, name):
    (sweep / REL / name).write_text(NESTED)
    assert _report(sweep, tmp_path / "out") == 0
    cap = capsys.readouterr()
    assert f"damaged: {REL}: {name}: not valid JSON (nested deeper than {MAX_JSON_DEPTH} levels)" in cap.out
    assert "Traceback" not in cap.err and "1 of 24 runs damaged" in cap.err
    assert _report(sweep, tmp_path / "strict", "--strict") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{name}: not valid JSON" in err[0] and "--strict" in err[0], err
    assert not (tmp_path / "strict").exists()


def test_deeply_nested_sweep_yaml_is_one_line(sweep, tmp_path, capsys):
    (sweep / "sweep.yaml").write_text("tasks: " + NESTED)
    assert _report(sweep, tmp_path / "out") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nested too deeply" in err[0], err


def test_nested_run_config_does_not_break_a_rerun(tmp_path, capsys):
    """The runner and the sweep read the same files: a nested config.json is one line there too."""
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.json").write_text(NESTED)
    assert main(["run", "--method", "ppo", "--task", "fetch-slippery-push", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "config.json is unreadable" in err[0], err


# ---------------------------------------------------------------------------------------------------
# steps that cannot be a run of the budget
# ---------------------------------------------------------------------------------------------------
def test_infinite_env_steps_are_damaged(sweep):
    _rewrite_steps(sweep / REL, [0, 250, 500, 750, float("inf")])
    assert _status(sweep) == ("damaged", "metrics.csv: malformed metrics file: env_steps must be present, "
                                         "finite and >= 0 on every row")
    _rewrite_steps(sweep / REL, [0, 250, 500, 750, 1000])
    summary = json.loads((sweep / REL / "summary.json").read_text())
    (sweep / REL / "summary.json").write_text(json.dumps({**summary, "env_steps": float("inf")}))
    assert _status(sweep) == ("damaged", "metrics.csv: last evaluation at 1000 env steps, summary.json says inf")


def test_a_run_far_past_its_budget_is_damaged(sweep, tmp_path, capsys):
    """10,000 rows up to 999,900 env steps in a 1,000-step spec: files that agree, but not a run of it."""
    _rewrite_steps(sweep / REL, [100.0 * i for i in range(10_000)])
    status, reason = _status(sweep)
    assert status == "damaged" and reason == (
        "metrics.csv: last evaluation at 999900 env steps, past the budget of 1000 by more than one rollout or "
        "evaluation interval (250): not a run of this budget")
    assert _report(sweep, tmp_path / "out") == 0
    assert f"damaged: {REL}: {reason}" in capsys.readouterr().out


def test_one_rollout_past_the_budget_is_complete(sweep):
    """PPO trains in whole rollouts: up to one rollout (n_steps x n_envs) or one evaluation interval past
    the budget, whichever is larger, is a complete run of it; a step more is not."""
    assert overshoot_allowance({}, 250) == 250
    assert overshoot_allowance({"method_config": {"n_steps": 2048}}, 250) == 2048
    assert overshoot_allowance({"method_config": {"n_steps": 512, "n_envs": 8}}, 250) == 4096
    assert overshoot_allowance({"method_config": {"n_steps": True, "n_envs": -1}}, 250) == 250
    ppo = {"method_config": {"n_steps": 2048}}
    _rewrite_steps(sweep / REL, [0, 2048, 3048], ppo)
    assert _status(sweep) == ("complete", "")
    _rewrite_steps(sweep / REL, [0, 2048, 3049], ppo)
    assert _status(sweep)[0] == "damaged"
    _rewrite_steps(sweep / REL, [0, 600, 1250])  # no rollout recorded: one evaluation interval
    assert _status(sweep) == ("complete", "")


# ---------------------------------------------------------------------------------------------------
# nothing to report
# ---------------------------------------------------------------------------------------------------
def _spec_only(root: Path, sweep: Path) -> Path:
    root.mkdir()
    (root / "sweep.yaml").write_text((sweep / "sweep.yaml").read_text())
    return root


@pytest.mark.parametrize("layout, message", [
    ("none", "nothing to report: no runs/ directory"),
    ("empty", "nothing to report: none of its 24 trials has a run directory in runs/"),
    ("others", "nothing to report: none of its 24 trials has a run directory in runs/"),
])
def test_a_results_directory_without_runs_is_one_line_and_writes_nothing(sweep, tmp_path, capsys, layout,
                                                                         message):
    empty = _spec_only(tmp_path / "empty", sweep)
    if layout != "none":
        (empty / "runs").mkdir()
    if layout == "others":  # another spec's trial only
        (empty / "runs" / "some-task" / "x" / "seed-0").mkdir(parents=True)
    assert main(["report", str(empty), *FAST_ARGS]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{empty}: {message}" in err[0], err
    assert not (empty / "tables").exists() and not (empty / "plots").exists()


def test_merging_a_directory_without_runs_is_refused(sweep, tmp_path, capsys):
    empty = _spec_only(tmp_path / "empty", sweep)
    out = tmp_path / "cmp"
    assert main(["report", str(sweep), str(empty), "--out", str(out), *FAST_ARGS]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nothing to report: no runs/ directory" in err[0], err
    assert not out.exists()
