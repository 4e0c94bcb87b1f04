"""The ReSkill paper's claims, set against a sweep: one row per claim and task (``tables/claims.md``).

Each row holds the paper's figure, this sweep's with its stratified-bootstrap 95 % CI, and a verdict by a
fixed rule on that CI (:func:`speedup_verdict`, :func:`meaningful_verdict`, :func:`improvement_verdict`):

* ``supported``: the CI is on the paper's side of the line the claim draws;
* ``not supported``: the CI excludes what the paper reports;
* ``inconclusive``: the CI straddles the line (too few seeds, or too small a difference, to tell);
* ``not measurable``: the sweep cannot give the figure (a row it lacks, neither method reached the level
  within its budget, or every run of both arms of a comparison scored 0: a floor, where P is 0.5 by ties
  alone and its zero-width CI says nothing about which arm is better).

The claims (Rana et al., CoRL 2022) are: ReSkill reaches a success level 3-5x sooner than SPiRL; over 45 % of
the skills its flow prior proposes early in training move the object, against under 1 % for skills drawn
from an isotropic Gaussian (here ``reskill-no-prior``, whose high level starts as N(0, I) over z); without
the residual policy ReSkill does worse on tasks that differ from the demonstrations; without the prior it
explores, and so learns, worse. Rows are written only for the claims whose rows the sweep has.

Which row is ReSkill, which SPiRL and which each ablation is data, a :class:`~.roles.Roles` (the spec's
``claims:`` section, else :func:`~.roles.default_roles` from the rows' base methods): nothing here looks at a
row's name.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from reskill_bench.analysis import stats
from reskill_bench.analysis.cells import complete_by_cell, drop_nan, evaluated_to, per_task
from reskill_bench.analysis.curves import Run, align
from reskill_bench.analysis.roles import Roles, default_roles

#: the paper's figures
PAPER_SPEEDUP = (3.0, 5.0)  # ReSkill vs SPiRL, env steps to a success level
PAPER_MEANINGFUL = (0.45, 0.01)  # flow prior above, isotropic Gaussian below
LEVEL = 0.5  # the success level the sample-efficiency claim is measured at

SUPPORTED, NOT_SUPPORTED, INCONCLUSIVE, NOT_MEASURABLE = ("supported", "not supported", "inconclusive",
                                                         "not measurable")


def pct(x: float) -> str:
    """A fraction as the report writes percentages: 0.45 -> '45 %'."""
    return f"{x * 100:.0f} %"


@dataclass(frozen=True)
class Claim:
    claim: str
    task: str  # a task, or "all" (every task of the sweep)
    paper: str
    measured: str
    verdict: str


def speedup_verdict(ratio: stats.Estimate) -> str:
    """ReSkill's steps over SPiRL's (below 1: ReSkill is faster). Supported: ReSkill faster (the CI of the
    ratio below 1) and a 3x speed-up not excluded (its low end at most 1/3). Not supported: a 3x speed-up
    excluded (the low end above 1/3)."""
    if math.isnan(ratio.value) or math.isnan(ratio.lo) or math.isnan(ratio.hi):
        return NOT_MEASURABLE
    fastest = 1.0 / PAPER_SPEEDUP[0]
    if ratio.lo > fastest:
        return NOT_SUPPORTED
    return SUPPORTED if ratio.hi < 1.0 else INCONCLUSIVE


def meaningful_verdict(prior: stats.Estimate | None, isotropic: stats.Estimate | None) -> str:
    """Supported: the prior's CI above 45 % and the isotropic CI below 1 %. Not supported: either side
    excluded (the prior's CI below 45 %, or the isotropic CI above 1 %)."""
    if prior is None or isotropic is None or math.isnan(prior.value) or math.isnan(isotropic.value):
        return NOT_MEASURABLE
    above, below = PAPER_MEANINGFUL
    if prior.hi < above or isotropic.lo > below:
        return NOT_SUPPORTED
    return SUPPORTED if prior.lo > above and isotropic.hi < below else INCONCLUSIVE


def at_floor(*arms: Sequence[np.ndarray]) -> bool:
    """Whether every arm (each a list of per-task score arrays) has a run and every run scored 0."""
    return all(any(x.size for x in arm) and not any(np.any(x) for x in arm) for arm in arms) and bool(arms)


def improvement_verdict(p: stats.Estimate, *, floor: bool = False) -> str:
    """P(ReSkill > ablation). Supported: the CI above 0.5. Not supported: the CI at or below 0.5 (the ablation
    does at least as well). Not measurable: no P, or ``floor`` (:func:`at_floor`: neither arm ever succeeded,
    so the budget tells the arms nothing)."""
    if math.isnan(p.value) or floor:
        return NOT_MEASURABLE
    if p.lo > 0.5:
        return SUPPORTED
    return NOT_SUPPORTED if p.hi <= 0.5 else INCONCLUSIVE


def to_decide(n: int | None, per: str) -> str:
    """An inconclusive P's :func:`~.stats.seeds_to_decide` figure ``n``, in words (``per``: what one seed is of)."""
    return "P at 0.5: more seeds decide it only if P moves" if n is None else f"~{n} seeds per {per} to decide"


def _fmt(e: stats.Estimate | None, digits: int = 2) -> str:
    if e is None or math.isnan(e.value):
        return "n/a"
    f = (lambda v: "inf" if math.isinf(v) else f"{v:.{digits}f}")  # noqa: E731
    return f"{e.bound + ' ' if e.bound else ''}{f(e.value)} [{f(e.lo)}, {f(e.hi)}]"


def claims(runs: Sequence[Run], methods: dict[str, str], tasks: Sequence[str], grid: np.ndarray, *,
           roles: Roles | None = None, reps: int = stats.DEFAULT_REPS, seed: int = stats.DEFAULT_SEED,
           how: str = "linear") -> list[Claim]:
    """Every claim row the sweep's roles allow, per task and over all tasks (``"all"``); ``roles`` (default:
    :func:`~.roles.default_roles` of ``methods``, row label -> base method) names the rows; ``how`` aligns
    curves to the evaluation grid for the AUC, as the main table does."""
    roles = default_roles(methods) if roles is None else roles
    me = roles.flagship
    if me is None:
        return []
    spirl, no_res, no_prior = roles.reference, roles.residual, roles.prior
    kw = dict(reps=reps, seed=seed)
    by = complete_by_cell(runs, tasks, [m for m in (me, spirl, no_res, no_prior) if m is not None])

    def values(label: str, ts: Sequence[str], value: Callable[[Run], float]) -> list[np.ndarray]:
        return drop_nan(per_task(by, ts, label, value))

    def steps(r: Run) -> float:
        return stats.steps_to_threshold(r.steps, r.success, LEVEL)

    def run_auc(r: Run) -> float:
        return stats.auc(grid, align(r.steps, r.success, grid, how))

    def final(r: Run) -> float:
        return r.final_success

    def meaningful(r: Run) -> float:
        return r.meaningful  # NaN when the method logs none: dropped by values()

    rows: list[Claim] = []
    for task in [*tasks, "all"]:
        ts = list(tasks) if task == "all" else [task]
        if spirl is not None:
            a, b = values(me, ts, steps), values(spirl, ts, steps)
            limit = evaluated_to(by, ts, spirl)
            ratio = stats.steps_ratio_ci(a, b, x_limit=evaluated_to(by, ts, me), ref_limit=limit, **kw)
            (ka, na), (kb, nb) = stats.reached(np.concatenate(a)), stats.reached(np.concatenate(b))
            if math.isnan(ratio.value):
                speedup = "n/a"
            elif ratio.bound == "<":  # SPiRL's median is censored: the budget bounds its steps from below
                speedup = (f"SPiRL's median run did not reach it within {limit:.0f} env steps: speed-up "
                           f"> {1 / ratio.value:.1f}x")
            elif ratio.bound == ">" and math.isinf(ratio.value):
                speedup = "ReSkill's median run did not reach it; SPiRL's was there from its first evaluation"
            elif ratio.bound == ">":
                speedup = f"ReSkill's median run did not reach it: speed-up < {1 / ratio.value:.2f}x"
            elif ratio.value > 0:
                speedup = f"speed-up {1 / ratio.value:.2f}x"
            else:
                speedup = "ReSkill at the level from its first evaluation"
            rows.append(Claim(
                f"ReSkill reaches {pct(LEVEL)} success sooner than SPiRL", task,
                f"{PAPER_SPEEDUP[0]:.0f}-{PAPER_SPEEDUP[1]:.0f}x fewer env steps",
                f"ReSkill's steps over SPiRL's {_fmt(ratio)} ({speedup}); reached: ReSkill {ka}/{na}, "
                f"SPiRL {kb}/{nb}", speedup_verdict(ratio)))
        if no_prior is not None:
            mp, mi = values(me, ts, meaningful), values(no_prior, ts, meaningful)
            prior = stats.iqm_ci(mp, **kw) if any(x.size for x in mp) else None
            iso = stats.iqm_ci(mi, **kw) if any(x.size for x in mi) else None
            rows.append(Claim(
                "early skills that move the object: flow prior vs isotropic Gaussian", task,
                f"> {pct(PAPER_MEANINGFUL[0])} vs < {pct(PAPER_MEANINGFUL[1])}",
                f"{_fmt(prior)} vs {_fmt(iso)} (IQM)", meaningful_verdict(prior, iso)))
        for other, what, value, name in ((no_res, "residual policy", final, "final success"),
                                         (no_prior, "flow prior", run_auc, "AUC")):
            if other is None:
                continue
            x, y = values(me, ts, value), values(other, ts, value)
            p = stats.probability_of_improvement_ci(x, y, **kw)
            mine = stats.iqm_ci(x, **kw) if any(v.size for v in x) else None
            theirs = stats.iqm_ci(y, **kw) if any(v.size for v in y) else None
            floor = at_floor(x, y)
            verdict = improvement_verdict(p, floor=floor)
            measured = f"P(ReSkill > {other}) on {name} {_fmt(p)}; IQM {_fmt(mine)} vs {_fmt(theirs)}"
            if floor:
                measured += "; every run of both arms at 0 (a floor)"
            elif verdict == INCONCLUSIVE:
                measured += "; " + to_decide(stats.seeds_to_decide(p, min(v.size for v in (*x, *y))), "task and arm")
            rows.append(Claim(f"ReSkill does better than without its {what}", task, "ReSkill better", measured,
                              verdict))
    return rows


__all__ = ["Claim", "PAPER_MEANINGFUL", "PAPER_SPEEDUP", "at_floor", "claims", "improvement_verdict",
           "meaningful_verdict", "pct", "speedup_verdict", "to_decide"]
