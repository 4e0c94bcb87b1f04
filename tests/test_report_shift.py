"""The report's dose-response table and plot (analysis.shift): severity axes found from variant names, the
residual claim's verdict per level on synthetic runs whose finals are known, levels.json joined in, a damaged
levels.json refused in one line with nothing written, and no shift files for a sweep without an axis."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest
from test_report import _write_run, make_sweep

from reskill_bench.analysis.shift import (Axis, LevelInfo, canonical, dose_response, merged_levels, read_levels,
                                          severity_axes)
from reskill_bench.cli import main
from reskill_bench.errors import UserError

BASE = "fetch-slippery-push"
LEVEL = [f"{BASE}@sliding_friction={v!r}" for v in (1.0, 0.25, 0.1)]
OTHER = "fetch-table-cleanup"
SEEDS = [0, 1, 2, 3]
#: final success per (level, row) and seed: a tie at 1.0, a mixed level at 0.25, ReSkill far ahead at 0.1
FINALS = {
    (LEVEL[0], "reskill"): [1.0, 1.0, 1.0, 1.0], (LEVEL[0], "reskill-no-residual"): [1.0, 1.0, 1.0, 1.0],
    (LEVEL[1], "reskill"): [0.25, 0.5, 0.75, 0.5], (LEVEL[1], "reskill-no-residual"): [0.5, 0.25, 0.5, 0.75],
    (LEVEL[2], "reskill"): [1.0, 1.0, 0.75, 1.0], (LEVEL[2], "reskill-no-residual"): [0.0, 0.0, 0.25, 0.0],
}
ARGS = ["--reps", "50"]


def _curve(final: float):
    return [0, 250, 500, 750, 1000], [0.0, final / 2, final, final, final]


def make_shift_sweep(root: Path, methods=("reskill", "reskill-no-residual", "spirl")) -> Path:
    """Three levels of Slippery Push's friction and an unrelated task, each row x 4 seeds (spirl at 0.5)."""
    root.mkdir(parents=True, exist_ok=True)
    tasks = [*LEVEL, OTHER]
    (root / "sweep.yaml").write_text(
        "name: shift\ntasks: [" + ", ".join(tasks) + "]\nmethods:\n" + "".join(f"  {m}: {{}}\n" for m in methods)
        + "seeds: 4\nbudget: {env_steps: 1000, eval_every: 250, eval_episodes: 4}\n")
    for task in tasks:
        for m in methods:
            for seed in SEEDS:
                _write_run(root, task, m, seed, _curve(FINALS.get((task, m), [0.5] * 4)[seed]))
    return root


LEVELS_JSON = {
    "format": "reskill-bench/shift-levels", "version": 1, "episodes": 100, "seed": 0,
    "levels": {
        LEVEL[2]: {"demonstrator": 0.08, "oracle": 0.05, "ratio": 0.62, "ratio_ci": [0.2, 1.1],
                   "skill_model": "e5c6880ae80e9383"},
        f"{BASE}@sliding_friction=1.00": {"demonstrator": 0.97, "oracle": None, "ratio": None, "ratio_ci": None,
                                          "skill_model": None},  # not canonical: still matched to =1.0
        f"{BASE}@sliding_friction=0.05": {"demonstrator": 0.01, "oracle": 0.0, "ratio": 0.0,
                                          "ratio_ci": [0.0, 0.0], "skill_model": "x"},  # not in the sweep
    },
}


@pytest.fixture(scope="module")
def reported(tmp_path_factory) -> Path:
    """The shift sweep reported with plots, levels.json beside the runs."""
    root = make_shift_sweep(tmp_path_factory.mktemp("results") / "shift")
    (root / "levels.json").write_text(json.dumps(LEVELS_JSON))
    out = tmp_path_factory.mktemp("out")
    assert main(["report", str(root), "--out", str(out), *ARGS]) == 0
    return out


def _md_rows(md: str) -> dict[str, list[str]]:
    """The level rows of tables/shift.md by their first cell."""
    return {cells[0]: cells for line in md.splitlines() if line.startswith("| ")
            for cells in [[c.strip() for c in line.strip().strip("|").split("|")]] if cells[0][:1].isdigit()}


# -------------------------------------------------------------------------------------------------
# Axes
# -------------------------------------------------------------------------------------------------
def test_axis_from_variant_names():
    axes = severity_axes([OTHER, *LEVEL, "fetch-pyramid-stack@big_half=0.08"])
    assert axes == [Axis(BASE, "sliding_friction", [(LEVEL[0], 1.0), (LEVEL[1], 0.25), (LEVEL[2], 0.1)])]
    # the other parameters may be set, if every level sets them alike; the spec's order is kept
    two = ["b@x=0.5@y=2.0", "b@x=0.1@y=2.0", "b@x=0.3@y=2.0"]
    assert severity_axes(two) == [Axis("b", "x", [(two[0], 0.5), (two[1], 0.1), (two[2], 0.3)])]


@pytest.mark.parametrize("tasks", [
    [OTHER, "fetch-pyramid-stack", BASE],  # no variants
    [BASE, LEVEL[0]],  # the base task is not a level: one variant only
    ["b@x=0.1@y=1.0", "b@x=0.2@y=2.0"],  # two parameters differ
    ["b@x=0.1@y=1.0", "b@x=0.2@y=1.0", "b@x=0.2@y=2.0"],  # across the three, two parameters vary
    ["b@x=0.1", "b@x=0.2@y=1.0"],  # different parameters set
    ["b@x=0.1", "b@x=0.10"],  # two names for one level
    ["b@x=abc", "b@x=0.2", "b@oops"],  # not numbers, not PARAM=VALUE: not levels
], ids=["plain", "one-variant", "two-params", "two-vary", "other-keys", "same-level", "not-levels"])
def test_no_axis(tasks):
    assert severity_axes(tasks) == []


def test_canonical_names():
    assert canonical(f"{BASE}@sliding_friction=1.00") == LEVEL[0]
    assert canonical("b@y=2@x=1e-1") == "b@x=0.1@y=2.0"
    assert canonical(OTHER) == OTHER and canonical("b@oops") == "b@oops"


# -------------------------------------------------------------------------------------------------
# The table
# -------------------------------------------------------------------------------------------------
def test_verdict_per_level(reported):
    md = (reported / "tables" / "shift.md").read_text()
    assert md.startswith("# Dose-response, sweep `shift`\n\n")
    assert f"## `{BASE}`: sliding_friction" in md and OTHER not in md
    assert "lower end is above 0.5" in md  # the verdict rule is stated
    rows = _md_rows(md)
    assert list(rows) == ["1.0", "0.25", "0.1"]  # the spec's order
    assert rows["0.1"][-1] == "supported" and rows["0.1"][-2] == "1.00 [1.00, 1.00]"
    assert rows["1.0"][-1] == "not supported" and rows["1.0"][-2] == "0.50 [0.50, 0.50]"  # a tie
    assert rows["0.25"][-1] == "inconclusive (P at 0.5: more seeds decide it only if P moves)"  # a tie: 0.50
    # level, demonstrator, oracle, then every row of the sweep: IQM [CI] (runs)
    assert rows["0.1"][:6] == ["0.1", "0.08", "0.05", "1.00 [0.75, 1.00] (4)", "0.00 [0.00, 0.25] (4)",
                               "0.50 [0.50, 0.50] (4)"]
    header = next(line for line in md.splitlines() if line.startswith("| sliding_friction"))
    assert "P(reskill > reskill-no-residual) [95% CI]" in header and "spirl final success" in header


def test_levels_json_joins_its_columns(reported):
    rows = _md_rows((reported / "tables" / "shift.md").read_text())
    assert rows["1.0"][1:3] == ["0.97", "-"]  # the non-canonical key matched; no skill model: no oracle
    assert rows["0.25"][1:3] == ["n/a", "n/a"]  # not in levels.json
    assert "0.05" not in rows  # a level the sweep lacks is ignored
    with open(reported / "tables" / "shift.csv") as f:
        table = {(r["value"], r["method"]): r for r in csv.DictReader(f)}
    assert len(table) == 3 * 3
    r = table[("0.1", "reskill")]
    assert (r["demonstrator"], r["oracle"], r["ratio"], r["ratio_lo"], r["ratio_hi"]) == ("0.08", "0.05", "0.62",
                                                                                         "0.2", "1.1")
    assert (r["skill_model"], r["episodes"], r["task"], r["runs"]) == ("e5c6880ae80e9383", "100", LEVEL[2], "4")
    assert (r["improvement_of"], r["improvement"], r["verdict"]) == ("reskill > reskill-no-residual", "1", "supported")
    assert float(r["final_iqm"]) == 1.0  # IQM of (0.75, 1, 1, 1): the middle two
    assert table[("1.0", "spirl")]["oracle"] == "" and table[("0.25", "spirl")]["demonstrator"] == ""


def test_plot_is_a_png(reported):
    png = (reported / "plots" / "shift.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n")
    assert (reported / "plots" / "shift.pdf").read_bytes().startswith(b"%PDF")


def test_plot_rows_share_the_levels_where_one_has_no_p(tmp_path):
    """A level with one arm's runs only has no P: the P row still spans the same levels as the row above."""
    import shutil

    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    from reskill_bench.analysis.plots import shift
    from reskill_bench.analysis.report import compute

    root = make_shift_sweep(tmp_path / "s", methods=("reskill", "reskill-no-residual"))
    shutil.rmtree(root / "runs" / LEVEL[2] / "reskill-no-residual")
    rep = compute(root, reps=20)
    fig = shift(rep, plt)
    (top, bottom) = fig.axes
    assert bottom.get_xlim() == pytest.approx(top.get_xlim())
    assert min(top.get_xlim()) < 0.1 < max(top.get_xlim())
    plt.close(fig)


def test_no_axis_no_shift_files(tmp_path):
    root = make_sweep(tmp_path / "synth")  # the main report's sweep: two plain tasks
    out = tmp_path / "out"
    assert main(["report", str(root), "--out", str(out), "--reps", "20"]) == 0
    assert (out / "plots" / "success_curves.png").is_file()
    assert not list(out.rglob("shift*"))


def test_without_the_residual_pair_no_verdict(tmp_path):
    from reskill_bench.analysis.report import compute
    from reskill_bench.analysis.tables import table_files

    rep = compute(make_shift_sweep(tmp_path / "s", methods=("reskill", "spirl")), reps=20)
    assert [r.value for r in rep.dose] == [1.0, 0.25, 0.1]
    assert all(r.pair is None and r.improvement is None and r.verdict == "" for r in rep.dose)
    md = table_files(rep)["tables/shift.md"].decode()
    assert "P(" not in md and "verdict" not in md and "demonstrator" not in md
    assert _md_rows(md)["0.1"] == ["0.1", "1.00 [0.75, 1.00] (4)", "0.50 [0.50, 0.50] (4)"]


def test_dose_response_counts_only_complete_runs():
    from reskill_bench.analysis.curves import Run

    def run(label, seed, final, status="complete"):
        return Run("b@x=1.0", label, seed, Path("r"), status, final_success=final)

    runs = [run("a", 0, 1.0), run("a", 1, 0.0, "failed"), run("b", 0, 0.5, "missing")]
    axes = [Axis("b", "x", [("b@x=1.0", 1.0)])]
    (row,) = dose_response(runs, {"a": "reskill", "b": "reskill-no-residual", "c": "spirl"}, axes, reps=20)
    assert row.n == {"a": 1, "b": 0} and "c" not in row.final  # c is not run at the level
    assert math.isnan(row.final["b"].value)
    assert row.pair == ("a", "b") and row.verdict == "not measurable"  # found by base method, as the claims


def test_a_level_where_both_arms_always_fail_is_not_measured():
    """Every run of both arms at 0: P is 0.5 by ties alone, a floor that says nothing about the residual;
    a tie at 1.0 is the ablation doing as well (not supported), and one success ends the floor."""
    from reskill_bench.analysis.curves import Run

    def level(value, a, b):
        task = f"b@x={value!r}"
        return [Run(task, lab, s, Path("r"), "complete", final_success=f)
                for lab, finals in (("a", a), ("b", b)) for s, f in enumerate(finals)]

    runs = [*level(1.0, [0.0] * 3, [0.0] * 3), *level(2.0, [1.0] * 3, [1.0] * 3), *level(3.0, [0.0] * 3, [0.0, 0.05, 0.0])]
    axes = [Axis("b", "x", [(f"b@x={v!r}", v) for v in (1.0, 2.0, 3.0)])]
    rows = dose_response(runs, {"a": "reskill", "b": "reskill-no-residual"}, axes, reps=50)
    assert [r.improvement.value for r in rows[:2]] == [0.5, 0.5]
    assert [r.verdict for r in rows] == ["not measurable", "not supported", "not supported"]


# -------------------------------------------------------------------------------------------------
# levels.json
# -------------------------------------------------------------------------------------------------
def _damaged(**change):
    return json.dumps({**LEVELS_JSON, **change})


def _level(**change):
    return _damaged(levels={LEVEL[2]: {**LEVELS_JSON["levels"][LEVEL[2]], **change}})


DAMAGE = {
    "not json": ("{oops", "not valid JSON"),
    "not utf-8": (b"\xff\xfe\x00{", "not valid JSON"),
    "a list": ("[1, 2]", "not a JSON object"),
    "format": (_damaged(format="reskill-bench/other"), "format 'reskill-bench/other'"),
    "version": (_damaged(version=2), "version 2"),
    "version true": (_damaged(version=True), "version True"),
    "episodes": (_damaged(episodes=0), "episodes"),
    "levels": (_damaged(levels=[1]), "levels: an object"),
    "above 1": (_level(demonstrator=1.5), "demonstrator: a success rate is a number in [0, 1], got 1.5"),
    "negative oracle": (_level(oracle=-0.1), "oracle: a success rate"),
    "not a number": (_level(demonstrator="high"), "got 'high'"),
    "nan": (_level(demonstrator=math.nan), "got nan"),
    "no demonstrator": (_damaged(levels={LEVEL[2]: {"oracle": 0.5}}), "no demonstrator success"),
    "ratio_ci": (_level(ratio_ci=[1.0, 0.5]), "lo <= hi"),
    "skill_model": (_level(skill_model=3), "skill_model: a string"),
    "deep": ('{"format": "reskill-bench/shift-levels", "levels": ' + "[" * 150 + "]" * 150 + "}",
             "nested deeper than 100 levels"),
    "a directory": (None, "cannot be read"),
}


@pytest.mark.parametrize("case", list(DAMAGE))
def test_damaged_levels_json_is_one_line_and_nothing_is_written(case, tmp_path, capsys):
    root = make_shift_sweep(tmp_path / "shift")
    out = tmp_path / "out"
    assert main(["report", str(root), "--out", str(out), "--no-plots", "--reps", "10"]) == 0
    before = {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    capsys.readouterr()
    content, problem = DAMAGE[case]
    path = root / "levels.json"
    if content is None:
        path.mkdir()
    else:
        path.write_bytes(content if isinstance(content, bytes) else content.encode())
    assert main(["report", str(root), "--out", str(out), "--no-plots", "--reps", "10"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert f"error: {path}: " in err and problem in err
    assert {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()} == before
    with pytest.raises(UserError):
        read_levels(path)


def test_read_levels_and_merge(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    (a / "levels.json").write_text(json.dumps(LEVELS_JSON))
    second = {**LEVELS_JSON, "episodes": 20,
              "levels": {LEVEL[2]: {"demonstrator": 0.5}, LEVEL[1]: {"demonstrator": 0.4, "oracle": 0.3}}}
    (b / "levels.json").write_text(json.dumps(second))
    got = read_levels(a / "levels.json")
    assert got[LEVEL[2]] == LevelInfo(0.08, 0.05, 0.62, (0.2, 1.1), "e5c6880ae80e9383", 100, 0)
    assert got[f"{BASE}@sliding_friction=1.00"] == LevelInfo(0.97, None, None, None, None, 100, 0)
    merged = merged_levels([a, b, tmp_path / "none"])  # a directory without levels.json adds nothing
    assert merged[LEVEL[2]].demonstrator == 0.08  # the first directory given wins
    assert merged[LEVEL[1]] == LevelInfo(0.4, 0.3, None, None, None, 20, 0)
    assert merged[LEVEL[0]].demonstrator == 0.97  # keyed by canonical name
