"""The runs of several results directories in one report, after checking they were measured the same way.

``reskill-bench report DIR1 DIR2 ... --out cmp/`` compares, say, a plugin's one-method sweep with the
committed baselines without re-running them. Numbers of runs measured differently are not comparable, so
before anything is computed the directories must agree on:

* the budget and evaluation protocol of their specs: ``env_steps``, ``eval_every`` (the evaluation grid)
  and ``eval_episodes`` (each run's ``config.json`` is checked against its own spec when it is loaded);
* on every task two directories share, what the runs recorded about how they were measured
  (:data:`~reskill_bench.analysis.curves.PROTOCOL_CONFIG_KEYS` from ``config.json``: the budget, and a task
  definition version or hash where runs record one; :data:`~reskill_bench.analysis.curves.PROTOCOL_VERSIONS`
  from ``provenance.json``: the simulator's and the harness's versions, which fix the physics, the success
  test and the evaluation rule). A field is compared where runs of both sides record it.

Any difference is a :class:`UserError` naming the field, the values and the directories.

A row label used by more than one directory is not pooled (the rows may differ in settings or code): each
becomes ``<label>@<sweep name>`` (``<label>@<sweep name>#<k>`` when two directories share a sweep name, k
their position on the command line). Every row, and every run, keeps the directory it came from.

The roles of the claims (:mod:`.roles`: flagship, reference, ablations) are taken per role from the first
directory, in the order given, whose spec fills it (its ``claims:`` section, else its rows' base methods); a
later directory's row for a role already filled is compared as any other row, not refused.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from reskill_bench.analysis.curves import (NO_RUN_DIR, Run, SweepInfo, extra_run_dirs, load_runs,
                                           load_sweep_info)
from reskill_bench.analysis.roles import merge_roles
from reskill_bench.errors import UserError


@dataclass(frozen=True)
class Source:
    """One results directory of a report."""

    path: Path  # as given on the command line
    info: SweepInfo
    tag: str  # what a row label of this directory is suffixed with when another directory uses it too


def load_sources(dirs: Sequence[Path]) -> list[Source]:
    """Every directory's spec (a :class:`UserError` for a missing or malformed one), each with its tag."""
    seen: dict[Path, Path] = {}
    for d in dirs:
        key = Path(d).resolve()
        if key in seen:
            raise UserError(f"{d}: given twice (as {seen[key]})" if seen[key] != Path(d) else f"{d}: given twice")
        seen[key] = Path(d)
    infos = [load_sweep_info(Path(d)) for d in dirs]
    names = [i.name for i in infos]
    tags = [n if names.count(n) == 1 else f"{n}#{k + 1}" for k, n in enumerate(names)]
    return [Source(Path(d), i, t) for d, i, t in zip(dirs, infos, tags)]


def check_budgets(sources: Sequence[Source]) -> None:
    """The specs must share the budget and the evaluation protocol (one grid, the same episodes)."""
    first = sources[0]
    for s in sources[1:]:
        for key in ("env_steps", "eval_every", "eval_episodes"):
            a, b = getattr(first.info, key), getattr(s.info, key)
            if a != b:
                raise UserError(f"{s.path} and {first.path} were measured differently: budget.{key} {b} vs {a} "
                                f"(runs are compared only under one budget and evaluation protocol)")


def check_protocol(runs: Sequence[Run]) -> None:
    """Per task, every recorded protocol field has one value over the runs of all directories that record
    it; otherwise a :class:`UserError` naming the task, the field and where each value comes from."""
    values: dict[tuple[str, str], dict[str, set[str]]] = defaultdict(lambda: defaultdict(set))
    for r in runs:
        for key, v in r.protocol.items():
            values[(r.task, key)][repr(v)].add(r.source)
    for (task, key), by_value in values.items():
        if len(by_value) > 1 and len(set().union(*by_value.values())) > 1:
            where = "; ".join(f"{v} in {', '.join(sorted(srcs))}" for v, srcs in sorted(by_value.items()))
            raise UserError(f"{task}: the runs were measured differently: {key} differs ({where}); "
                            f"runs measured differently are not compared")


def check_has_runs(results_dir: Path, runs: Sequence[Run]) -> None:
    """A results directory none of whose trials has a run directory is a mistake (the wrong directory, or a
    sweep that never started), not a report of nothing but missing runs: a :class:`UserError`."""
    if any(r.status != "missing" or r.reason != NO_RUN_DIR for r in runs):
        return
    root = Path(results_dir) / "runs"
    where = ("no runs/ directory" if not root.is_dir()
             else f"none of its {len(runs)} trials has a run directory in runs/")
    raise UserError(f"{results_dir}: nothing to report: {where} (a sweep's results directory holds sweep.yaml "
                    f"and runs/<task>/<method>/seed-<k>/)")


def row_labels(sources: Sequence[Source]) -> list[dict[str, str]]:
    """For each directory, its spec label -> the report's row label (suffixed where another uses it)."""
    count: dict[str, int] = defaultdict(int)
    for s in sources:
        for label in s.info.methods:
            count[label] += 1
    return [{label: label if count[label] == 1 else f"{label}@{s.tag}" for label in s.info.methods}
            for s in sources]


def merged_info(sources: Sequence[Source], labels: Sequence[dict[str, str]]) -> SweepInfo:
    """One spec standing for all: the tasks of all in order of appearance, every row, every seed, and each
    role from the first directory that fills it."""
    tasks: list[str] = []
    for s in sources:
        tasks += [t for t in s.info.tasks if t not in tasks]
    methods = {labels[k][lab]: base for k, s in enumerate(sources) for lab, base in s.info.methods.items()}
    seeds = sorted({seed for s in sources for seed in s.info.seeds})
    first = sources[0].info
    roles = merge_roles([s.info.roles.relabel(labels[k]) for k, s in enumerate(sources)])
    return SweepInfo(name=" + ".join(s.info.name for s in sources), tasks=tasks, methods=methods, seeds=seeds,
                     env_steps=first.env_steps, eval_every=first.eval_every, eval_episodes=first.eval_episodes,
                     roles=roles)


def load_merged(dirs: Sequence[Path]) -> tuple[SweepInfo, list[Run], list[Source], dict[str, str], list[str]]:
    """Load and check several results directories: ``(info, runs, sources, row_source, extra)`` where
    ``row_source`` maps each row label to its directory and ``extra`` lists run directories no spec names.

    One directory gives its own spec and runs unchanged (``row_source`` empty: the tables then have no
    source column, exactly as a single-sweep report).
    """
    sources = load_sources(dirs)
    if len(sources) == 1:
        info, runs = load_runs(sources[0].path, sources[0].info)
        check_has_runs(sources[0].path, runs)
        return info, runs, sources, {}, extra_run_dirs(sources[0].path, info)
    check_budgets(sources)
    labels = row_labels(sources)
    runs, extra, row_source = [], [], {}
    for s, lab in zip(sources, labels):
        _, own = load_runs(s.path, s.info)
        check_has_runs(s.path, own)
        for r in own:
            r.source, r.label = str(s.path), lab[r.label]
        runs += own
        extra += [f"{s.path}/{p}" for p in extra_run_dirs(s.path, s.info)]
        row_source.update({row: str(s.path) for row in lab.values()})
    check_protocol(runs)
    return merged_info(sources, labels), runs, sources, row_source, extra


__all__ = ["Source", "check_budgets", "check_has_runs", "check_protocol", "load_merged", "load_sources", "merged_info",
           "row_labels"]
