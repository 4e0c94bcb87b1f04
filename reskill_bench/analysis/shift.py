"""Dose-response: how each method's final success changes along a severity axis of the sweep.

A sweep may run one base task at several levels of one shift parameter (variants ``BASE@PARAM=VALUE``,
:mod:`reskill_bench.tasks.registry`): :func:`severity_axes` finds those axes in the spec's task list and
:func:`dose_response` gives, per axis and level, every method's final-success IQM with its CI (as the main
table computes it), and P(ReSkill > ReSkill without its residual policy) with the verdict of the residual
claim (:func:`reskill_bench.analysis.claims.improvement_verdict`) where the sweep has both rows (the
flagship and residual roles of :mod:`.roles`). The rows are
rendered as ``tables/shift.{md,csv}`` (:mod:`.tables`) and ``plots/shift.png`` (:mod:`.plots`).

What the demonstrator and the skill model's oracle achieve at each level is measured apart (not by the
sweep) and written to ``<results_dir>/levels.json`` (format :data:`LEVELS_FORMAT`); :func:`read_levels`
reads it, refusing a damaged file with one :class:`~reskill_bench.errors.UserError` line.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from reskill_bench.analysis import stats
from reskill_bench.analysis.cells import complete_by_cell, drop_nan, per_task
from reskill_bench.analysis.claims import INCONCLUSIVE, at_floor, improvement_verdict
from reskill_bench.analysis.curves import Run
from reskill_bench.analysis.roles import Roles, default_roles
from reskill_bench.errors import UserError
from reskill_bench.io import loads_json
from reskill_bench.tasks.registry import split_variant, variant_name

LEVELS_FILE = "levels.json"
LEVELS_FORMAT = "reskill-bench/shift-levels"
LEVELS_VERSION = 1


@dataclass(frozen=True)
class Axis:
    """One base task the sweep runs at several levels of one parameter (the others, if any, held equal)."""

    base: str
    param: str
    levels: list[tuple[str, float]]  # (task name, the parameter's value), in the spec's order


@dataclass(frozen=True)
class LevelInfo:
    """What ``levels.json`` records for one level: the scripted demonstrator's success and the skill model's
    oracle (None where no skill model applies), with the oracle-over-demonstrator ratio and its CI."""

    demonstrator: float
    oracle: float | None = None
    ratio: float | None = None
    ratio_ci: tuple[float, float] | None = None
    skill_model: str | None = None
    episodes: int = 0  # evaluation episodes per level, and the seed of the first (from the file's header)
    seed: int = 0


@dataclass(frozen=True)
class DoseRow:
    """One level of one axis."""

    base: str
    param: str
    task: str
    value: float
    final: dict[str, stats.Estimate]  # row label -> final success IQM [CI] (rows the spec runs at this level)
    n: dict[str, int]  # row label -> complete runs
    pair: tuple[str, str] | None = None  # (ReSkill's row, the no-residual row) when the sweep has both
    improvement: stats.Estimate | None = None  # P(ReSkill > no-residual) on final success
    verdict: str = ""  # improvement_verdict(improvement); empty without the pair
    #: for an inconclusive verdict, :func:`~.stats.seeds_to_decide` per arm (None: the estimate is at 0.5)
    seeds_to_decide: int | None = None
    level: LevelInfo | None = None  # from levels.json, when it has this level


# -------------------------------------------------------------------------------------------------
# Axes
# -------------------------------------------------------------------------------------------------
def _values(name: str) -> tuple[str, dict[str, float]] | None:
    """A variant's base and finite parameter values; None for a plain task or a name that is not a variant."""
    try:
        base, raw = split_variant(name)
        values = {k: float(v) for k, v in raw.items()}
    except (UserError, ValueError):
        return None
    if not values or not all(math.isfinite(v) for v in values.values()):
        return None
    return base, values


def canonical(name: str) -> str:
    """A task name with its parameters sorted and written as ``repr(float)`` (``a@x=0.10`` -> ``a@x=0.1``);
    other names unchanged."""
    parsed = _values(name)
    return name if parsed is None else variant_name(*parsed)


def severity_axes(tasks: Sequence[str]) -> list[Axis]:
    """The sweep's severity axes, in order of first appearance: every base task with two or more variants in
    ``tasks`` that set the same parameters and differ, all of them, in exactly one (with distinct values).
    Plain task names, and variants forming no such axis, are left out."""
    groups: dict[str, list[tuple[str, dict[str, float]]]] = {}
    for name in tasks:
        parsed = _values(name)
        if parsed is not None:
            groups.setdefault(parsed[0], []).append((name, parsed[1]))
    axes = []
    for base, variants in groups.items():
        keys = set(variants[0][1])
        if len(variants) < 2 or any(set(v) != keys for _, v in variants):
            continue
        varying = [k for k in sorted(keys) if len({v[k] for _, v in variants}) > 1]
        if len(varying) != 1:
            continue
        param = varying[0]
        if len({v[param] for _, v in variants}) != len(variants):
            continue  # two names for one level
        axes.append(Axis(base, param, [(name, v[param]) for name, v in variants]))
    return axes


# -------------------------------------------------------------------------------------------------
# Dose-response rows
# -------------------------------------------------------------------------------------------------
def residual_pair(roles: Roles) -> tuple[str, str] | None:
    """The rows of the flagship and of the flagship without its residual policy, as the claims take them."""
    return (roles.flagship, roles.residual) if roles.flagship is not None and roles.residual is not None else None


def _final(r: Run) -> float:
    return r.final_success


def dose_response(runs: Sequence[Run], methods: Mapping[str, str], axes: Sequence[Axis], *,
                  roles: Roles | None = None, reps: int = stats.DEFAULT_REPS, seed: int = stats.DEFAULT_SEED,
                  levels_info: Mapping[str, LevelInfo] | None = None) -> list[DoseRow]:
    """One :class:`DoseRow` per level of every axis, axes in order and levels in the spec's order: the final
    success (IQM of the complete runs' :attr:`Run.final_success`, stratified-bootstrap CI) and complete-run
    count of every row the spec runs at that level, P(ReSkill > no-residual) on final success with its
    verdict when the sweep has both rows, and the level's ``levels_info`` entry (matched on the canonical
    task name) when given. ``roles`` (default: :func:`~.roles.default_roles` of ``methods``) gives the pair."""
    labels = list(methods)
    tasks = [t for a in axes for t, _ in a.levels]
    by = complete_by_cell(runs, tasks, labels)
    named = {(r.task, r.label) for r in runs}
    pair = residual_pair(default_roles(methods) if roles is None else roles)
    info = {canonical(k): v for k, v in (levels_info or {}).items()}
    kw = dict(reps=reps, seed=seed)
    rows = []
    for axis in axes:
        for task, value in axis.levels:
            finals = {m: drop_nan(per_task(by, [task], m, _final)) for m in labels if (task, m) in named}
            n = {m: int(sum(a.size for a in x)) for m, x in finals.items()}
            p = verdict = decide = None
            if pair is not None and all(m in finals for m in pair):
                p = stats.probability_of_improvement_ci(finals[pair[0]], finals[pair[1]], **kw)
                verdict = improvement_verdict(p, floor=at_floor(finals[pair[0]], finals[pair[1]]))
                if verdict == INCONCLUSIVE:
                    decide = stats.seeds_to_decide(p, min(n[m] for m in pair))
            rows.append(DoseRow(axis.base, axis.param, task, value,
                                {m: stats.iqm_ci(x, **kw) for m, x in finals.items()}, n,
                                pair if p is not None else None, p, verdict or "", decide,
                                info.get(canonical(task))))
    return rows


def axes_of(rows: Sequence[DoseRow]) -> list[tuple[str, str, list[DoseRow]]]:
    """The rows grouped by axis, ``(base, param, rows)`` in order."""
    out: list[tuple[str, str, list[DoseRow]]] = []
    for r in rows:
        if not out or out[-1][:2] != (r.base, r.param):
            out.append((r.base, r.param, []))
        out[-1][2].append(r)
    return out


# -------------------------------------------------------------------------------------------------
# levels.json
# -------------------------------------------------------------------------------------------------
def _name(v: Any) -> str:
    """A value for an error line: its repr, cut short (one line whatever the file holds)."""
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and not math.isnan(v)


def _success(v: Any, where: str, optional: bool) -> float | None:
    if v is None and optional:
        return None
    if not _is_number(v) or not 0.0 <= v <= 1.0:
        raise ValueError(f"{where}: a success rate is a number in [0, 1]{' or null' if optional else ''}, "
                         f"got {_name(v)}")
    return float(v)


def _ratio(v: Any, where: str) -> float | None:
    if v is None:
        return None
    if not _is_number(v) or v < 0:
        raise ValueError(f"{where}: a number >= 0 or null, got {_name(v)}")
    return float(v)


def _level(key: str, raw: Any, episodes: int, seed: int) -> LevelInfo:
    where = f"levels[{_name(key)}]"
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: an object (demonstrator, oracle, ratio, ratio_ci, skill_model), "
                         f"got {type(raw).__name__}")
    if "demonstrator" not in raw:
        raise ValueError(f"{where}: no demonstrator success")
    ci = raw.get("ratio_ci")
    if ci is not None:
        if not (isinstance(ci, list) and len(ci) == 2):
            raise ValueError(f"{where}.ratio_ci: [lo, hi] or null, got {_name(ci)}")
        lo, hi = (_ratio(c, f"{where}.ratio_ci") for c in ci)
        if lo is None or hi is None or lo > hi:
            raise ValueError(f"{where}.ratio_ci: [lo, hi] with lo <= hi, got {_name(ci)}")
        ci = (lo, hi)
    model = raw.get("skill_model")
    if model is not None and not isinstance(model, str):
        raise ValueError(f"{where}.skill_model: a string or null, got {_name(model)}")
    return LevelInfo(_success(raw["demonstrator"], f"{where}.demonstrator", False),
                     _success(raw.get("oracle"), f"{where}.oracle", True), _ratio(raw.get("ratio"), f"{where}.ratio"),
                     ci, model, episodes, seed)


def parse_levels(obj: Any) -> dict[str, LevelInfo]:
    """The levels of a parsed ``levels.json``, by task name as written; a ValueError says what is wrong."""
    if not isinstance(obj, dict):
        raise ValueError(f"not a JSON object (a {type(obj).__name__})")
    if obj.get("format") != LEVELS_FORMAT:
        raise ValueError(f"format {_name(obj.get('format'))}, expected {LEVELS_FORMAT!r}")
    version = obj.get("version")
    if type(version) is not int or version != LEVELS_VERSION:
        raise ValueError(f"version {_name(version)}, this harness reads version {LEVELS_VERSION}")
    episodes, seed = obj.get("episodes"), obj.get("seed")
    if type(episodes) is not int or episodes < 1:
        raise ValueError(f"episodes: a positive integer, got {_name(episodes)}")
    if type(seed) is not int or seed < 0:
        raise ValueError(f"seed: an integer >= 0, got {_name(seed)}")
    levels = obj.get("levels")
    if not isinstance(levels, dict):
        raise ValueError(f"levels: an object of task name -> level, got {_name(levels)}")
    return {k: _level(k, v, episodes, seed) for k, v in levels.items()}


def read_levels(path: Path) -> dict[str, LevelInfo]:
    """``levels.json`` by task name (as the file writes it); a file that cannot be read, is not JSON (or is
    nested deeper than :data:`~reskill_bench.io.MAX_JSON_DEPTH` levels), is of another format or version, or
    holds a value out of range is one :class:`UserError` line naming the file and the problem."""
    path = Path(path)
    try:
        text = path.read_bytes()
    except OSError as exc:
        raise UserError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    try:
        obj = loads_json(text)
    except (ValueError, UnicodeDecodeError) as exc:
        detail = str(exc).strip().splitlines()[0][:80] if str(exc).strip() else type(exc).__name__
        raise UserError(f"{path}: not valid JSON ({detail})") from None
    try:
        return parse_levels(obj)
    except ValueError as exc:
        raise UserError(f"{path}: {exc}") from None


def merged_levels(dirs: Sequence[Path]) -> dict[str, LevelInfo]:
    """The ``levels.json`` of every results directory that has one, merged; where two directories give the
    same level (by canonical name) the first directory given wins."""
    out: dict[str, LevelInfo] = {}
    for d in dirs:
        path = Path(d) / LEVELS_FILE
        if not (path.exists() or path.is_symlink()):
            continue
        for name, level in read_levels(path).items():
            out.setdefault(canonical(name), level)
    return out


__all__ = ["Axis", "DoseRow", "LEVELS_FILE", "LEVELS_FORMAT", "LEVELS_VERSION", "LevelInfo", "axes_of",
           "canonical", "dose_response", "merged_levels", "parse_levels", "read_levels", "residual_pair",
           "severity_axes"]
