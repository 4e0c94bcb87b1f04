"""The report: statistics against hand-computed cases, curve alignment, and the verb over a synthetic sweep
whose curves (and so whose table) are known."""

from __future__ import annotations

import csv
import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

from reskill_bench.analysis import stats
from reskill_bench.analysis.curves import align, evaluation_grid, load_runs
from reskill_bench.cli import main

INF = math.inf


# -------------------------------------------------------------------------------------------------
# Statistics, by hand
# -------------------------------------------------------------------------------------------------
def test_iqm_known_arrays():
    assert stats.iqm(np.array([1.0, 2, 3, 4])) == pytest.approx(2.5)  # cut 1 each end
    assert stats.iqm(np.array([0.0, 0, 1, 10, 100])) == pytest.approx(11 / 3)  # middle 3 of 5
    assert stats.iqm(np.arange(1.0, 9.0)) == pytest.approx(4.5)  # mean(3, 4, 5, 6)
    assert stats.iqm(np.array([7.0])) == 7.0
    assert math.isnan(stats.iqm(np.zeros(0)))
    # row-wise on a replicate matrix
    np.testing.assert_allclose(stats.iqm(np.array([[1.0, 2, 3, 4], [0, 0, 0, 4]])), [2.5, 0.0])


def test_steps_to_threshold_and_censoring():
    steps = np.array([0, 100, 200, 300])
    sr = np.array([0.0, 0.4, 0.8, 0.6])
    assert stats.steps_to_threshold(steps, sr, 0.5) == 200  # first evaluation at or above, not the last
    assert stats.steps_to_threshold(steps, sr, 0.8) == 200  # "at" counts (16/20 = 0.8 exactly)
    assert stats.steps_to_threshold(steps, np.array([0, 0, 0, 0.79]), 0.8) == INF  # censored, not dropped
    assert stats.steps_to_threshold(steps[::-1], sr[::-1], 0.4) == 100  # order of rows does not matter
    assert stats.censored_median(np.array([100, 200, INF])) == 200  # under half censored: finite
    assert stats.censored_median(np.array([100, INF, INF])) == INF  # half or more: not reached
    assert stats.censored_median(np.array([100, 300, INF, INF])) == INF  # middle pair (300, inf)
    assert stats.censored_median(np.array([100, 300, 500, INF])) == 400
    assert stats.reached(np.array([100, INF, 3, INF])) == (2, 4)


def test_ratio_bounds_replace_a_censored_side_by_its_limit():
    """A censored median is only known to exceed the steps it was evaluated to: the ratio is then a bound,
    never the 0 (or inf) that dividing by inf gives."""
    assert stats.ratio_bounds(250, 500, 1000, 1000) == (0.5, 0.5)
    assert stats.ratio_bounds(200, INF, 1000, 1000) == (0.0, 0.2)  # reference censored: below 200/1000
    assert stats.ratio_bounds(INF, 500, 1000, 1000) == (2.0, INF)  # method censored: above 1000/500
    assert stats.ratio_bounds(0, INF, 1000, 1000) == (0.0, 0.0)  # at the level from the first evaluation
    assert all(math.isnan(v) for v in stats.ratio_bounds(INF, INF, 1000, 1000))
    assert all(math.isnan(v) for v in stats.ratio_bounds(0, 0, 1000, 1000))
    lo, hi = stats.ratio_bounds(np.array([100.0, INF, 300]), np.array([INF, 400, 600]), 800, 1000)
    np.testing.assert_allclose(lo, [0.0, 2.0, 0.5])
    np.testing.assert_allclose(hi, [0.1, INF, 0.5])


def test_steps_ratio_ci_states_a_bound_when_a_median_is_censored():
    limits = dict(x_limit=1000.0, ref_limit=1000.0, reps=300)
    faster = stats.steps_ratio_ci([np.array([200.0, 200, 200])], [np.array([INF, INF, 500])], **limits)
    assert (faster.value, faster.bound) == (0.2, "<")  # 200 over more than 1000
    assert faster.lo == 0.0 and faster.hi == pytest.approx(0.4)  # replicates with two runs at 500: 200/500
    slower = stats.steps_ratio_ci([np.array([INF, INF, INF])], [np.array([500.0, 500, 500])], **limits)
    assert (slower.value, slower.bound, slower.lo, slower.hi) == (2.0, ">", 2.0, INF)
    neither = stats.steps_ratio_ci([np.array([INF])], [np.array([INF])], **limits)
    assert math.isnan(neither.value) and neither.bound == ""
    exact = stats.steps_ratio_ci([np.array([250.0, 250])], [np.array([500.0, 500])], **limits)
    assert (exact.value, exact.lo, exact.hi, exact.bound) == (0.5, 0.5, 0.5, "")


def test_aggregate_median_follows_rliable_over_tasks():
    """rliable's aggregate median is the median over tasks of a per-task summary (each task weighs the same),
    not the median of all runs pooled; with censored steps the per-task summary is the censored median."""
    # per-task medians 200 and 1000 -> 600; pooling the four runs would give 250
    assert stats.aggregate_median([np.array([100.0, 200, 300]), np.array([1000.0])]) == 600
    assert stats.censored_median(np.array([100.0, 200, 300, 1000])) == 250
    assert stats.aggregate_median([np.array([100.0, INF, INF]), np.array([200.0]), np.array([300.0])]) == 300
    assert stats.aggregate_median([np.array([INF]), np.array([100.0])]) == INF  # half the tasks censored
    assert stats.aggregate_median([np.zeros(0), np.array([100.0, 300])]) == 200  # a task without runs: left out
    assert math.isnan(stats.aggregate_median([np.zeros(0)]))
    np.testing.assert_array_equal(  # replicate rows, as the bootstrap passes them
        stats.aggregate_median([np.array([[1.0, 3], [5, 5]]), np.array([[10.0], [20]])]), [6.0, 12.5])
    # one task: exactly the median over its runs, interval included (the per-task rows did not change)
    one = [np.array([100.0, 200, 300, INF, 250])]
    assert stats.steps_summary_ci(one, reps=300) == stats.bootstrap_ci(one, stats.censored_median, reps=300)
    two = stats.steps_summary_ci([np.array([100.0, 200, 300]), np.array([1000.0])], reps=300)
    assert two.value == 600 and two.lo <= 600 <= two.hi
    over_tasks = stats.steps_ratio_ci([np.array([100.0, 200, 300]), np.array([1000.0])],
                                      [np.array([600.0]), np.array([600.0, 600])], x_limit=1000, ref_limit=1000,
                                      reps=100)
    assert over_tasks.value == 1.0  # 600 over 600: the aggregate medians, not the pooled runs' medians


def test_auc_known_curves():
    x = np.array([0.0, 250, 500, 750, 1000])
    assert stats.auc(x, x / 1000) == pytest.approx(0.5)  # linear ramp 0 -> 1
    assert stats.auc(x, np.ones(5)) == pytest.approx(1.0)
    assert stats.auc(x, np.array([0, 0.5, 1, 1, 1])) == pytest.approx(0.75)
    assert stats.auc(np.array([0.0, 10]), np.array([0.2, 0.2])) == pytest.approx(0.2)  # normalised by range
    assert math.isnan(stats.auc(x, np.array([0, 0.5, 1, 1, np.nan])))  # an uncovered point is never filled


def test_probability_of_improvement_known_samples():
    # pairs of (1,2,3) vs (2,2): <,<,=,=,>,> -> (0 + 0 + .5 + .5 + 1 + 1) / 6
    assert stats.probability_of_improvement([np.array([1.0, 2, 3])], [np.array([2.0, 2])]) == pytest.approx(0.5)
    assert stats.probability_of_improvement([np.array([3.0, 4])], [np.array([1.0, 2])]) == 1.0
    two = stats.probability_of_improvement([np.array([1.0, 2, 3]), np.array([3.0, 4])],
                                           [np.array([2.0, 2]), np.array([1.0, 2])])
    assert two == pytest.approx(0.75)  # the mean of the two tasks
    x = [np.array([1.0, 2, 3]), np.array([3.0, 4])]
    y = [np.array([2.0, 2]), np.array([1.0, 2])]
    assert stats.probability_of_improvement(x, y) + stats.probability_of_improvement(y, x) == pytest.approx(1.0)



def test_seeds_to_decide():
    E = stats.Estimate
    assert stats.seeds_to_decide(E(0.4, 0.0, 0.8), 4) == 64  # half-width 0.4 towards 0.5, gap 0.1: 4 x 4^2
    assert stats.seeds_to_decide(E(0.52, 0.31, 0.74), 9) == 993  # the lower side faces 0.5: 9 x (0.21/0.02)^2
    assert stats.seeds_to_decide(E(0.83, 0.5, 1.0), 3) == 4  # at the line and undecided: more than it has
    assert stats.seeds_to_decide(E(0.9, 0.6, 1.0), 3) == 3  # decided already
    assert stats.seeds_to_decide(E(0.3, 0.1, 0.5), 5) == 5  # not supported: decided
    assert stats.seeds_to_decide(E(0.5, 0.0, 1.0), 5) is None  # at 0.5: no count decides it
    assert stats.seeds_to_decide(E(math.nan, math.nan, math.nan), 5) is None
    narrow, wide = stats.seeds_to_decide(E(0.6, 0.45, 0.75), 5), stats.seeds_to_decide(E(0.6, 0.3, 0.9), 5)
    assert 5 < narrow < wide

def test_bootstrap_is_seeded_and_stratified():
    rng = np.random.default_rng(123)
    per_task = [rng.random(5), rng.random(7)]
    a = stats.iqm_ci(per_task, reps=500, seed=0)
    b = stats.iqm_ci(per_task, reps=500, seed=0)
    c = stats.iqm_ci(per_task, reps=500, seed=1)
    assert a == b  # same seed: identical interval
    assert (a.lo, a.hi) != (c.lo, c.hi)
    assert a.lo <= a.value <= a.hi
    assert a.value == pytest.approx(stats.iqm(np.concatenate(per_task)))
    # Stratified: every replicate keeps two runs of each task, so pooled {0, 0, 1, 1} is the only outcome.
    # (Resampling the pooled runs would give IQMs from 0 to 1.)
    s = stats.iqm_ci([np.zeros(2), np.ones(2)], reps=300, seed=0)
    assert (s.value, s.lo, s.hi) == (0.5, 0.5, 0.5)
    # censored steps: replicates contain inf; the interval uses order statistics, no NaN
    m = stats.steps_summary_ci([np.array([100.0, 200, 300, INF])], reps=500, seed=0)
    assert m.value == 250 and m.lo == 100 and m.hi == INF
    p = stats.probability_of_improvement_ci([np.array([3.0, 4])], [np.array([1.0, 2])], reps=200)
    assert (p.value, p.lo, p.hi) == (1.0, 1.0, 1.0)


# -------------------------------------------------------------------------------------------------
# Alignment
# -------------------------------------------------------------------------------------------------
def test_grid_and_alignment_rule():
    np.testing.assert_array_equal(evaluation_grid(1000, 250), [0, 250, 500, 750, 1000])
    np.testing.assert_array_equal(evaluation_grid(1000, 300), [0, 300, 600, 900, 1000])
    grid = evaluation_grid(1000, 250)
    steps = np.array([0, 300, 600, 900])  # another grid, ending before the budget
    sr = np.array([0.0, 0.0, 0.3, 0.6])
    lin = align(steps, sr, grid)
    np.testing.assert_allclose(lin[:4], [0, 0, 0.2, 0.45])
    assert math.isnan(lin[4])  # after the last evaluation: never extrapolated
    carry = align(steps, sr, grid, how="carry")
    np.testing.assert_allclose(carry[:4], [0, 0, 0, 0.3])
    assert math.isnan(carry[4])
    assert math.isnan(align(np.array([100, 200]), np.array([1.0, 1.0]), grid)[0])  # nor before the first
    np.testing.assert_allclose(align(grid, grid / 1000, grid), grid / 1000)  # on-grid points are exact


# -------------------------------------------------------------------------------------------------
# The verb over a synthetic sweep
# -------------------------------------------------------------------------------------------------
TASKS = ["fetch-slippery-push", "fetch-table-cleanup"]
SEEDS = [0, 1, 2, 3]
RAMP = ([0, 250, 500, 750, 1000], [0.0, 0.25, 0.5, 0.75, 1.0])  # spirl: 50 % at 500, 80 % at 1000, AUC 0.5
FAST = ([0, 250, 500, 750, 1000], [0.0, 0.5, 1.0, 1.0, 1.0])  # reskill: 50 % at 250, 80 % at 500, AUC 0.75
# reskill-no-residual on its own (overshooting) grid: 50 % at 900, never 80 %; aligned AUC 0.2375
OFFGRID = ([0, 300, 600, 900, 1200], [0.0, 0.0, 0.3, 0.6, 0.6])
FLAT = ([0, 300, 600, 900, 1200], [0.0] * 5)  # seed 3 of no-residual: never 50 %, AUC 0


def _write_run(root: Path, task: str, label: str, seed: int, curve, meaningful=None, status="complete"):
    d = root / "runs" / task / label / f"seed-{seed}"
    d.mkdir(parents=True)
    (d / "config.json").write_text(json.dumps({"hash": f"h{seed}", "method": label, "task": task, "seed": seed,
                                               "env_steps": 1000, "eval_every": 250, "eval_episodes": 4}))
    if status == "failed":
        (d / "summary.json").write_text(json.dumps({"status": "failed", "error": "RuntimeError: boom\ntrace"}))
        return d
    steps, sr = curve
    lines = ["env_steps,wall_s,success_rate,return_mean,episode_length,eval_episodes,steps_per_s"
             + (",gate_weight,meaningful_skill_ratio" if meaningful is not None else "")]
    for i, (s, v) in enumerate(zip(steps, sr)):
        extra = f",0.5,{'nan' if i == 0 else meaningful}" if meaningful is not None else ""
        lines.append(f"{s},{i * 1.5},{v},{v * 10},50.0,4,{'' if i == 0 else 100.0}{extra}")
    (d / "metrics.csv").write_text("\n".join(lines) + "\n")
    summary = {"status": "complete", "final_success_rate": sr[-1], "env_steps": steps[-1], "evaluations": len(steps)}
    (d / "summary.json").write_text(json.dumps(summary))
    return d


def make_sweep(root: Path) -> Path:
    """Two tasks x (reskill, reskill-no-residual, spirl) x 4 seeds with known curves; one spirl run failed
    and one reskill run missing, both on the second task."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "sweep.yaml").write_text(
        "name: synth\ntasks: [" + ", ".join(TASKS) + "]\n"
        "methods:\n  reskill: {method: null, set: {}}\n  reskill-no-residual: {}\n  spirl: {set: {alpha: 1}}\n"
        "seeds: 4\nbudget: {env_steps: 1000, eval_every: 250, eval_episodes: 4}\n")
    meaningful = [0.4, 0.5, 0.6, 0.7]
    for task in TASKS:
        for seed in SEEDS:
            if not (task == TASKS[1] and seed == 2):
                _write_run(root, task, "reskill", seed, FAST, meaningful[seed])
            _write_run(root, task, "reskill-no-residual", seed, FLAT if seed == 3 else OFFGRID, 0.1)
            _write_run(root, task, "spirl", seed, RAMP, status="failed" if (task == TASKS[1] and seed == 3)
                       else "complete")
    return root


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    return make_sweep(tmp_path_factory.mktemp("results") / "synth")


@pytest.fixture(scope="module")
def reported(sweep, tmp_path_factory):
    """The report written twice into two folders (the byte-identity check), and its stdout."""
    outs = [tmp_path_factory.mktemp(f"out{i}") for i in range(2)]
    codes = [main(["report", str(sweep), "--out", str(o)]) for o in outs]
    assert codes == [0, 0]
    return outs


def _table(out: Path) -> dict[tuple[str, str], dict[str, str]]:
    with open(out / "tables" / "main.csv") as f:
        return {(r["task"], r["method"]): r for r in csv.DictReader(f)}


def test_load_runs_statuses(sweep):
    info, runs = load_runs(sweep)
    assert info.methods == {"reskill": "reskill", "reskill-no-residual": "reskill-no-residual", "spirl": "spirl"}
    assert len(runs) == 2 * 3 * 4
    status = {(r.task, r.label, r.seed): r.status for r in runs}
    assert status[(TASKS[1], "spirl", 3)] == "failed"
    assert status[(TASKS[1], "reskill", 2)] == "missing"
    assert sum(s == "complete" for s in status.values()) == 22


def test_report_gives_the_known_table(reported):
    t = _table(reported[0])
    a, b, agg = TASKS[0], TASKS[1], "all"
    r = t[(a, "reskill")]
    assert r["runs"] == "4" and float(r["final_iqm"]) == 1.0
    assert float(r["steps50_median"]) == 250 and float(r["steps80_median"]) == 500
    assert (r["reached50"], r["runs50"]) == ("4", "4")
    assert float(r["ratio50"]) == 0.5 and float(r["ratio80"]) == 0.5  # 250/500 and 500/1000
    assert float(r["ratio50_lo"]) == float(r["ratio50_hi"]) == 0.5  # identical seeds: a point interval
    assert float(r["auc_iqm"]) == pytest.approx(0.75)
    assert float(r["meaningful_iqm"]) == pytest.approx(0.55)  # IQM(0.4, 0.5, 0.6, 0.7) = mean(0.5, 0.6)
    s = t[(a, "spirl")]
    assert float(s["steps50_median"]) == 500 and float(s["steps80_median"]) == 1000
    assert s["ratio50"] == "" and float(s["auc_iqm"]) == pytest.approx(0.5) and s["meaningful_iqm"] == ""
    n = t[(a, "reskill-no-residual")]
    assert float(n["final_iqm"]) == pytest.approx(0.6)  # IQM(0, .6, .6, .6) = .6
    assert float(n["steps50_median"]) == 900 and (n["reached50"], n["runs50"]) == ("3", "4")  # one censored
    assert n["steps50_hi"] == "inf"
    assert n["steps80_median"] == "inf" and n["reached80"] == "0"  # censored, still counted
    assert float(n["ratio50"]) == pytest.approx(1.8) and n["ratio50_bound"] == ""
    # never reached 80 %: more than its last evaluation (its curves run to 1200) over spirl's 1000, a lower
    # bound, not "inf"
    assert float(n["ratio80"]) == 1.2 and n["ratio80_bound"] == ">" and n["ratio80_hi"] == "inf"
    assert float(n["auc_iqm"]) == pytest.approx(0.2375)  # aligned by linear interpolation onto 0..1000
    # the failed and the missing run are left out of the numbers of their task, and of the aggregate
    assert t[(b, "reskill")]["runs"] == "3" and t[(b, "spirl")]["runs"] == "3"
    assert t[(agg, "reskill")]["runs"] == "7" and t[(agg, "spirl")]["runs"] == "7"
    assert t[(agg, "reskill-no-residual")]["reached50"] == "6"
    assert float(t[(agg, "reskill")]["ratio80"]) == 0.5
    md = (reported[0] / "tables" / "main.md").read_text()
    assert "| fetch-slippery-push | reskill-no-residual | 4 | 0.60 [" in md
    assert "900 [900, inf] (3/4)" in md and "not reached (0/4)" in md
    abl = (reported[0] / "tables" / "ablation.md").read_text()
    # meaningful over 7 runs (one missing): IQM = mean of the middle 5 of (.4, .4, .5, .5, .6, .7, .7) = .54
    assert "| ReSkill (full) | 0.75 [0.75, 0.75]; 250 [250, 250] (7/7) | 1.00 [1.00, 1.00] | 0.54 [" in abl
    assert "spirl" not in abl.split("\n| --- ")[1]  # only ReSkill rows
    for ext in ("tex", "csv"):
        assert (reported[0] / "tables" / f"main.{ext}").stat().st_size > 0
        assert (reported[0] / "tables" / f"ablation.{ext}").stat().st_size > 0
    assert r"\toprule" in (reported[0] / "tables" / "main.tex").read_text()
    from reskill_bench.analysis.tables import latex
    tex = latex(["ratio"], [["< 0.20 [0.00, 0.60]"], ["> 1.43"]], "bounds & 50 %")
    assert r"\textless{} 0.20" in tex and r"\textgreater{} 1.43" in tex and r"bounds \& 50 \%" in tex
    summary = (reported[0] / "tables" / "summary.md").read_text()
    assert "| reskill | 7 | 1.00 [1.00, 1.00] | 250 [250, 250] (7/7) | 0.50 [0.50, 0.50] |" in summary
    assert "fetch-slippery-push |" not in summary  # aggregate rows only


def test_failed_and_missing_runs_are_listed(reported, sweep, capsys):
    runs_md = (reported[0] / "tables" / "runs.md").read_text()
    assert "24 trials in the spec: 22 complete (used), 1 failed, 0 damaged, 1 missing" in runs_md
    assert f"`runs/{TASKS[1]}/spirl/seed-3`: RuntimeError: boom" in runs_md
    assert f"`runs/{TASKS[1]}/reskill/seed-2`: no run directory" in runs_md
    assert main(["report", str(sweep), "--out", str(reported[0].parent / "tables-only"), "--no-plots",
                 "--reps", "50"]) == 0
    out = capsys.readouterr().out
    assert "22 complete, 1 failed, 0 damaged, 1 missing" in out
    assert f"failed: runs/{TASKS[1]}/spirl/seed-3: RuntimeError: boom" in out
    assert f"missing: runs/{TASKS[1]}/reskill/seed-2" in out


def test_plots_written_and_report_is_byte_identical(reported, sweep):
    def digests(out: Path) -> dict[str, str]:
        return {p.relative_to(out).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
                for p in sorted(out.rglob("*")) if p.is_file()}

    first, second = digests(reported[0]), digests(reported[1])
    for name in ("success_curves", "sample_efficiency", "meaningful_skills", "probability_of_improvement"):
        assert f"plots/{name}.png" in first and f"plots/{name}.pdf" in first
    assert first == second
    assert not (sweep / "tables").exists()  # --out elsewhere: the results directory is only read


def test_reference_flag_and_bad_reference(sweep, tmp_path, capsys):
    assert main(["report", str(sweep), "--out", str(tmp_path), "--no-plots", "--reps", "20",
                 "--reference", "reskill"]) == 0
    t = _table(tmp_path)
    assert float(t[(TASKS[0], "spirl")]["ratio50"]) == 2.0 and t[(TASKS[0], "reskill")]["ratio50"] == ""
    assert main(["report", str(sweep), "--out", str(tmp_path), "--reference", "spril"]) == 2
    assert "'spirl'" in capsys.readouterr().err  # did you mean


def test_malformed_metrics_makes_a_damaged_run_naming_the_file(tmp_path, capsys):
    """A complete run with an unusable metrics.csv is listed as damaged (file and problem), left out of the
    numbers, and counted on stderr; --strict makes it one error line with nothing written."""
    root = make_sweep(tmp_path / "bad")
    rel = f"runs/{TASKS[0]}/spirl/seed-1"
    bad = root / rel / "metrics.csv"
    for content, problem in ((b"env_steps,wall_s,success_rate\n0,0.0,0.0\n250,1.0,abc\n", "non-numeric"),
                             (b"env_steps,wall_s\n0,0.0\n", "missing column(s) success_rate"),
                             (b'env_steps,success_rate\n0,"0.0\n', "malformed metrics file")):
        bad.write_bytes(content)
        out = tmp_path / f"out-{len(problem)}"
        assert main(["report", str(root), "--out", str(out), "--no-plots", "--reps", "20"]) == 0
        cap = capsys.readouterr()
        assert f"damaged: {rel}: metrics.csv: " in cap.out and problem in cap.out
        assert cap.err.strip() == ("reskill-bench report: warning: 1 of 24 runs damaged (listed above and in "
                                   "tables/runs.md; left out of the statistics)")
        assert _table(out)[(TASKS[0], "spirl")]["runs"] == "3"
        assert f"- `{rel}`: metrics.csv: " in (out / "tables" / "runs.md").read_text()
        assert main(["report", str(root), "--no-plots", "--strict"]) == 2
        err = capsys.readouterr().err
        assert str(root / rel) in err and problem in err and "Traceback" not in err
        assert len(err.strip().splitlines()) == 1
    assert not (root / "tables").exists()  # nothing written by the refused (--strict) reports


def test_not_a_results_directory(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nope")]) == 2
    assert "no such results directory" in capsys.readouterr().err
    assert main(["report", str(tmp_path)]) == 2
    assert "sweep.yaml" in capsys.readouterr().err


def test_default_out_is_the_results_dir_and_runs_are_untouched(tmp_path):
    root = make_sweep(tmp_path / "synth")

    def runs_digest() -> dict[str, str]:
        return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
                for p in sorted((root / "runs").rglob("*")) if p.is_file()}

    before = runs_digest()
    assert main(["report", str(root), "--no-plots", "--reps", "20"]) == 0
    assert (root / "tables" / "main.md").is_file() and (root / "tables" / "runs.md").is_file()
    assert runs_digest() == before


def test_report_does_not_import_heavy_modules(sweep, tmp_path):
    """The report's peak memory is mostly imports: torch alone is ~500 MB resident, and the CLI builds every
    verb's parser, so a verb module importing torch (or Ray, TensorBoard) at its top costs every report."""
    import subprocess
    import sys

    code = ("import sys; from reskill_bench.cli import main; "
            f"rc = main(['report', {str(sweep)!r}, '--out', {str(tmp_path)!r}, '--no-plots', '--reps', '10']); "
            "print(rc, sorted(m for m in ('torch', 'ray', 'tensorboard', 'stable_baselines3') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("\n")[-2] == "0 []"


# -------------------------------------------------------------------------------------------------
# The paper's claims (tables/claims.md)
# -------------------------------------------------------------------------------------------------
def test_claims_table_of_the_synthetic_sweep(reported):
    md = (reported[0] / "tables" / "claims.md").read_text()
    rows = {tuple(c.strip() for c in line.strip("|").split("|")[:2]): line for line in md.splitlines()
            if line.startswith("| ") and not line.startswith("| claim")}
    speed = rows[("ReSkill reaches 50 % success sooner than SPiRL", "all")]
    # 250 vs 500 steps on every seed: a 2x speed-up, which excludes the paper's 3x
    assert "0.50 [0.50, 0.50] (speed-up 2.00x)" in speed and speed.rstrip(" |").endswith("not supported")
    residual = rows[("ReSkill does better than without its residual policy", TASKS[0])]
    assert "P(ReSkill > reskill-no-residual) on final success 1.00 [1.00, 1.00]" in residual
    assert residual.rstrip(" |").endswith("| supported")
    assert not any("flow prior" in k[0] for k in rows)  # no reskill-no-prior row in this sweep


def test_claim_verdict_rules():
    from reskill_bench.analysis.claims import at_floor, improvement_verdict, meaningful_verdict, speedup_verdict

    E = stats.Estimate
    assert speedup_verdict(E(0.25, 0.2, 0.3)) == "supported"  # 4x, CI inside the paper's range
    assert speedup_verdict(E(0.2, 0.0, 0.6, "<")) == "supported"  # SPiRL censored: faster, 3x not excluded
    assert speedup_verdict(E(2.0, 1.5, math.inf, ">")) == "not supported"  # ReSkill censored: slower
    assert speedup_verdict(E(0.5, 0.4, 0.6)) == "not supported"  # 2x: 3x excluded
    assert speedup_verdict(E(0.5, 0.2, 1.5)) == "inconclusive"  # may be slower, may be 5x
    assert speedup_verdict(E(math.nan, math.nan, math.nan)) == "not measurable"
    assert meaningful_verdict(E(0.6, 0.5, 0.7), E(0.0, 0.0, 0.005)) == "supported"
    assert meaningful_verdict(E(0.40, 0.40, 0.41), E(0.44, 0.43, 0.45)) == "not supported"
    assert meaningful_verdict(E(0.5, 0.4, 0.6), E(0.0, 0.0, 0.005)) == "inconclusive"
    assert meaningful_verdict(None, E(0.0, 0.0, 0.0)) == "not measurable"
    assert improvement_verdict(E(0.9, 0.7, 1.0)) == "supported"
    assert improvement_verdict(E(0.3, 0.0, 0.5)) == "not supported"
    assert improvement_verdict(E(0.5, 0.2, 0.8)) == "inconclusive"
    assert improvement_verdict(E(0.5, 0.5, 0.5), floor=True) == "not measurable"  # both arms at 0 throughout
    zeros, one = [np.zeros(3), np.zeros(2)], [np.zeros(3), np.array([0.0, 0.05])]
    assert at_floor(zeros, zeros) and not at_floor(zeros, one) and not at_floor([np.zeros(0)], [])


def test_claims_from_runs_with_a_censored_reference_and_the_prior_ablation():
    from reskill_bench.analysis.claims import claims
    from reskill_bench.analysis.curves import Run

    grid = evaluation_grid(1000, 250)
    fast, never = np.array([0.0, 0.6, 1.0, 1.0, 1.0]), np.array([0.0, 0.1, 0.2, 0.2, 0.3])

    def run(label, seed, success, meaningful=math.nan):
        return Run("t", label, seed, Path(f"runs/t/{label}/seed-{seed}"), "complete", steps=grid.copy(),
                   success=success, meaningful=meaningful, final_success=float(success[-1]))

    runs = [run("reskill", s, fast, 0.6 + 0.01 * s) for s in range(3)]
    runs += [run("spirl", s, never) for s in range(3)]
    runs += [run("reskill-no-prior", s, never, 0.0) for s in range(3)]
    methods = {"reskill": "reskill", "spirl": "spirl", "reskill-no-prior": "reskill-no-prior"}
    rows = {(c.claim, c.task): c for c in claims(runs, methods, ["t"], grid, reps=200)}
    speed = rows[("ReSkill reaches 50 % success sooner than SPiRL", "t")]
    assert speed.verdict == "supported" and "did not reach it within 1000 env steps: speed-up > 4.0x" in speed.measured
    assert "SPiRL's < 0.25 [0.00, 0.25]" in speed.measured  # 250 over more than 1000: a bound, not 0
    meaningful = rows[("early skills that move the object: flow prior vs isotropic Gaussian", "all")]
    assert meaningful.verdict == "supported" and meaningful.measured.startswith("0.61 [")
    prior = rows[("ReSkill does better than without its flow prior", "t")]
    assert prior.verdict == "supported" and "on AUC 1.00 [1.00, 1.00]" in prior.measured
    assert not any("residual" in c for c, _ in rows)  # no reskill-no-residual row given
    assert claims(runs, {"spirl": "spirl"}, ["t"], grid) == []  # no ReSkill row: no claims


def test_an_ablation_claim_on_a_task_neither_arm_ever_solves_is_not_measured():
    from reskill_bench.analysis.claims import claims
    from reskill_bench.analysis.curves import Run

    grid = evaluation_grid(1000, 250)
    curves = {("a", "reskill"): np.zeros(5), ("a", "reskill-no-residual"): np.zeros(5),
              ("b", "reskill"): np.array([0.0, 0.2, 0.4, 0.6, 0.8]), ("b", "reskill-no-residual"): np.zeros(5)}
    runs = [Run(t, label, s, Path(f"runs/{t}/{label}/seed-{s}"), "complete", steps=grid.copy(), success=c,
                final_success=float(c[-1])) for (t, label), c in curves.items() for s in range(3)]
    methods = {"reskill": "reskill", "reskill-no-residual": "reskill-no-residual"}
    rows = {c.task: c for c in claims(runs, methods, ["a", "b"], grid, reps=100)}
    assert rows["a"].verdict == "not measurable" and rows["a"].measured.endswith("every run of both arms at 0 (a floor)")
    assert rows["b"].verdict == "supported" and rows["all"].verdict != "not measurable"  # one task off the floor


def _speed_claim(reskill_curve: list[float], spirl_curve: list[float]):
    """The speed-up claim row of two seeds each of ReSkill and SPiRL on one task, each seed on the given curve
    (evaluations every 250 of 1000 env steps)."""
    from reskill_bench.analysis.claims import claims
    from reskill_bench.analysis.curves import Run

    grid = evaluation_grid(1000, 250)
    runs = [Run("t", label, s, Path(f"runs/t/{label}/seed-{s}"), "complete", steps=grid.copy(),
                success=np.array(curve), final_success=curve[-1])
            for s in range(2) for label, curve in (("reskill", reskill_curve), ("spirl", spirl_curve))]
    return claims(runs, {"reskill": "reskill", "spirl": "spirl"}, ["t"], grid, reps=100)[0]


def test_claims_when_reskill_starts_at_the_level():
    row = _speed_claim([0.6] * 5, [0.0, 0.0, 0.6, 0.6, 0.6])
    assert "ReSkill at the level from its first evaluation" in row.measured and row.verdict == "supported"


def test_claims_when_reskill_never_reaches_the_level():
    row = _speed_claim([0.0] * 5, [0.0, 0.6, 0.6, 0.6, 0.6])
    # more than 1000 steps over SPiRL's 250: a ratio above 4, i.e. slower, which excludes the paper's speed-up
    assert "SPiRL's > 4.00 [4.00, inf] (ReSkill's median run did not reach it: speed-up < 0.25x)" in row.measured
    assert row.verdict == "not supported"
