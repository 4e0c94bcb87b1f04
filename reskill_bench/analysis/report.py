"""From a sweep's runs (or several sweeps' runs, :mod:`.merge`) to the report's numbers.

:func:`compute` turns the loaded runs into :class:`~.cells.Cell` rows (the data classes are in :mod:`.cells`),
one per (task, method) and one per method aggregated over tasks (task ``"all"``). :mod:`.tables` renders them
as Markdown, CSV and LaTeX and :mod:`.plots` draws them; :func:`build_report` does everything and is what the
``report`` verb calls. Every file is rendered in memory before any is written (:mod:`.outputs`): a report is
written whole or not at all.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from reskill_bench.analysis import stats
from reskill_bench.analysis.claims import claims
from reskill_bench.analysis.cells import (ALL, LEVELS, Cell, Report, complete_by_cell, default_reference, drop_nan,
                                         evaluated_to, per_task, status_counts)
from reskill_bench.analysis.curves import Run, align
from reskill_bench.analysis.merge import load_merged
from reskill_bench.analysis.outputs import check_out_dir, write_outputs
from reskill_bench.analysis.plots import plot_files
from reskill_bench.analysis.shift import dose_response, merged_levels, severity_axes
from reskill_bench.analysis.tables import table_files
from reskill_bench.errors import UserError, unknown_name


def compute(results_dirs: Path | Sequence[Path], reference: str | None = None, *,
            reps: int = stats.DEFAULT_REPS, seed: int = stats.DEFAULT_SEED, how: str = "linear") -> Report:
    """Every statistic of the report from the runs under one results directory or several (read-only).

    Several directories are merged by :func:`reskill_bench.analysis.merge.load_merged`, which refuses
    directories measured differently. A (task, row) pair no spec names gets no cell. A severity axis of the
    tasks gives the dose-response rows (:mod:`.shift`), joined with each directory's ``levels.json``.
    """
    dirs = [Path(results_dirs)] if isinstance(results_dirs, (str, Path)) else [Path(d) for d in results_dirs]
    info, runs, sources, row_source, extra = load_merged(dirs)
    levels = merged_levels(dirs)  # before any statistic: a damaged levels.json refuses the report at once
    labels = list(info.methods)
    named = {(r.task, r.label) for r in runs}  # every trial of every spec is a run (of any status)
    reference = reference or default_reference(labels, info.roles)
    if reference not in labels:
        raise unknown_name("reference method (--reference)", reference, labels)
    grid = info.grid()
    by = complete_by_cell(runs, info.tasks, labels)
    kw = dict(reps=reps, seed=seed)

    def steps_at(level):
        return lambda r: stats.steps_to_threshold(r.steps, r.success, level)

    def run_auc(r: Run) -> float:
        return stats.auc(grid, align(r.steps, r.success, grid, how))

    cells = []
    for task in [*info.tasks, ALL]:
        tasks = info.tasks if task == ALL else [task]
        steps_ref = {lv: per_task(by, tasks, reference, steps_at(lv)) for lv in LEVELS}
        ref_limit = evaluated_to(by, tasks, reference)
        for label in labels:
            if not any((t, label) in named for t in tasks):
                continue
            limits = dict(x_limit=evaluated_to(by, tasks, label), ref_limit=ref_limit)
            final = per_task(by, tasks, label, lambda r: r.final_success)
            n = int(sum(a.size for a in final))
            steps, reached_, ratio = {}, {}, {}
            for lv in LEVELS:
                s = per_task(by, tasks, label, steps_at(lv))
                steps[lv] = stats.steps_summary_ci(s, **kw)
                reached_[lv] = stats.reached(np.concatenate(s))
                ratio[lv] = None if label == reference else stats.steps_ratio_ci(s, steps_ref[lv], **limits, **kw)
            aucs = drop_nan(per_task(by, tasks, label, run_auc))
            meaningful = drop_nan(per_task(by, tasks, label, lambda r: r.meaningful))
            logs_meaningful = any(a.size for a in meaningful)
            cells.append(Cell(task, label, n, stats.iqm_ci(final, **kw), steps, reached_, ratio,
                              stats.iqm_ci(aucs, **kw), int(sum(a.size for a in aucs)),
                              stats.iqm_ci(meaningful, **kw) if logs_meaningful else None))
    rows = claims(runs, info.methods, info.tasks, grid, roles=info.roles, reps=reps, seed=seed, how=how)
    dose = dose_response(runs, info.methods, severity_axes(info.tasks), roles=info.roles, reps=reps, seed=seed,
                         levels_info=levels)
    return Report(info, runs, reference, cells, extra, grid, sources, row_source, rows, dose)


def build_report(results_dirs: Path | Sequence[Path], out: Path | None = None, reference: str | None = None, *,
                 reps: int = stats.DEFAULT_REPS, seed: int = stats.DEFAULT_SEED,
                 plots: bool = True, strict: bool = False) -> tuple[Report, list[Path]]:
    """Compute the report of one or several results directories and write its tables (and plots) under
    ``out`` (default: the first directory), all files or none. ``strict``: a damaged run is a
    :class:`UserError` (nothing written) instead of a listed exclusion."""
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


__all__ = ["ALL", "LEVELS", "Cell", "Report", "build_report", "compute", "default_reference", "status_counts"]
