"""The report's plots (PNG and PDF, matplotlib's Agg backend), byte-reproducible.

Reproducibility: fixed style, fonts and sizes (an ``rc_context``, so the user's matplotlibrc does not leak in),
the seeded bootstrap for every band and error bar, and no timestamps in the files (PNG ``Software`` and PDF
``CreationDate`` metadata removed).
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from reskill_bench.analysis import stats
from reskill_bench.analysis.curves import align
from reskill_bench.analysis.cells import ALL, LEVELS, Report, ablation_labels
from reskill_bench.analysis.shift import axes_of

STYLE = {
    "font.family": "DejaVu Sans",  # ships with matplotlib: the same glyphs on every machine
    "font.size": 8,
    "axes.titlesize": 9,
    "axes.labelsize": 8,
    "legend.fontsize": 7,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "figure.dpi": 100,
    "savefig.dpi": 150,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "pdf.compression": 6,
    "svg.hashsalt": "reskill-bench",
    "path.simplify": True,
}
COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
          "#17becf"]


def _render(fig, name: str) -> dict[str, bytes]:
    """``plots/<name>.png`` and ``.pdf`` as bytes, with no timestamp or software version in either."""
    out = {}
    for ext, meta in (("png", {"Software": None}), ("pdf", {"CreationDate": None, "Producer": None})):
        buf = io.BytesIO()
        fig.savefig(buf, format=ext, metadata=meta, bbox_inches="tight", pad_inches=0.05)
        out[f"plots/{name}.{ext}"] = buf.getvalue()
    return out


def _color(rep: Report, label: str) -> str:
    return COLORS[list(rep.info.methods).index(label) % len(COLORS)]


def success_curves(rep: Report, plt, reps: int, seed: int):
    """One panel per task: each method's IQM success over the aligned grid, with its bootstrap 95 % band."""
    tasks = rep.info.tasks
    ncols = min(len(tasks), 2)
    nrows = math.ceil(len(tasks) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.0 * nrows), squeeze=False)
    grid = rep.grid
    for i, task in enumerate(tasks):
        ax = axes[i // ncols][i % ncols]
        for label in rep.info.methods:
            runs = rep.complete(task, label)
            if not runs:
                continue
            if all(len(r.steps) == 1 for r in runs):
                # evaluation-only methods (scripted) have one evaluation: a level, drawn across the grid
                e = stats.iqm_ci([np.array([r.success[0] for r in runs])], reps=reps, seed=seed)
                ax.axhline(e.value, color=_color(rep, label), lw=1.5, ls="--",
                           label=f"{label} (n={len(runs)}, evaluation only)")
                continue
            curves = np.stack([align(r.steps, r.success, grid) for r in runs])  # (runs, grid)
            mid, lo, hi = (np.full(grid.size, np.nan) for _ in range(3))
            for j in range(grid.size):
                col = curves[:, j][~np.isnan(curves[:, j])]
                if col.size:
                    e = stats.iqm_ci([col], reps=reps, seed=seed)
                    mid[j], lo[j], hi[j] = e.value, e.lo, e.hi
            color = _color(rep, label)
            ax.plot(grid, mid, color=color, lw=1.5, label=f"{label} (n={len(runs)})")
            ax.fill_between(grid, lo, hi, color=color, alpha=0.2, lw=0)
        ax.set_title(task)
        ax.set_xlabel("env steps")
        ax.set_ylabel("success rate (IQM, 95 % CI)")
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlim(grid[0], grid[-1])
        ax.legend(loc="best", frameon=False)
    for k in range(len(tasks), nrows * ncols):
        axes[k // ncols][k % ncols].axis("off")
    fig.tight_layout()
    return fig


def sample_efficiency(rep: Report, plt):
    """Bars: median steps to 50 % and 80 % success over all tasks, with CIs; censored medians are drawn at
    the budget, hatched and labelled 'not reached'."""
    labels = list(rep.info.methods)
    budget = float(rep.info.env_steps)
    fig, ax = plt.subplots(figsize=(max(4.0, 0.9 * len(labels) + 1.5), 3.0))
    width = 0.8 / len(LEVELS)
    x = np.arange(len(labels))
    for k, lv in enumerate(LEVELS):
        pos = x - 0.4 + width * (k + 0.5)
        for i, label in enumerate(labels):
            c = rep.cell(ALL, label)
            e = c.steps[lv]
            if math.isnan(e.value):
                continue
            censored = math.isinf(e.value)
            v = budget if censored else e.value
            ax.bar(pos[i], v, width * 0.9, color=_color(rep, label), alpha=0.45 if k == 0 else 0.9,
                   hatch="//" if censored else None, edgecolor="black", lw=0.5)
            if censored:
                ax.text(pos[i], v, "not\nreached", ha="center", va="bottom", fontsize=6)
            else:
                lo, hi = e.lo, min(e.hi, budget * 1.05)
                ax.errorbar(pos[i], v, yerr=[[v - lo], [hi - v]], color="black", lw=0.8, capsize=2)
            kk, nn = c.reached[lv]
            ax.text(pos[i], 0, f"{kk}/{nn}", ha="center", va="bottom", fontsize=6)
    ax.set_xticks(x)
    ax.set_xticklabels(labels, rotation=20, ha="right")
    ax.set_ylabel("env steps to success level\n(median over tasks of per-task medians, 95 % CI)")
    ax.set_ylim(0, budget * 1.35)
    ax.set_title(f"Sample efficiency, all tasks (hatched: not reached in {budget:.0f} steps)")
    from matplotlib.patches import Patch

    handles = [Patch(facecolor="grey", alpha=0.45 if k == 0 else 0.9, edgecolor="black", lw=0.5,
                     label=f"to {lv * 100:.0f} % success") for k, lv in enumerate(LEVELS)]
    ax.legend(handles=handles, frameon=False, loc="upper left", ncols=len(LEVELS))
    fig.tight_layout()
    return fig


def meaningful_skills(rep: Report, plt):
    """Bars: the early-training meaningful-skill ratio per method that logs it (IQM over all runs, CI)."""
    labels = [m for m in rep.info.methods if rep.cell(ALL, m).meaningful is not None]
    if not labels:
        return None
    fig, ax = plt.subplots(figsize=(max(3.5, 0.9 * len(labels) + 1.5), 3.0))
    for i, label in enumerate(labels):
        e = rep.cell(ALL, label).meaningful
        ax.bar(i, e.value, 0.6, color=_color(rep, label), edgecolor="black", lw=0.5)
        ax.errorbar(i, e.value, yerr=[[e.value - e.lo], [e.hi - e.value]], color="black", lw=0.8, capsize=3)
        ax.text(i, e.hi + 0.02, f"{e.value:.2f}", ha="center", va="bottom", fontsize=7)
    ax.set_xticks(range(len(labels)))
    ax.set_xticklabels(labels, rotation=20, ha="right")
    ax.set_ylim(0, 1.1)
    ax.set_ylabel("meaningful-skill ratio (IQM, 95 % CI)")
    ax.set_title("Skills that move the object, early in training")
    fig.tight_layout()
    return fig


def reskill_label(rep: Report) -> str | None:
    """The row the probability-of-improvement plot is about: the flagship's (:mod:`.roles`) if the sweep has
    one, else the first row of the ablation table."""
    if rep.info.roles.flagship is not None:
        return rep.info.roles.flagship
    return next(iter(ablation_labels(rep.info)), None)


def improvement(rep: Report, plt, reps: int, seed: int):
    """P(ReSkill > other) on final success, averaged over tasks, with its CI, for each other method."""
    me = reskill_label(rep)
    others = [m for m in rep.info.methods if m != me]
    if me is None or not others:
        return None

    def finals(label):
        return [np.array([r.final_success for r in rep.complete(t, label)]) for t in rep.info.tasks]

    fig, ax = plt.subplots(figsize=(4.5, 0.45 * len(others) + 1.2))
    for i, other in enumerate(others):
        e = stats.probability_of_improvement_ci(finals(me), finals(other), reps=reps, seed=seed)
        if math.isnan(e.value):
            continue
        ax.plot([e.lo, e.hi], [i, i], color=_color(rep, other), lw=6, alpha=0.5, solid_capstyle="butt")
        ax.plot([e.value], [i], "|", color="black", ms=10, mew=1.5)
        ha = "right" if e.value > 0.85 else "left" if e.value < 0.15 else "center"  # keep it inside the axes
        ax.text(e.value, i + 0.3, f"{e.value:.2f} [{e.lo:.2f}, {e.hi:.2f}]", ha=ha, va="bottom", fontsize=6)
    ax.axvline(0.5, color="grey", ls="--", lw=0.8)
    ax.set_yticks(range(len(others)))
    ax.set_yticklabels(others)
    ax.set_ylim(len(others) - 0.3, -0.6)  # first method on top
    ax.set_xlim(-0.03, 1.03)
    ax.set_xlabel(f"P({me} > method), final success (95 % CI)")
    ax.set_title("Probability of improvement")
    fig.tight_layout()
    return fig


def _log_x(values: list[float]) -> bool:
    """A log-scaled x axis for levels that are all positive and span a factor of 4 or more."""
    return min(values) > 0 and max(values) / min(values) >= 4


def _dodge(xs: list[float], k: int, count: int, log: bool) -> list[float]:
    """The levels of the k-th of ``count`` methods nudged sideways (1.2 % of the axis' span a step, on its
    scale), so that equal results do not hide one another's error bars."""
    step = 0.012 * (k - (count - 1) / 2)
    if log:
        return [x * (max(xs) / min(xs)) ** step for x in xs]
    return [x + step * ((max(xs) - min(xs)) or 1.0) for x in xs]


def shift(rep: Report, plt):
    """Dose-response (:mod:`.shift`): a column per severity axis; on top each method's final-success IQM
    with its 95 % CI at every level (the demonstrator dashed, the oracle dotted, where levels.json gives
    them), below P(ReSkill > no-residual) with its CI against 0.5 (when the sweep has both rows)."""
    axes = axes_of(rep.dose)
    if not axes:
        return None
    paired = any(r.improvement is not None for r in rep.dose)
    nrows = 2 if paired else 1
    fig, panels = plt.subplots(nrows, len(axes), figsize=(4.2 * len(axes), 3.0 * nrows), squeeze=False)
    for j, (base, param, rows) in enumerate(axes):
        rows = sorted(rows, key=lambda r: r.value)  # lines join the levels in the parameter's order
        xs = [r.value for r in rows]
        top = panels[0][j]
        drawn = [m for m in rep.info.methods if any(r.n.get(m) for r in rows)]
        for k, label in enumerate(drawn):
            pts = [(x, r.final[label]) for x, r in zip(_dodge(xs, k, len(drawn), _log_x(xs)), rows) if r.n.get(label)]
            x, e = [p[0] for p in pts], [p[1] for p in pts]
            y = np.array([v.value for v in e])
            yerr = np.array([[v.value - v.lo for v in e], [v.hi - v.value for v in e]])
            top.errorbar(x, y, yerr=yerr, color=_color(rep, label), lw=1.5, marker="o", ms=3, capsize=2,
                         label=label)
        for what, ls, marker in (("demonstrator", "--", "x"), ("oracle", ":", "+")):
            # NaN where a level was not measured (or no skill model applies): the line breaks there, never
            # bridging a level it knows nothing about
            ys = [math.nan if r.level is None or getattr(r.level, what) is None else getattr(r.level, what)
                  for r in rows]
            if not all(math.isnan(v) for v in ys):
                top.plot(xs, ys, color="black", lw=1.0, ls=ls, marker=marker, ms=4, label=what)
        top.set_title(f"{base}: {param}")
        top.set_ylabel("final success (IQM, 95 % CI)")
        top.set_ylim(-0.02, 1.02)
        if top.get_legend_handles_labels()[0]:
            top.legend(loc="best", frameon=False)
        column = [top]
        if paired:
            bottom = panels[1][j]
            pts = [(r.value, r.improvement) for r in rows if r.improvement is not None
                   and not math.isnan(r.improvement.value)]
            pair = next((r.pair for r in rows if r.pair), None)
            if pts:
                y = np.array([p[1].value for p in pts])
                yerr = np.array([[p[1].value - p[1].lo for p in pts], [p[1].hi - p[1].value for p in pts]])
                color = _color(rep, pair[0])
                bottom.errorbar([p[0] for p in pts], y, yerr=yerr, color=color, lw=1.5, marker="o", ms=3, capsize=2)
            bottom.axhline(0.5, color="grey", ls="--", lw=0.8)
            bottom.set_ylim(-0.03, 1.03)
            who = f"P({pair[0]} > {pair[1]})" if pair else "P(ReSkill > no residual)"
            bottom.set_ylabel(f"{who}\nfinal success (95 % CI)")
            column.append(bottom)
        for ax in column:
            if _log_x(xs):
                ax.set_xscale("log")
            ax.set_xticks(xs, labels=[f"{v:g}" for v in xs])
            ax.minorticks_off()
            ax.set_xlabel(param)
        for ax in column[1:]:  # the same levels line up in both rows, even where a level has no P yet
            ax.set_xlim(top.get_xlim())
    fig.tight_layout()
    return fig


def plot_files(rep: Report, *, reps: int = stats.DEFAULT_REPS, seed: int = stats.DEFAULT_SEED) -> dict[str, bytes]:
    """Every plot as PNG and PDF bytes by path (``plots/<name>.<ext>``); a plot with nothing to show is left
    out. Each figure is closed as soon as it is rendered, so only one is in memory at a time."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    files: dict[str, bytes] = {}
    base = {k: v for k, v in matplotlib.rcParamsDefault.items() if k != "backend"}
    with matplotlib.rc_context(rc={**base, **STYLE}):
        for name, make in (("success_curves", lambda: success_curves(rep, plt, reps, seed)),
                           ("sample_efficiency", lambda: sample_efficiency(rep, plt)),
                           ("meaningful_skills", lambda: meaningful_skills(rep, plt)),
                           ("probability_of_improvement", lambda: improvement(rep, plt, reps, seed)),
                           ("shift", lambda: shift(rep, plt))):
            fig = make()
            if fig is None:
                continue
            try:
                files.update(_render(fig, name))
            finally:
                plt.close(fig)
    return files


def write_plots(rep: Report, out: Path, *, reps: int = stats.DEFAULT_REPS,
                seed: int = stats.DEFAULT_SEED) -> list[Path]:
    """Every plot under ``out/plots`` as PNG and PDF, all or none (:func:`plot_files`, then written)."""
    from reskill_bench.analysis.outputs import write_outputs

    return write_outputs(Path(out), plot_files(rep, reps=reps, seed=seed))


__all__ = ["STYLE", "plot_files", "write_plots"]
