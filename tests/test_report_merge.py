"""``reskill-bench report DIR1 DIR2 --out cmp/``: a one-method sweep merged with a committed-style sweep
(every row names its directory), and directories measured differently refused with one line."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from test_report import FAST, SEEDS, TASKS, _write_run, make_sweep

from reskill_bench.cli import main

ARGS = ["--no-plots", "--reps", "50"]
VERSIONS = {"reskill-bench": "0.1.0", "mujoco": "3.3.0", "gymnasium-robotics": "1.4.2", "torch": "2.15.0"}


def _provenance(root: Path, **versions: str) -> None:
    for d in (root / "runs").glob("*/*/seed-*"):
        (d / "provenance.json").write_text(json.dumps({"git_commit": "ab" * 20, "versions": {**VERSIONS, **versions}}))


def make_plugin_sweep(root: Path, labels=("my-method",), eval_episodes: int = 4, curve=FAST) -> Path:
    """A sweep of only the plugin's rows, on the committed sweep's tasks and seeds."""
    root.mkdir(parents=True)
    rows = "".join(f"  {label}: {{}}\n" for label in labels)
    (root / "sweep.yaml").write_text(
        f"name: mine\ntasks: [{', '.join(TASKS)}]\nmethods:\n{rows}seeds: {len(SEEDS)}\n"
        f"budget: {{env_steps: 1000, eval_every: 250, eval_episodes: {eval_episodes}}}\n")
    for task in TASKS:
        for label in labels:
            for seed in SEEDS:
                d = _write_run(root, task, label, seed, curve)
                config = json.loads((d / "config.json").read_text())
                (d / "config.json").write_text(json.dumps({**config, "eval_episodes": eval_episodes}))
    _provenance(root)
    return root


@pytest.fixture(scope="module")
def committed(tmp_path_factory) -> Path:
    root = make_sweep(tmp_path_factory.mktemp("committed") / "synth")
    _provenance(root)
    return root


def _rows(path: Path) -> dict[tuple[str, str], dict[str, str]]:
    with open(path) as f:
        return {(r["task"], r["method"]): r for r in csv.DictReader(f)}


def test_merged_table_lists_each_rows_directory(committed, tmp_path, capsys):
    mine = make_plugin_sweep(tmp_path / "mine")
    out = tmp_path / "cmp"
    assert main(["report", str(committed), str(mine), "--out", str(out), *ARGS]) == 0
    stdout = capsys.readouterr().out
    assert "2 directories merged, 32 trials: 30 complete, 1 failed, 0 damaged, 1 missing" in stdout
    assert f"missing: {committed}/runs/{TASKS[1]}/reskill/seed-2" in stdout
    t = _rows(out / "tables" / "main.csv")
    assert {m for _, m in t} == {"reskill", "reskill-no-residual", "spirl", "my-method"}
    assert t[("all", "my-method")]["source"] == str(mine) and t[("all", "spirl")]["source"] == str(committed)
    mine_row = t[(TASKS[0], "my-method")]
    # the plugin's FAST curve against the committed spirl RAMP: half the steps to 50 % and to 80 %
    assert mine_row["runs"] == "4" and float(mine_row["ratio50"]) == 0.5 and float(mine_row["ratio80"]) == 0.5
    assert float(t[("all", "my-method")]["final_iqm"]) == 1.0 and t[("all", "my-method")]["reference"] == "spirl"
    # the committed rows are the same numbers as in the committed sweep's own report
    alone = tmp_path / "alone"
    assert main(["report", str(committed), "--out", str(alone), *ARGS]) == 0
    own = _rows(alone / "tables" / "main.csv")
    for key, row in own.items():
        assert {k: v for k, v in t[key].items() if k != "source"} == row
    md = (out / "tables" / "summary.md").read_text()
    assert f"| my-method | {mine} | 8 |" in md and f"- `{mine}`: sweep `mine`, 2 task(s), 4 seed(s)" in md
    runs = (out / "tables" / "runs.csv").read_text()
    assert runs.splitlines()[0].startswith("task,method,source,seed,status")


def test_same_label_in_two_directories_is_kept_apart(committed, tmp_path, capsys):
    mine = make_plugin_sweep(tmp_path / "mine", labels=("spirl",), curve=FAST)  # a re-run of spirl, say
    out = tmp_path / "cmp"
    assert main(["report", str(committed), str(mine), "--out", str(out), "--reference", "spirl@synth", *ARGS]) == 0
    t = _rows(out / "tables" / "main.csv")
    assert (TASKS[0], "spirl") not in t
    assert t[(TASKS[0], "spirl@synth")]["source"] == str(committed)
    assert t[(TASKS[0], "spirl@mine")]["source"] == str(mine) and float(t[(TASKS[0], "spirl@mine")]["ratio50"]) == 0.5
    assert t[("all", "spirl@synth")]["runs"] == "7" and t[("all", "spirl@mine")]["runs"] == "8"  # not pooled


def _refused(capsys, *needles: str) -> None:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in err, err


def test_mismatched_evaluation_protocol_is_refused(committed, tmp_path, capsys):
    mine = make_plugin_sweep(tmp_path / "mine", eval_episodes=10)
    out = tmp_path / "cmp"
    assert main(["report", str(committed), str(mine), "--out", str(out), *ARGS]) == 2
    _refused(capsys, f"{mine} and {committed} were measured differently", "budget.eval_episodes 10 vs 4")
    assert not out.exists()


def test_mismatched_simulator_or_task_definition_is_refused(tmp_path, capsys):
    committed = make_sweep(tmp_path / "synth")  # its own copy: this test edits the runs
    _provenance(committed)
    mine = make_plugin_sweep(tmp_path / "mine")
    _provenance(mine, mujoco="3.4.0")
    out = tmp_path / "cmp"
    assert main(["report", str(committed), str(mine), "--out", str(out), *ARGS]) == 2
    _refused(capsys, f"{TASKS[0]}: the runs were measured differently: mujoco version differs",
             f"'3.3.0' in {committed}", f"'3.4.0' in {mine}")
    _provenance(mine)
    # a task definition hash recorded by both sides must agree (one side recording none is not compared)
    for d in (committed / "runs" / TASKS[1]).glob("*/seed-*"):
        if (d / "config.json").is_file():
            c = json.loads((d / "config.json").read_text())
            (d / "config.json").write_text(json.dumps({**c, "task_spec_hash": "aaaa"}))
    assert main(["report", str(committed), str(mine), "--out", str(out), *ARGS]) == 0
    capsys.readouterr()
    for d in (mine / "runs" / TASKS[1]).glob("*/seed-*"):
        c = json.loads((d / "config.json").read_text())
        (d / "config.json").write_text(json.dumps({**c, "task_spec_hash": "bbbb"}))
    out2 = tmp_path / "cmp2"
    assert main(["report", str(committed), str(mine), "--out", str(out2), *ARGS]) == 2
    _refused(capsys, f"{TASKS[1]}: the runs were measured differently: task_spec_hash differs")
    assert not out2.exists()


def test_merging_needs_distinct_directories_and_an_out(committed, tmp_path, capsys):
    assert main(["report", str(committed), str(committed), "--out", str(tmp_path / "o"), *ARGS]) == 2
    _refused(capsys, "given twice")
    assert main(["report", str(committed), str(tmp_path)]) == 2
    _refused(capsys, "--out is required")


COMMITTED = Path(__file__).resolve().parents[1] / "results" / "ladder" / "ladder-meaningful"


@pytest.mark.skipif(not (COMMITTED / "sweep.yaml").is_file(), reason="committed sweep not in this checkout")
def test_one_method_sweep_against_a_committed_sweep(tmp_path, capsys):
    """The plugin author's path: a sweep of one new row on the committed sweep's tasks, seeds and budget,
    reported together with the committed runs (read only)."""
    import yaml

    spec = yaml.safe_load((COMMITTED / "sweep.yaml").read_text())
    spec.update(name="mine", methods={"my-method": {}})
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "sweep.yaml").write_text(yaml.safe_dump(spec))
    budget = spec["budget"]
    versions = next((json.loads(p.read_text()).get("versions", {})
                     for p in sorted(COMMITTED.glob("runs/*/*/seed-*/provenance.json"))), {})
    steps = list(range(0, budget["env_steps"] + 1, budget["eval_every"]))
    for task in spec["tasks"]:
        for seed in range(spec["seeds"]):
            d = _write_run(mine, task, "my-method", seed, (steps, [0.0] * (len(steps) - 1) + [0.5]))
            config = json.loads((d / "config.json").read_text())
            (d / "config.json").write_text(json.dumps({**config, **{k: budget[k] for k in
                                                                    ("env_steps", "eval_every", "eval_episodes")}}))
            (d / "provenance.json").write_text(json.dumps({"versions": versions}))
    before = {p: p.stat().st_mtime_ns for p in COMMITTED.rglob("*")}
    out = tmp_path / "cmp"
    assert main(["report", str(COMMITTED), str(mine), "--out", str(out), *ARGS]) == 0
    capsys.readouterr()
    t = _rows(out / "tables" / "main.csv")
    assert t[("all", "my-method")]["source"] == str(mine) and t[("all", "my-method")]["runs"] == str(spec["seeds"])
    assert {r["source"] for r in t.values()} == {str(COMMITTED), str(mine)}
    assert {m for _, m in t} == set(spec["methods"]) | set(yaml.safe_load((COMMITTED / "sweep.yaml").read_text())
                                                           ["methods"])
    assert {p: p.stat().st_mtime_ns for p in COMMITTED.rglob("*")} == before  # the committed runs only read
