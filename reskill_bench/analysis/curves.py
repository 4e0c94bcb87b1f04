"""Reading a sweep's runs and putting their learning curves on one grid.

A results directory is what ``reskill-bench sweep`` writes: ``sweep.yaml`` (the resolved spec) and
``runs/<task>/<label>/seed-<k>/`` holding ``config.json``, ``metrics.csv`` and ``summary.json``. Every trial the
spec names is accounted for as *complete* (summary status ``complete``; its curve is used), *failed*
(status ``failed``, or a run whose files cannot be used; listed with the reason) or *missing* (no run
directory). Nothing is dropped silently. The files are only read, never written.

Alignment rule (:func:`align`): runs evaluate at their own env steps (agents that train in whole rollouts
overshoot ``eval_every`` a little, and runs of different sweeps may use different grids). Curves are put on
the spec's grid ``0, eval_every, 2 eval_every, ..., env_steps`` (``env_steps`` appended if it is not a
multiple) by *linear interpolation* between a run's two neighbouring evaluations (``how="carry"``: the last
evaluation at or before the grid point, step-wise). A grid point before a run's first evaluation or after its
last one is NaN: a curve is never extrapolated.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from reskill_bench.errors import UserError

#: columns every metrics.csv has (runner.py); method-specific columns follow them
REQUIRED_COLUMNS = ("env_steps", "success_rate")
MEANINGFUL_COLUMN = "meaningful_skill_ratio"


@dataclass(frozen=True)
class SweepInfo:
    """The parts of a resolved sweep spec the report needs."""

    name: str
    tasks: list[str]
    methods: dict[str, str]  # row label -> base method name (the label itself when the spec names none)
    seeds: list[int]
    env_steps: int
    eval_every: int
    eval_episodes: int

    def grid(self) -> np.ndarray:
        """The common evaluation grid ``0, eval_every, ..., env_steps``."""
        return evaluation_grid(self.env_steps, self.eval_every)


@dataclass
class Run:
    """One trial of the spec and what is on disk for it."""

    task: str
    label: str
    seed: int
    path: Path
    status: str  # complete | failed | missing
    reason: str = ""  # why failed/missing (the recorded error, or what is wrong with the files)
    steps: np.ndarray = field(default_factory=lambda: np.zeros(0))
    success: np.ndarray = field(default_factory=lambda: np.zeros(0))
    meaningful: float = float("nan")  # last logged meaningful-skill ratio; NaN if the method logs none
    final_success: float = float("nan")


def evaluation_grid(env_steps: int, eval_every: int) -> np.ndarray:
    """``0, eval_every, ..., env_steps`` as floats (``env_steps`` appended when not a multiple)."""
    grid = list(range(0, int(env_steps) + 1, int(eval_every)))
    if grid[-1] != env_steps:
        grid.append(int(env_steps))
    return np.asarray(grid, dtype=float)


def align(steps: np.ndarray, values: np.ndarray, grid: np.ndarray, how: str = "linear") -> np.ndarray:
    """A curve's values on ``grid``, never extrapolated (NaN outside the run's evaluated step range).

    ``how="linear"`` interpolates linearly between the two evaluations around a grid point; ``"carry"``
    takes the last evaluation at or before it (step-wise carry-forward). A grid point equal to an evaluation's
    step gets that evaluation's value either way. Evaluations with a NaN value are ignored; repeated steps
    keep the last row.
    """
    steps = np.asarray(steps, dtype=float)
    values = np.asarray(values, dtype=float)
    grid = np.asarray(grid, dtype=float)
    ok = ~np.isnan(values) & ~np.isnan(steps)
    steps, values = steps[ok], values[ok]
    out = np.full(grid.shape, np.nan)
    if steps.size == 0:
        return out
    order = np.argsort(steps, kind="stable")
    steps, values = steps[order], values[order]
    # repeated steps (a resumed run re-evaluating): the later row wins
    last = np.r_[steps[1:] != steps[:-1], True]
    steps, values = steps[last], values[last]
    inside = (grid >= steps[0]) & (grid <= steps[-1])
    if how == "linear":
        out[inside] = np.interp(grid[inside], steps, values)
    elif how == "carry":
        idx = np.searchsorted(steps, grid[inside], side="right") - 1
        out[inside] = values[idx]
    else:
        raise ValueError(f"unknown alignment {how!r} (linear, carry)")
    return out


# -------------------------------------------------------------------------------------------------
# Loading
# -------------------------------------------------------------------------------------------------
def load_sweep_info(results_dir: Path) -> SweepInfo:
    """Read ``results_dir/sweep.yaml`` (safely); a missing or malformed file is a :class:`UserError`."""
    path = Path(results_dir) / "sweep.yaml"
    if not Path(results_dir).is_dir():
        raise UserError(f"{results_dir}: no such results directory")
    if not path.is_file():
        raise UserError(f"{path}: not found (a sweep's results directory holds sweep.yaml and runs/)")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise UserError(f"{path}: not valid YAML: {getattr(exc, 'problem', exc)}") from None
    if not isinstance(raw, dict):
        raise UserError(f"{path}: a sweep spec is a mapping (name, tasks, methods, seeds, budget)")
    try:
        tasks = raw["tasks"]
        methods_raw = raw["methods"]
        budget = raw["budget"]
        if not (isinstance(tasks, list) and tasks and all(isinstance(t, str) for t in tasks)):
            raise ValueError("tasks: a non-empty list of task names")
        if not (isinstance(methods_raw, dict) and methods_raw):
            raise ValueError("methods: a non-empty mapping of row labels")
        methods = {}
        for label, entry in methods_raw.items():
            base = (entry or {}).get("method") if isinstance(entry, dict) or entry is None else None
            methods[str(label)] = str(base or label)
        seeds = raw.get("seeds", 1)
        seeds = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
        env_steps, eval_every = int(budget["env_steps"]), int(budget["eval_every"])
        if env_steps <= 0 or eval_every <= 0:
            raise ValueError("budget.env_steps and budget.eval_every must be > 0")
        info = SweepInfo(name=str(raw.get("name", Path(results_dir).name)), tasks=[str(t) for t in tasks],
                         methods=methods, seeds=seeds, env_steps=env_steps, eval_every=eval_every,
                         eval_episodes=int(budget.get("eval_episodes", 0)))
    except KeyError as exc:
        raise UserError(f"{path}: missing key {exc.args[0]!r}") from None
    except (TypeError, ValueError) as exc:
        raise UserError(f"{path}: {exc}") from None
    return info


def read_metrics(path: Path):
    """A run's ``metrics.csv`` as a pandas DataFrame sorted by env steps.

    Raises :class:`UserError` naming the file when it cannot be parsed, lacks ``env_steps`` or
    ``success_rate``, has no rows, or holds non-numeric or out-of-range values there.
    """
    import pandas as pd

    try:
        df = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: malformed metrics file ({str(exc).strip().splitlines()[0]})") from None
    missing = [c for c in REQUIRED_COLUMNS if c not in df.columns]
    if missing:
        raise UserError(f"{path}: malformed metrics file: missing column(s) {', '.join(missing)} "
                        f"(has: {', '.join(map(str, df.columns))})")
    if df.empty:
        raise UserError(f"{path}: malformed metrics file: no evaluation rows")
    for col in (*REQUIRED_COLUMNS, *([MEANINGFUL_COLUMN] if MEANINGFUL_COLUMN in df.columns else [])):
        values = pd.to_numeric(df[col], errors="coerce")
        bad = values.isna() & df[col].notna()
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0]) + 2  # +1 header, +1 one-based
            raise UserError(f"{path}: malformed metrics file: non-numeric {col} {df[col].iloc[row - 2]!r} "
                            f"at line {row}")
        df[col] = values
    if df["env_steps"].isna().any() or (df["env_steps"] < 0).any():
        raise UserError(f"{path}: malformed metrics file: env_steps must be present and >= 0 on every row")
    sr = df["success_rate"].dropna()
    if ((sr < 0) | (sr > 1)).any():
        raise UserError(f"{path}: malformed metrics file: success_rate outside [0, 1]")
    return df.sort_values("env_steps", kind="stable").reset_index(drop=True)


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        obj = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return obj if isinstance(obj, dict) else None


def load_run(results_dir: Path, task: str, label: str, seed: int) -> Run:
    """What is on disk for one trial of the spec (see the module docstring for the three statuses).

    A complete run whose ``metrics.csv`` is malformed raises :class:`UserError` naming the file: a report
    built on it would be wrong, and a complete run should never have one.
    """
    rel = Path("runs") / task / label / f"seed-{seed}"
    path = Path(results_dir) / rel
    run = Run(task, label, seed, rel, "missing")
    if not path.is_dir():
        run.reason = "no run directory"
        return run
    summary = _read_json(path / "summary.json")
    if summary is None:
        run.status = "missing"
        run.reason = "no readable summary.json (not finished, or still running)"
        return run
    status = summary.get("status")
    if status != "complete":
        run.status = "failed"
        err = str(summary.get("error") or f"status {status!r}").strip().splitlines()
        run.reason = err[0][:200] if err else f"status {status!r}"
        return run
    metrics = path / "metrics.csv"
    if not metrics.is_file():
        raise UserError(f"{metrics}: metrics file missing for a run marked complete")
    df = read_metrics(metrics)
    run.status = "complete"
    run.steps = df["env_steps"].to_numpy(dtype=float)
    run.success = df["success_rate"].to_numpy(dtype=float)
    last = df["success_rate"].dropna()
    run.final_success = float(last.iloc[-1]) if len(last) else float("nan")
    if MEANINGFUL_COLUMN in df.columns:
        # The agent counts skills begun in its first `meaningful_steps` env steps, so the last logged value is
        # the ratio over that early window (it stops changing afterwards).
        m = df[MEANINGFUL_COLUMN].dropna()
        run.meaningful = float(m.iloc[-1]) if len(m) else float("nan")
    elif isinstance(summary.get(MEANINGFUL_COLUMN), (int, float)):
        run.meaningful = float(summary[MEANINGFUL_COLUMN])
    if math.isnan(run.final_success):
        raise UserError(f"{metrics}: malformed metrics file: no success_rate value")
    return run


def load_runs(results_dir: Path, info: SweepInfo | None = None) -> tuple[SweepInfo, list[Run]]:
    """Every trial of the spec in spec order (task, then method row, then seed), each with its status."""
    results_dir = Path(results_dir)
    info = info or load_sweep_info(results_dir)
    runs = [load_run(results_dir, task, label, seed)
            for task in info.tasks for label in info.methods for seed in info.seeds]
    return info, runs


def extra_run_dirs(results_dir: Path, info: SweepInfo) -> list[str]:
    """Run directories on disk that the spec does not name (another spec's trials): listed, not used."""
    known = {f"{t}/{m}/seed-{s}" for t in info.tasks for m in info.methods for s in info.seeds}
    root = Path(results_dir) / "runs"
    found = []
    if root.is_dir():
        for p in sorted(root.glob("*/*/seed-*")):
            rel = p.relative_to(root).as_posix()
            if p.is_dir() and rel not in known:
                found.append(f"runs/{rel}")
    return found


__all__ = ["MEANINGFUL_COLUMN", "Run", "SweepInfo", "align", "evaluation_grid", "extra_run_dirs",
           "load_run", "load_runs", "load_sweep_info", "read_metrics"]
