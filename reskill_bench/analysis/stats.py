"""The report's statistics: small pure functions over NumPy arrays, each doing one thing.

The conventions follow rliable (Agarwal et al., NeurIPS 2021), written out here from the definitions:

* Scores of one method come as a list with one 1-D array per task (the seeds of that task; tasks may have
  different numbers of seeds when runs failed or are missing). The IQM is taken over all runs of all tasks
  pooled, i.e. over the (seeds x tasks) matrix, as rliable's ``aggregate_iqm`` does.
* The median over tasks follows rliable's ``aggregate_median`` (the median over tasks of each task's summary
  over its runs, so every task weighs the same however many runs it has), with one change forced by
  censoring: rliable summarises a task by the mean of its runs, which is ``+inf`` as soon as one run never
  reaches the level, so a task is summarised by the censored median of its runs instead
  (:func:`aggregate_median`). For a single task it is the plain median over its runs.
* Confidence intervals are percentile intervals of a *stratified* bootstrap: each replicate resamples the seeds
  of every task with replacement, within that task, so every task keeps its weight. The resampling uses a
  ``numpy.random.Generator`` seeded with a fixed integer: the same inputs give the same interval, byte for byte.
* Steps-to-threshold is *censored*: a run that never reaches the level gets ``+inf``, never dropped, and the
  summaries are statistics that stay meaningful with ``+inf`` in the sample (the median, and reached k of n).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

#: bootstrap replicates and the generator's seed used by the report (fixed: reports are reproducible)
DEFAULT_REPS = 2000
DEFAULT_SEED = 0
#: success rates are fractions of a few episodes; a level counts as reached up to float round-off
_LEVEL_TOL = 1e-9

PerTask = Sequence[np.ndarray]  # one 1-D array of per-run values for each task


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its (1 - alpha) bootstrap confidence interval.

    ``bound`` is empty for an estimate, or ``"<"`` / ``">"`` when censoring leaves only a bound: the true value
    is below (above) ``value`` (:func:`steps_ratio_ci`).
    """

    value: float
    lo: float
    hi: float
    bound: str = ""


# -------------------------------------------------------------------------------------------------
# Point statistics (1-D input gives a float; 2-D input, one bootstrap replicate per row, gives one per row)
# -------------------------------------------------------------------------------------------------
def _rows(values) -> tuple[np.ndarray, bool]:
    x = np.asarray(values, dtype=float)
    return (x[None, :] if x.ndim == 1 else x.reshape(x.shape[0], -1)), x.ndim == 1


def _out(v: np.ndarray, single: bool):
    return float(v[0]) if single else v


def iqm(values: np.ndarray):
    """Interquartile mean: the mean of the middle 50 % of the values.

    ``floor(n / 4)`` values are cut from each end of the sorted sample (scipy's ``trim_mean(x, 0.25)``
    convention), so IQM([1, 2, 3, 4]) = mean(2, 3) and IQM of 5 values is the mean of the middle 3.
    An empty sample gives NaN.
    """
    x, single = _rows(values)
    n = x.shape[1]
    if n == 0:
        return _out(np.full(x.shape[0], np.nan), single)
    cut = n // 4
    return _out(np.mean(np.sort(x, axis=1)[:, cut:n - cut], axis=1), single)


def censored_median(values: np.ndarray):
    """Median of a sample in which ``+inf`` marks a censored run (it never reached the level).

    The median is finite while fewer than half the runs are censored, and ``+inf`` (``not reached``) once
    half or more are; with an even count the two middle values are averaged, so a finite and an ``inf``
    middle pair gives ``inf``. Empty -> NaN.
    """
    x, single = _rows(values)
    if x.shape[1] == 0:
        return _out(np.full(x.shape[0], np.nan), single)
    return _out(np.median(x, axis=1), single)


def aggregate_median(per_task: PerTask):
    """Median over tasks of each task's censored median over its runs (rliable's aggregate median with the
    per-task mean replaced by the censored median; see the module docstring). Tasks without runs are left
    out; no runs at all gives NaN.

    Each task's entry may be 1-D (its runs: the result is a float) or 2-D (bootstrap replicates x runs: one
    value per replicate). ``+inf`` marks a censored run; the result is ``+inf`` once half or more of the
    tasks have a censored median.
    """
    rows = [_rows(a) for a in per_task]
    single = rows[0][1] if rows else True
    n_rep = rows[0][0].shape[0] if rows else 1
    medians = [np.median(r, axis=1) for r, _ in rows if r.shape[1]]
    if not medians:
        return _out(np.full(n_rep, np.nan), single)
    return _out(np.median(np.stack(medians, axis=1), axis=1), single)


def reached(values: np.ndarray) -> tuple[int, int]:
    """How many runs reached the level (finite steps) out of how many: ``(k, n)``."""
    x = np.asarray(values, dtype=float).ravel()
    return int(np.isfinite(x).sum()), int(x.size)


def steps_to_threshold(steps: np.ndarray, success: np.ndarray, level: float) -> float:
    """Env steps of the first evaluation whose success rate is at or above ``level``; ``+inf`` if none is.

    Evaluated on a run's own evaluations (its recorded env steps, not an aligned grid), in step order.
    NaN success rates never count as reaching the level.
    """
    steps = np.asarray(steps, dtype=float)
    success = np.asarray(success, dtype=float)
    order = np.argsort(steps, kind="stable")
    hit = np.flatnonzero(success[order] >= level - _LEVEL_TOL)
    return float(steps[order][hit[0]]) if hit.size else float("inf")


def auc(steps: np.ndarray, success: np.ndarray) -> float:
    """Area under a success curve by the trapezoid rule, divided by its step range (so it lies in [0, 1]).

    A run at success 1 throughout has AUC 1; a linear ramp from 0 to 1 has 0.5. Any NaN on the curve (a grid
    point the run did not cover) makes the AUC NaN: it is never filled in.
    """
    x = np.asarray(steps, dtype=float)
    y = np.asarray(success, dtype=float)
    if x.size < 2 or x[-1] <= x[0]:
        raise ValueError("auc needs at least two increasing steps")
    if np.isnan(y).any():
        return float("nan")
    area = float(np.sum((x[1:] - x[:-1]) * (y[1:] + y[:-1]) / 2.0))
    return area / float(x[-1] - x[0])


def probability_of_improvement(x: PerTask, y: PerTask):
    """P(X > Y) + 0.5 P(X = Y) for a run X of one method against a run Y of another, averaged over tasks.

    Within a task it is the Mann-Whitney U statistic over every pair (x_i, y_j) divided by the number of
    pairs; tasks where either method has no runs are left out of the average (NaN if no task has both).
    Each task's entry may be 1-D (runs) or 2-D (bootstrap replicates x runs).
    """
    if len(x) != len(y):
        raise ValueError("both methods need the same tasks")
    per_task, single = [], True
    for xs, ys in zip(x, y):
        xr, single = _rows(xs)
        yr, _ = _rows(ys)
        if xr.shape[1] == 0 or yr.shape[1] == 0:
            continue
        diff = xr[:, :, None] - yr[:, None, :]
        per_task.append(np.mean((diff > 0) + 0.5 * (diff == 0), axis=(1, 2)))
    if not per_task:
        return float("nan")
    return _out(np.mean(np.stack(per_task), axis=0), single)


def ratio_bounds(num, den, num_limit: float, den_limit: float) -> tuple:
    """The least and the greatest value ``num / den`` can have, elementwise, for (possibly censored) steps.

    ``+inf`` marks a censored side: all that is known is that it exceeds its limit (the last env step at which
    it was evaluated, ``num_limit`` or ``den_limit``). So a censored ``den`` gives ``(0, num / den_limit)``, a
    censored ``num`` gives ``(num_limit / den, inf)``, both censored (or 0/0) give ``(nan, nan)``, and two
    finite steps give their ratio twice. Replacing the censored side by its limit, rather than by ``inf``,
    is what keeps a censored reference from reading as a ratio of 0.
    """
    n = np.asarray(num, dtype=float)
    d = np.asarray(den, dtype=float)
    n_cens, d_cens = np.isinf(n), np.isinf(d)
    with np.errstate(divide="ignore", invalid="ignore"):
        exact = n / d  # 0/0 -> nan, x/0 -> inf
        lo = np.where(d_cens, 0.0, np.where(n_cens, num_limit / d, exact))
        hi = np.where(n_cens, np.inf, np.where(d_cens, n / den_limit, exact))
    both = n_cens & d_cens
    lo, hi = np.where(both, np.nan, lo), np.where(both, np.nan, hi)
    return (float(lo), float(hi)) if lo.ndim == 0 else (lo, hi)


# -------------------------------------------------------------------------------------------------
# Stratified bootstrap
# -------------------------------------------------------------------------------------------------
def _clean(per_task: PerTask) -> list[np.ndarray]:
    return [np.asarray(a, dtype=float).ravel() for a in per_task]


def _pooled(per_task: Sequence[np.ndarray]) -> np.ndarray:
    """Runs of all tasks side by side (last axis): 1-D arrays give 1-D, (reps, n_t) arrays give (reps, N)."""
    if not per_task:
        return np.zeros(0)
    return np.concatenate([np.asarray(a, dtype=float) for a in per_task], axis=-1)


def stratified_resample(per_task: PerTask, rng: np.random.Generator, reps: int) -> list[np.ndarray]:
    """``reps`` bootstrap replicates at once: for each task a (reps, n_t) array whose rows are that task's
    runs drawn with replacement from that task's own runs (the tasks' strata are kept)."""
    out = []
    for a in _clean(per_task):
        out.append(a[rng.integers(0, a.size, size=(reps, a.size))] if a.size else np.zeros((reps, 0)))
    return out


def percentile_interval(replicates: np.ndarray, alpha: float = 0.05) -> tuple[float, float]:
    """The (alpha/2, 1 - alpha/2) percentiles of bootstrap replicates, NaN replicates left out.

    With only finite replicates the percentiles interpolate linearly; with ``inf`` among them (censored
    steps) they take the nearest order statistic outward (lower for the low end, higher for the high end),
    because interpolating towards ``inf`` is undefined.
    """
    r = np.asarray(replicates, dtype=float).ravel()
    r = r[~np.isnan(r)]
    if r.size == 0:
        return float("nan"), float("nan")
    q = [alpha / 2, 1 - alpha / 2]
    if np.isfinite(r).all():
        lo, hi = np.quantile(r, q)
    else:
        lo = np.quantile(r, q[0], method="lower")
        hi = np.quantile(r, q[1], method="higher")
    return float(lo), float(hi)


def bootstrap_ci(per_task: PerTask, statistic: Callable = iqm, *, reps: int = DEFAULT_REPS,
                 alpha: float = 0.05, seed: int = DEFAULT_SEED) -> Estimate:
    """``statistic`` of all runs pooled over tasks, with a stratified-bootstrap percentile CI.

    ``per_task`` holds one array of per-run values for each task (a one-element list for a single task).
    Each of ``reps`` replicates resamples seeds within every task and applies ``statistic`` to the pooled
    replicate (``statistic`` maps a 1-D sample to a float and a 2-D array to one value per row, as
    :func:`iqm` and :func:`censored_median` do); the generator is ``numpy.random.default_rng(seed)``.
    """
    per_task = _clean(per_task)
    pooled = _pooled(per_task)
    if pooled.size == 0:
        return Estimate(float("nan"), float("nan"), float("nan"))
    rng = np.random.default_rng(seed)
    lo, hi = percentile_interval(statistic(_pooled(stratified_resample(per_task, rng, reps))), alpha)
    return Estimate(float(statistic(pooled)), lo, hi)


def fraction_ci(successes: np.ndarray, groups: np.ndarray | None = None, *, reps: int = 10_000,
                level: float = 0.95, seed: int = 0) -> Estimate:
    """The fraction of true ``successes`` with the percentile CI of :func:`bootstrap_ci` (one task).

    With ``groups`` (e.g. the episode of each skill execution) whole groups are resampled, since executions
    chained in one episode are not independent: each replicate is the pooled fraction of ``k`` groups drawn
    with replacement from the ``k`` groups. ``level`` is the interval's coverage (``alpha = 1 - level``).
    """
    x = np.asarray(successes, dtype=np.float64).ravel()
    if x.size == 0:
        return Estimate(float("nan"), float("nan"), float("nan"))
    if groups is None:
        sums, counts = x, np.ones_like(x)
    else:
        _, inv = np.unique(np.asarray(groups).ravel(), return_inverse=True)
        sums, counts = np.bincount(inv, weights=x), np.bincount(inv).astype(np.float64)

    def pooled_fraction(group_index: np.ndarray):  # the groups drawn: 1-D, or one replicate per row
        i = np.asarray(group_index, dtype=np.intp)
        return sums[i].sum(-1) / counts[i].sum(-1)

    ci = bootstrap_ci([np.arange(len(sums))], pooled_fraction, reps=reps, alpha=1.0 - level, seed=seed)
    return Estimate(float(x.mean()), ci.lo, ci.hi)


def bootstrap_tasks_ci(per_task: PerTask, statistic: Callable, *, reps: int = DEFAULT_REPS,
                       alpha: float = 0.05, seed: int = DEFAULT_SEED) -> Estimate:
    """Like :func:`bootstrap_ci` for a statistic of the per-task arrays themselves (not of the pooled runs),
    e.g. :func:`aggregate_median`: ``statistic`` gets the list of 1-D arrays for the point estimate and the
    list of (reps, n_t) replicate arrays for the interval. The replicates are the same draws
    :func:`bootstrap_ci` makes."""
    per_task = _clean(per_task)
    if _pooled(per_task).size == 0:
        return Estimate(float("nan"), float("nan"), float("nan"))
    rng = np.random.default_rng(seed)
    lo, hi = percentile_interval(statistic(stratified_resample(per_task, rng, reps)), alpha)
    return Estimate(float(statistic(per_task)), lo, hi)


def bootstrap_pair_ci(x: PerTask, y: PerTask, statistic: Callable, *, reps: int = DEFAULT_REPS,
                      alpha: float = 0.05, seed: int = DEFAULT_SEED) -> Estimate:
    """A statistic of two methods' runs (such as P(X > Y)), with a stratified-bootstrap CI.

    Each replicate resamples both methods independently, seeds within tasks (the runs of two methods are
    independent trials); ``statistic(x_per_task, y_per_task)`` gets the per-task arrays, 1-D for the point
    estimate and (reps, n_t) for the replicates.
    """
    x, y = _clean(x), _clean(y)
    if _pooled(x).size == 0 or _pooled(y).size == 0:
        return Estimate(float("nan"), float("nan"), float("nan"))
    lo, hi = percentile_interval(statistic(*_pair_replicates(x, y, reps, seed)), alpha)
    return Estimate(float(statistic(x, y)), lo, hi)


def _pair_replicates(x: list[np.ndarray], y: list[np.ndarray], reps: int,
                     seed: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Two methods' bootstrap replicates from one generator: ``x``'s, then ``y``'s, each resampled on its own
    (seeds within tasks), since the runs of two methods are independent trials."""
    rng = np.random.default_rng(seed)
    return stratified_resample(x, rng, reps), stratified_resample(y, rng, reps)


def iqm_ci(per_task: PerTask, **kw) -> Estimate:
    """IQM over tasks x seeds with its stratified-bootstrap CI."""
    return bootstrap_ci(per_task, iqm, **kw)


def steps_summary_ci(per_task: PerTask, **kw) -> Estimate:
    """Aggregate median of steps-to-threshold (the median over tasks of the per-task censored medians;
    one task: its median over runs) with its stratified-bootstrap CI (``inf``: not reached)."""
    return bootstrap_tasks_ci(per_task, aggregate_median, **kw)


def steps_ratio_ci(x: PerTask, ref: PerTask, *, x_limit: float, ref_limit: float, reps: int = DEFAULT_REPS,
                   alpha: float = 0.05, seed: int = DEFAULT_SEED) -> Estimate:
    """Aggregate median steps-to-threshold of ``x`` (:func:`aggregate_median`) over that of ``ref``, with a
    stratified-bootstrap CI; below 1 the method reaches the level in fewer env steps than the reference.

    Censored medians are bounded by :func:`ratio_bounds` (``x_limit``, ``ref_limit``: the env steps up to which
    each side's runs were evaluated): when only the reference's median is censored the estimate is the upper
    bound ``x / ref_limit`` with ``bound="<"``, when only the method's is, the lower bound
    ``x_limit / ref`` with ``bound=">"``; both censored gives NaN. The CI is the outer one: its low end is
    taken from every replicate's least possible ratio, its high end from every replicate's greatest, so it
    covers whatever the censored runs would have taken. The replicates are those :func:`bootstrap_pair_ci`
    draws (both methods resampled independently, seeds within tasks).
    """
    x, ref = _clean(x), _clean(ref)
    if _pooled(x).size == 0 or _pooled(ref).size == 0:
        return Estimate(float("nan"), float("nan"), float("nan"))
    xr, rr = _pair_replicates(x, ref, reps, seed)
    lo_reps, hi_reps = ratio_bounds(aggregate_median(xr), aggregate_median(rr), x_limit, ref_limit)
    lo, hi = percentile_interval(lo_reps, alpha)[0], percentile_interval(hi_reps, alpha)[1]
    num, den = aggregate_median(x), aggregate_median(ref)
    least, greatest = ratio_bounds(num, den, x_limit, ref_limit)
    if math.isinf(den) and not math.isinf(num) and greatest > 0:
        return Estimate(greatest, lo, hi, "<")
    if math.isinf(num) and not math.isinf(den):
        return Estimate(least, lo, hi, ">")
    return Estimate(least, lo, hi)  # two finite medians (or a ratio of exactly 0), or NaN


def probability_of_improvement_ci(x: PerTask, y: PerTask, **kw) -> Estimate:
    """P(X > Y) + 0.5 P(X = Y) averaged over tasks, with a stratified-bootstrap CI."""
    return bootstrap_pair_ci(x, y, probability_of_improvement, **kw)


def seeds_to_decide(p: Estimate, n: int, threshold: float = 0.5) -> int | None:
    """Seeds per arm at which an interval that holds ``threshold`` would stop holding it, were the estimate
    to stay at ``p.value``: the CI's half-width on the side facing ``threshold`` scaled as 1 / sqrt(n) (as a
    bootstrap interval's does once n is not tiny), i.e. ``n * (half_width / |value - threshold|)^2``, rounded
    up, and more than ``n`` while the interval holds the threshold. A rough planning figure, not a power
    analysis. None when the estimate sits at the threshold (more seeds decide it only if the estimate moves) or
    nothing was measured; ``n`` when the interval already excludes the threshold."""
    gap = p.value - threshold
    if n < 1 or not all(map(math.isfinite, (p.value, p.lo, p.hi))) or abs(gap) < 1e-12:
        return None
    half = p.value - p.lo if gap > 0 else p.hi - p.value
    if (p.lo > threshold) if gap > 0 else (p.hi <= threshold):
        return n
    return max(n + 1, math.ceil(n * (half / abs(gap)) ** 2 - 1e-9))  # still undecided at n: more than n


__all__ = [
    "DEFAULT_REPS", "DEFAULT_SEED", "Estimate", "aggregate_median", "auc", "bootstrap_ci", "bootstrap_pair_ci",
    "bootstrap_tasks_ci", "censored_median", "fraction_ci",
    "iqm", "iqm_ci", "percentile_interval", "probability_of_improvement",
    "probability_of_improvement_ci", "ratio_bounds", "reached", "seeds_to_decide", "steps_ratio_ci", "steps_summary_ci",
    "steps_to_threshold", "stratified_resample",
]
