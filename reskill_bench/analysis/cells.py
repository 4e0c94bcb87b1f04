"""The report's numbers as data: a :class:`Cell` per (task, method), the :class:`Report` that holds them, and
the names :mod:`.report` (which computes them), :mod:`.tables` and :mod:`.plots` (which render them) share.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from reskill_bench.analysis import stats
from reskill_bench.analysis.curves import Run, SweepInfo
from reskill_bench.analysis.merge import Source
from reskill_bench.analysis.roles import Roles

ALL = "all"  # the task name of the rows aggregated over tasks
LEVELS = (0.5, 0.8)  # success levels of the steps-to-threshold columns
#: how the ablation table names the rows of the claims' roles (:mod:`.roles`; other rows keep their label)
ROLE_NAMES = {
    "flagship": "ReSkill (full)",
    "residual": "w/o residual policy",
    "prior": "w/o flow prior (HL acts in z: the isotropic N(0, I) skills row)",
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
    claims: list = field(default_factory=list)  # the paper's claims against the sweep (analysis.claims)
    #: dose-response rows, one per level of each severity axis of the sweep (analysis.shift); empty without one
    dose: list = field(default_factory=list)

    @property
    def merged(self) -> bool:
        return bool(self.row_source)

    def cell(self, task: str, label: str) -> Cell:
        return next(c for c in self.cells if c.task == task and c.label == label)

    def complete(self, task: str, label: str) -> list[Run]:
        return [r for r in self.runs if r.task == task and r.label == label and r.status == "complete"]


def default_reference(labels: Sequence[str], roles: Roles) -> str:
    """The reference role's row (SPiRL by default) when the sweep has one, else the spec's first row."""
    return roles.reference if roles.reference in labels else labels[0]


def ablation_labels(info: SweepInfo) -> list[str]:
    """The rows of the ablation table, in the spec's order: the flagship's and the ablations' rows, and every
    row run with one of their base methods (variants of those configurations)."""
    roles = info.roles or Roles()
    bases = {info.methods[label] for role, label in roles.named().items() if role in ROLE_NAMES}
    return [label for label, base in info.methods.items() if base in bases]


def complete_by_cell(runs: Sequence[Run], tasks: Sequence[str],
                     labels: Sequence[str]) -> dict[tuple[str, str], list[Run]]:
    """The complete runs of every (task, row label)."""
    return {(t, m): [r for r in runs if r.task == t and r.label == m and r.status == "complete"]
            for t in tasks for m in labels}


def per_task(by: dict[tuple[str, str], list[Run]], tasks: Sequence[str], label: str, value) -> list[np.ndarray]:
    """``value(run)`` of a row's complete runs, one array per task (the statistics' input)."""
    return [np.array([value(r) for r in by[(t, label)]], dtype=float) for t in tasks]


def evaluated_to(by: dict[tuple[str, str], list[Run]], tasks: Sequence[str], label: str) -> float:
    """The env steps up to which every complete run of a row on ``tasks`` was evaluated (the least last
    evaluation): a run that never reached a level is only known to need more steps than this. NaN without runs."""
    last = [float(r.steps[-1]) for t in tasks for r in by[(t, label)] if r.steps.size]
    return min(last) if last else float("nan")


def drop_nan(arrays: list[np.ndarray]) -> list[np.ndarray]:
    return [a[~np.isnan(a)] for a in arrays]


def status_counts(rep: Report) -> dict[str, int]:
    counts = {"complete": 0, "failed": 0, "damaged": 0, "missing": 0}
    for r in rep.runs:
        counts[r.status] += 1
    return counts


__all__ = ["ALL", "LEVELS", "ROLE_NAMES", "Cell", "Report", "ablation_labels", "complete_by_cell", "default_reference",
           "drop_nan", "evaluated_to", "per_task", "status_counts"]
