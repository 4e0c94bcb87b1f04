"""From a sweep's runs (or several sweeps' runs, :mod:`.merge`) to the report's numbers.

:func:`compute` turns the loaded runs into :class:`Cell` rows, one per (task, method) and one per method
aggregated over tasks (task ``"all"``). :mod:`.tables` renders them as Markdown, CSV and LaTeX and
:mod:`.plots` draws them; :func:`build_report` does everything and is what the ``report`` verb calls. Every
file is rendered in memory before any is written (:mod:`.outputs`): a report is written whole or not at all.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from reskill_bench.analysis import stats
from reskill_bench.analysis.curves import Run, SweepInfo, align
from reskill_bench.analysis.merge import Source, load_merged
from reskill_bench.errors import UserError, unknown_name

ALL = "all"  # the task name of the rows aggregated over tasks
LEVELS = (0.5, 0.8)  # success levels of the steps-to-threshold columns
#: how the ablation table names the ReSkill configurations it knows (others keep their row label)
ABLATION_NAMES = {
    "reskill": "ReSkill (full)",
    "reskill-no-residual": "w/o residual policy",
    "reskill-no-prior": "w/o flow prior (HL acts in z: the isotropic N(0, I) skills row)",
}


@dataclass
class Cell:
    """A method's statistics on one task (or on all tasks pooled: ``task == "all"``)."""

    task: str
    label: str
    n: int  # complete runs used
    final: stats.Estimate
    steps: dict[float, stats.Estimate]  # level -> censored median steps-to-threshold with CI
    reached: dict[float, tuple[int, int]]  # level -> (runs that reached it, runs)
    ratio: dict[float, stats.Estimate | None]  # level -> ratio to the reference (None on the reference row)
    auc: stats.Estimate
    n_auc: int  # runs whose curve covers the whole grid (AUC defined)
    meaningful: stats.Estimate | None  # None when the method logs no meaningful-skill ratio


@dataclass
class Report:
    info: SweepInfo
    runs: list[Run]
    reference: str
    cells: list[Cell]
    extra: list[str] = field(default_factory=list)  # run dirs on disk the spec does not name
    grid: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sources: list[Source] = field(default_factory=list)  # the results directories, in the order given
    #: row label -> the directory it came from; empty for a single directory (no source column then)
    row_source: dict[str, str] = field(default_factory=dict)

    @property
    def merged(self) -> bool:
        return bool(self.row_source)

    def cell(self, task: str, label: str) -> Cell:
        return next(c for c in self.cells if c.task == task and c.label == label)

    def complete(self, task: str, label: str) -> list[Run]:
        return [r for r in self.runs if r.task == task and r.label == label and r.status == "complete"]


def default_reference(labels: Sequence[str]) -> str:
    """SPiRL when the sweep has it, else the spec's first method."""
    return "spirl" if "spirl" in labels else labels[0]


def is_reskill(label: str, base: str) -> bool:
    """Rows of ReSkill or one of its ablations (by base method or row label)."""
    return base.startswith("reskill") or label.startswith("reskill")


def _per_task(report_runs: dict[tuple[str, str], list[Run]], tasks: Sequence[str], label: str, value) -> list:
    return [np.array([value(r) for r in report_runs[(t, label)]], dtype=float) for t in tasks]


def _drop_nan(per_task: list[np.ndarray]) -> list[np.ndarray]:
    return [a[~np.isnan(a)] for a in per_task]


def compute(results_dirs: Path | Sequence[Path], reference: str | None = None, *,
            reps: int = stats.DEFAULT_REPS, seed: int = stats.DEFAULT_SEED, how: str = "linear") -> Report:
    """Every statistic of the report from the runs under one results directory or several (read-only).

    Several directories are merged by :func:`reskill_bench.analysis.merge.load_merged`, which refuses
    directories measured differently. A (task, row) pair no spec names gets no cell.
    """
    dirs = [Path(results_dirs)] if isinstance(results_dirs, (str, Path)) else [Path(d) for d in results_dirs]
    info, runs, sources, row_source, extra = load_merged(dirs)
    labels = list(info.methods)
    named = {(r.task, r.label) for r in runs}  # every trial of every spec is a run (of any status)
    reference = reference or default_reference(labels)
    if reference not in labels:
        raise unknown_name("reference method (--reference)", reference, labels)
    grid = info.grid()
    by: dict[tuple[str, str], list[Run]] = {
        (t, m): [r for r in runs if r.task == t and r.label == m and r.status == "complete"]
        for t in info.tasks for m in labels}
    kw = dict(reps=reps, seed=seed)

    def steps_at(level):
        return lambda r: stats.steps_to_threshold(r.steps, r.success, level)

    def run_auc(r: Run) -> float:
        return stats.auc(grid, align(r.steps, r.success, grid, how))

    cells = []
    for task in [*info.tasks, ALL]:
        tasks = info.tasks if task == ALL else [task]
        steps_ref = {lv: _per_task(by, tasks, reference, steps_at(lv)) for lv in LEVELS}
        for label in labels:
            if not any((t, label) in named for t in tasks):
                continue
            final = _per_task(by, tasks, label, lambda r: r.final_success)
            n = int(sum(a.size for a in final))
            steps, reached_, ratio = {}, {}, {}
            for lv in LEVELS:
                s = _per_task(by, tasks, label, steps_at(lv))
                steps[lv] = stats.steps_summary_ci(s, **kw)
                reached_[lv] = stats.reached(np.concatenate(s))
                ratio[lv] = None if label == reference else stats.steps_ratio_ci(s, steps_ref[lv], **kw)
            aucs = _drop_nan(_per_task(by, tasks, label, run_auc))
            meaningful = _drop_nan(_per_task(by, tasks, label, lambda r: r.meaningful))
            logs_meaningful = any(a.size for a in meaningful)
            cells.append(Cell(task, label, n, stats.iqm_ci(final, **kw), steps, reached_, ratio,
                              stats.iqm_ci(aucs, **kw), int(sum(a.size for a in aucs)),
                              stats.iqm_ci(meaningful, **kw) if logs_meaningful else None))
    return Report(info, runs, reference, cells, extra, grid, sources, row_source)


def build_report(results_dirs: Path | Sequence[Path], out: Path | None = None, reference: str | None = None, *,
                 reps: int = stats.DEFAULT_REPS, seed: int = stats.DEFAULT_SEED,
                 plots: bool = True, strict: bool = False) -> tuple[Report, list[Path]]:
    """Compute the report of one or several results directories and write its tables (and plots) under
    ``out`` (default: the first directory), all files or none. ``strict``: a damaged run is a
    :class:`UserError` (nothing written) instead of a listed exclusion."""
    from reskill_bench.analysis.outputs import check_out_dir, write_outputs
    from reskill_bench.analysis.tables import table_files

    dirs = [Path(results_dirs)] if isinstance(results_dirs, (str, Path)) else [Path(d) for d in results_dirs]
    out = Path(out) if out is not None else dirs[0]
    check_out_dir(out)
    rep = compute(dirs, reference, reps=reps, seed=seed)
    damaged = [r for r in rep.runs if r.status == "damaged"]
    if strict and damaged:
        r = damaged[0]
        root = Path(r.source) if r.source else dirs[0]
        raise UserError(f"{root / r.path}: damaged run: {r.reason} (--strict; {len(damaged)} damaged in all)")
    files = table_files(rep)
    if plots:
        from reskill_bench.analysis.plots import plot_files

        files.update(plot_files(rep, reps=reps, seed=seed))
        files.update(filmstrip_files(dirs, files))
    return rep, write_outputs(out, files)


def filmstrip_files(dirs: Sequence[Path], files: dict[str, bytes]) -> dict[str, bytes]:
    """Skill filmstrips saved at the top of a results directory as ``filmstrip*.png`` (``skills-eval MODEL
    --filmstrip results/<sweep>/filmstrip.png`` of the sweep's skill model): copied into ``plots/`` and shown
    at the end of ``tables/main.md`` (added to ``files`` in place). Copied, not drawn: drawing one runs the
    simulator and torch, which the report does without."""
    found: dict[str, bytes] = {}
    for d in dirs:
        for png in sorted(Path(d).glob("filmstrip*.png")):
            name = f"plots/{png.name}" if f"plots/{png.name}" not in found else f"plots/{Path(d).name}-{png.name}"
            found[name] = png.read_bytes()
    if found and "tables/main.md" in files:
        links = "".join(f"\n![{Path(k).stem}](../{k})\n" for k in found)
        files["tables/main.md"] += ("\n## Skill filmstrips\n\nPrior (left) and N(0, I) (right) skills of the skill "
                                    "model from a few start states, seen from above (`skills-eval --filmstrip`)."
                                    f"\n{links}").encode()
    return found


def status_counts(rep: Report) -> dict[str, int]:
    counts = {"complete": 0, "failed": 0, "damaged": 0, "missing": 0}
    for r in rep.runs:
        counts[r.status] += 1
    return counts


__all__ = ["ALL", "LEVELS", "Cell", "Report", "build_report", "compute", "default_reference", "status_counts"]
