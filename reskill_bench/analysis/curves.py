"""Reading a sweep's runs and putting their learning curves on one grid.

A results directory is what ``reskill-bench sweep`` writes: ``sweep.yaml`` (the resolved spec) and
``runs/<task>/<label>/seed-<k>/`` holding ``config.json``, ``metrics.csv`` and ``summary.json``. Every trial the
spec names is accounted for as *complete* (summary status ``complete``, files consistent; its curve is
used), *failed* (status ``failed``; listed with the recorded error), *damaged* (files that contradict each
other or cannot be read: a garbage ``summary.json`` or ``config.json`` (JSON nested deeper than
:data:`reskill_bench.io.MAX_JSON_DEPTH` levels included), a ``metrics.csv`` cut short of what
``summary.json`` says, env steps that are not finite or that run past the budget by more than
:func:`overshoot_allowance`, a config of another spec; listed with the file and what is wrong) or *missing*
(no run directory, or no ``summary.json`` yet). Nothing is dropped silently. The files are only read, never
written.

Alignment rule (:func:`align`): runs evaluate at their own env steps (agents that train in whole rollouts
overshoot ``eval_every`` a little, and runs of different sweeps may use different grids). Curves are put on
the spec's grid ``0, eval_every, 2 eval_every, ..., env_steps`` (``env_steps`` appended if it is not a
multiple) by *linear interpolation* between a run's two neighbouring evaluations (``how="carry"``: the last
evaluation at or before the grid point, step-wise). A grid point before a run's first evaluation or after its
last one is NaN: a curve is never extrapolated.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from reskill_bench.analysis.roles import Roles, default_roles, parse_roles
from reskill_bench.errors import UserError
from reskill_bench.io import loads_json

#: why a trial with no directory under runs/ is missing
NO_RUN_DIR = "no run directory"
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
    #: which rows the claims are about: the spec's ``claims:`` section, else from the base methods
    #: (:func:`~reskill_bench.analysis.roles.default_roles`, which ``None`` stands for)
    roles: Roles | None = None

    def __post_init__(self) -> None:
        if self.roles is None:
            object.__setattr__(self, "roles", default_roles(self.methods))

    def grid(self) -> np.ndarray:
        """The common evaluation grid ``0, eval_every, ..., env_steps``."""
        return evaluation_grid(self.env_steps, self.eval_every)


@dataclass
class Run:
    """One trial of the spec and what is on disk for it."""

    task: str
    label: str
    seed: int
    path: Path  # relative to its results directory
    status: str  # complete | failed | damaged | missing
    reason: str = ""  # why failed/damaged/missing (the recorded error, or which file is wrong and how)
    steps: np.ndarray = field(default_factory=lambda: np.zeros(0))
    success: np.ndarray = field(default_factory=lambda: np.zeros(0))
    meaningful: float = float("nan")  # last logged meaningful-skill ratio; NaN if the method logs none
    final_success: float = float("nan")
    #: what defines how the run was measured (budget and evaluation from config.json, simulator and
    #: harness versions from provenance.json): compared across directories by a merged report
    protocol: dict[str, Any] = field(default_factory=dict)
    source: str = ""  # the results directory it was read from, as given (shown when several are merged)
    commit: str = ""  # the harness's git commit the run was made at (provenance.json), shown when merged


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
#: bounds on what a spec may ask the report for (beyond them a hostile spec would exhaust memory)
MAX_SEEDS = 100_000
MAX_GRID_POINTS = 100_000


def _safe_name(kind: str, name: Any) -> str:
    """A task or row label, which names a directory under runs/: a non-empty string with no path syntax."""
    if not isinstance(name, str) or not name or name in (".", "..") or "/" in name or "\\" in name \
            or "\0" in name:
        raise ValueError(f"{kind}: {name!r} is not a usable directory name")
    return name


def _int(key: str, v: Any, lo: int = 1, hi: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo or (hi is not None and v > hi):
        rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ValueError(f"{key}: must be an integer {rng}, got {v!r}")
    return v


def _seeds(raw: Any) -> list[int]:
    if isinstance(raw, list):
        seeds = [_int("seeds", s, 0, 2**32 - 1) for s in raw]
        if not seeds or len(set(seeds)) != len(seeds):
            raise ValueError("seeds: a non-empty list of distinct seeds")
        return seeds
    return list(range(_int("seeds", raw, 1, MAX_SEEDS)))


def load_sweep_info(results_dir: Path) -> SweepInfo:
    """Read ``results_dir/sweep.yaml`` (safely); a missing or malformed file is a :class:`UserError`."""
    path = Path(results_dir) / "sweep.yaml"
    if not Path(results_dir).is_dir():
        what = "not a directory" if Path(results_dir).exists() else "no such results directory"
        raise UserError(f"{results_dir}: {what}")
    if not path.is_file():
        raise UserError(f"{path}: not found (a sweep's results directory holds sweep.yaml and runs/)")
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise UserError(f"{path}: not valid YAML: {getattr(exc, 'problem', exc)}") from None
    except RecursionError:
        raise UserError(f"{path}: nested too deeply to be a sweep spec") from None
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a UTF-8 text file") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if not isinstance(raw, dict):
        raise UserError(f"{path}: a sweep spec is a mapping (name, tasks, methods, seeds, budget)")
    try:
        tasks = raw["tasks"]
        methods_raw = raw["methods"]
        budget = raw["budget"]
        if not (isinstance(tasks, list) and tasks):
            raise ValueError("tasks: a non-empty list of task names")
        tasks = [_safe_name("tasks", t) for t in tasks]
        if len(set(tasks)) != len(tasks):
            raise ValueError("tasks: a task is named twice")
        if not (isinstance(methods_raw, dict) and methods_raw):
            raise ValueError("methods: a non-empty mapping of row labels")
        methods = {}
        for label, entry in methods_raw.items():
            base = (entry or {}).get("method") if isinstance(entry, dict) or entry is None else None
            methods[_safe_name("methods", label)] = str(base or label)
        if not isinstance(budget, dict):
            raise ValueError("budget: a mapping (env_steps, eval_every, eval_episodes)")
        env_steps = _int("budget.env_steps", budget["env_steps"])
        eval_every = _int("budget.eval_every", budget["eval_every"])
        if env_steps // eval_every > MAX_GRID_POINTS:
            raise ValueError(f"budget: env_steps / eval_every above {MAX_GRID_POINTS} evaluations")
        roles = None if raw.get("claims") is None else parse_roles(raw["claims"], methods)
        info = SweepInfo(name=str(raw.get("name", Path(results_dir).name)), tasks=tasks, methods=methods,
                         seeds=_seeds(raw.get("seeds", 1)), env_steps=env_steps, eval_every=eval_every,
                         eval_episodes=_int("budget.eval_episodes", budget.get("eval_episodes", 0), 0), roles=roles)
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
    steps = df["env_steps"].to_numpy(dtype=float)
    if not (np.isfinite(steps) & (steps >= 0)).all():
        raise UserError(f"{path}: malformed metrics file: env_steps must be present, finite and >= 0 on every row")
    sr = df["success_rate"].dropna()
    if ((sr < 0) | (sr > 1)).any():
        raise UserError(f"{path}: malformed metrics file: success_rate outside [0, 1]")
    return df.sort_values("env_steps", kind="stable").reset_index(drop=True)


def _read_json(path: Path) -> tuple[dict[str, Any] | None, str]:
    """``(object, problem)``: the parsed JSON object and ``""``, or ``None`` and ``"missing"`` when the file
    is absent, or ``None`` and what is wrong with it."""
    try:
        text = path.read_bytes()
    except FileNotFoundError:
        return None, "missing"
    except OSError as exc:
        return None, f"unreadable ({exc.strerror or exc})"
    try:
        obj = loads_json(text)
    except (ValueError, UnicodeDecodeError) as exc:
        return None, f"not valid JSON ({str(exc).splitlines()[0][:80]})"
    if not isinstance(obj, dict):
        return None, f"not a JSON object (a {type(obj).__name__})"
    return obj, ""


#: config.json fields that define how a run was measured, and provenance.json versions that define the
#: simulator and the harness (its evaluation rule); a merged report refuses runs that differ in any of them
PROTOCOL_CONFIG_KEYS = ("env_steps", "eval_every", "eval_episodes", "task_version", "task_spec_hash")
PROTOCOL_VERSIONS = ("reskill-bench", "mujoco", "gymnasium-robotics")


def _protocol(config: dict[str, Any], provenance: dict[str, Any]) -> dict[str, Any]:
    proto = {k: config[k] for k in PROTOCOL_CONFIG_KEYS if k in config}
    versions = provenance.get("versions")
    if isinstance(versions, dict):
        proto.update({f"{k} version": versions[k] for k in PROTOCOL_VERSIONS if k in versions})
    return proto


#: config.json fields every run records (the runner writes them before training starts)
IDENTITY_KEYS = ("task", "method", "seed")


def _config_mismatch(config: dict[str, Any], expect: dict[str, Any]) -> str:
    """The first field where a run's config.json contradicts the spec ("" if none): a run of another spec.
    The identity fields must be there; a budget field is compared where the config records it."""
    for key, want in expect.items():
        if key not in config:
            if key in IDENTITY_KEYS:
                return f"no {key!r} field"
            continue
        if config[key] != want or isinstance(config[key], bool) != isinstance(want, bool):
            return f"{key} {config[key]!r}, the spec says {want!r} (a run of another spec)"
    return ""


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _summary_mismatch(df, summary: dict[str, Any]) -> str:
    """Where metrics.csv disagrees with what summary.json says of the finished run ("" if nowhere)."""
    n = summary.get("evaluations")
    if _number(n) and len(df) != n:
        return f"{len(df)} evaluation rows, summary.json says {n:g} (cut short or overwritten)"
    steps = summary.get("env_steps")
    if _number(steps) and float(df["env_steps"].iloc[-1]) != float(steps):
        return f"last evaluation at {df['env_steps'].iloc[-1]:g} env steps, summary.json says {steps:g}"
    final = summary.get("final_success_rate")
    last = df["success_rate"].dropna()
    if _number(final) and len(last) and abs(float(last.iloc[-1]) - float(final)) > 1e-9:
        return f"last success rate {last.iloc[-1]:g}, summary.json says {final:g}"
    return ""


def _positive_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v > 0


def overshoot_allowance(config: dict[str, Any], eval_every: int) -> int:
    """How far past its budget a complete run may have trained: one rollout of its method (``n_steps`` times
    ``n_envs``, 1 if absent, from config.json's ``method_config``, where the method has them: PPO trains
    in whole rollouts) or one evaluation interval, whichever is larger."""
    method = config.get("method_config")
    rollout = 0
    if isinstance(method, dict) and _positive_int(method.get("n_steps")):
        envs = method.get("n_envs")
        rollout = method["n_steps"] * (envs if _positive_int(envs) else 1)
    return max(rollout, eval_every)


def _over_budget(df, config: dict[str, Any], expect: dict[str, Any]) -> str:
    """Why a run trained too long for its budget (the spec's, else its config's), "" if it did not."""
    budget = expect.get("env_steps", config.get("env_steps"))
    every = expect.get("eval_every", config.get("eval_every"))
    if not _positive_int(budget):
        return ""
    allowance = overshoot_allowance(config, every if _positive_int(every) else 0)
    last = float(df["env_steps"].iloc[-1])  # finite: read_metrics refuses anything else
    if last <= budget + allowance:
        return ""
    return (f"last evaluation at {int(last)} env steps, past the budget of {budget} by more than one rollout "
            f"or evaluation interval ({allowance}): not a run of this budget")


def load_run(results_dir: Path, task: str, label: str, seed: int,
             expect: dict[str, Any] | None = None) -> Run:
    """What is on disk for one trial of the spec (see the module docstring for the four statuses).

    ``expect`` holds config.json fields the spec fixes (task, seed, base method, budget); a run whose config
    says otherwise is damaged. Nothing here raises for a run's own files: every problem is the run's
    ``reason``, naming the file.
    """
    rel = Path("runs") / task / label / f"seed-{seed}"
    path = Path(results_dir) / rel
    run = Run(task, label, seed, rel, "missing")
    if not path.is_dir():
        run.reason = NO_RUN_DIR
        return run

    def damaged(reason: str) -> Run:
        run.status, run.reason = "damaged", reason
        return run

    config, config_problem = _read_json(path / "config.json")
    summary, summary_problem = _read_json(path / "summary.json")
    if summary_problem == "missing":
        if config_problem not in ("", "missing"):
            return damaged(f"config.json: {config_problem}")
        run.reason = "no summary.json (not finished, or still running)"
        return run
    if summary_problem:
        return damaged(f"summary.json: {summary_problem}")
    if config_problem:
        return damaged(f"config.json: {config_problem}")
    mismatch = _config_mismatch(config, expect or {})
    if mismatch:
        return damaged(f"config.json: {mismatch}")
    provenance = _read_json(path / "provenance.json")[0] or {}
    run.protocol = _protocol(config, provenance)
    run.commit = str(provenance.get("git_commit") or "")[:12]
    status = summary.get("status")
    if status != "complete":
        run.status = "failed"
        err = str(summary.get("error") or f"status {status!r}").strip().splitlines()
        run.reason = err[0][:200] if err else f"status {status!r}"
        return run
    metrics = path / "metrics.csv"
    if not metrics.is_file():
        return damaged("metrics.csv: missing for a run marked complete")
    try:
        df = read_metrics(metrics)
    except UserError as exc:
        return damaged(f"metrics.csv: {str(exc).removeprefix(f'{metrics}: ')}")
    last = df["success_rate"].dropna()
    if not len(last):
        return damaged("metrics.csv: malformed metrics file: no success_rate value")
    mismatch = _summary_mismatch(df, summary) or _over_budget(df, config, expect or {})
    if mismatch:
        return damaged(f"metrics.csv: {mismatch}")
    run.status = "complete"
    run.steps = df["env_steps"].to_numpy(dtype=float)
    run.success = df["success_rate"].to_numpy(dtype=float)
    run.final_success = float(last.iloc[-1])
    if MEANINGFUL_COLUMN in df.columns:
        # The agent counts skills begun in its first `meaningful_steps` env steps, so the last logged value is
        # the ratio over that early window (it stops changing afterwards).
        m = df[MEANINGFUL_COLUMN].dropna()
        run.meaningful = float(m.iloc[-1]) if len(m) else float("nan")
    elif _number(summary.get(MEANINGFUL_COLUMN)):
        run.meaningful = float(summary[MEANINGFUL_COLUMN])
    return run


def spec_fields(info: SweepInfo, task: str, label: str, seed: int) -> dict[str, Any]:
    """The config.json fields a trial of the spec must have (the budget only where the spec states it)."""
    expect = {"task": task, "seed": seed, "method": info.methods[label], "env_steps": info.env_steps,
              "eval_every": info.eval_every}
    if info.eval_episodes:
        expect["eval_episodes"] = info.eval_episodes
    return expect


def load_runs(results_dir: Path, info: SweepInfo | None = None) -> tuple[SweepInfo, list[Run]]:
    """Every trial of the spec in spec order (task, then method row, then seed), each with its status."""
    results_dir = Path(results_dir)
    info = info or load_sweep_info(results_dir)
    runs = [load_run(results_dir, task, label, seed, spec_fields(info, task, label, seed))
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


__all__ = ["MEANINGFUL_COLUMN", "NO_RUN_DIR", "PROTOCOL_CONFIG_KEYS", "PROTOCOL_VERSIONS", "Run", "SweepInfo",
           "align", "evaluation_grid", "extra_run_dirs", "load_run", "load_runs", "load_sweep_info",
           "overshoot_allowance", "read_metrics", "spec_fields"]
