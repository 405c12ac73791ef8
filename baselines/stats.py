"""The statistics of every benchmark table: one mean/SE, one IQM, one bootstrap, one P(X > Y).

Conventions, shared by the RL and the reward-recovery benchmarks:

* scores are arrays of shape (runs,) or (runs, tasks) (a task: an env or a scenario);
* the **bootstrap** resamples runs with replacement, within each task (stratified; Agarwal et al.,
  2021): one (reps, runs, tasks) draw of ``numpy.random.default_rng(seed).integers``;
* its **percentile interval** uses order statistics, not interpolation: for level 0.95 and R
  sorted replicates the bounds are replicates ``floor(0.025 (R - 1))`` and ``ceil(0.975 (R - 1))``
  (0-based), so infinite scores (a failed fit) stay infinite instead of becoming NaN;
* the **IQM** is the mean of the middle 50% of all scores (25% trimmed each side, pooled over
  tasks), as rliable's ``aggregate_iqm``;
* the **probability of improvement** P(X > Y) + P(X = Y)/2 is averaged over tasks.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.stats import trim_mean

__all__ = [
    "mean_se",
    "iqm",
    "median",
    "bootstrap_ci",
    "probability_of_improvement",
    "percentile_bounds",
]


def mean_se(x, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard error (ddof=1) along ``axis``; the SE is 0 for one sample."""
    x = np.asarray(x, dtype=np.float64)
    m = x.mean(axis=axis)
    k = x.shape[axis]
    se = x.std(axis=axis, ddof=1) / np.sqrt(k) if k > 1 else np.zeros_like(m)
    return m, se


def _as_runs_by_tasks(scores) -> np.ndarray:
    x = np.array([np.inf if v is None else v for v in np.ravel(scores)], dtype=np.float64)
    shape = np.shape(scores)
    x = x.reshape(shape)
    return x[:, None] if x.ndim == 1 else x


def iqm(scores) -> float:
    """Interquartile mean of all scores (runs and tasks pooled)."""
    x = _as_runs_by_tasks(scores).ravel()
    return float(trim_mean(x, 0.25))


def median(scores) -> float:
    """Median of all scores (runs and tasks pooled); None counts as +inf."""
    return float(np.median(_as_runs_by_tasks(scores)))


def percentile_bounds(replicates, level: float = 0.95) -> tuple[float, float]:
    """The order-statistic percentile interval of bootstrap ``replicates`` (module docstring)."""
    r = np.sort(np.asarray(replicates, dtype=np.float64))
    n = r.size
    lo = r[int(np.floor((1 - level) / 2 * (n - 1)))]
    hi = r[int(np.ceil((1 + level) / 2 * (n - 1)))]
    return float(lo), float(hi)


def bootstrap_ci(
    scores,
    stat: Callable = iqm,
    reps: int = 2000,
    level: float = 0.95,
    seed: int = 0,
) -> tuple[float, float, float]:
    """(point estimate, lower, upper): ``stat`` of the scores and its stratified-bootstrap interval.

    Args:
        scores: (runs,) or (runs, tasks); None counts as +inf.
        stat: a function of a (runs, tasks) array, e.g. :func:`iqm` or :func:`median`.
        reps: bootstrap replicates.  level: interval coverage.  seed: the resampling seed.
    """
    x = _as_runs_by_tasks(scores)
    if x.size == 0:
        return float("nan"), float("nan"), float("nan")
    idx = np.random.default_rng(seed).integers(0, x.shape[0], size=(reps, *x.shape))
    resampled = np.take_along_axis(x[None], idx, axis=1)  # (reps, runs, tasks)
    if stat in _POOLED:  # the same numbers as the loop below, computed at once
        replicates = _POOLED[stat](resampled.reshape(reps, -1))
    else:
        replicates = [stat(r) for r in resampled]
    lo, hi = percentile_bounds(replicates, level)
    return float(stat(x)), lo, hi


#: statistics of the pooled scores, vectorised over bootstrap replicates (rows)
_POOLED = {
    iqm: lambda v: trim_mean(v, 0.25, axis=1),
    median: lambda v: np.median(v, axis=1),
}


def _p_improvement(x: np.ndarray, y: np.ndarray) -> float:
    out = []
    for k in range(x.shape[1]):
        a, b = x[:, k][:, None], y[:, k][None, :]
        out.append(float(np.mean((a > b) + 0.5 * (a == b))))
    return float(np.mean(out))


def probability_of_improvement(
    x, y, reps: int = 2000, level: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """(P(X > Y), lower, upper) averaged over tasks, with its stratified-bootstrap interval.

    ``x`` and ``y`` are (runs, tasks) scores of two methods (higher is better), on the same tasks.
    """
    x, y = _as_runs_by_tasks(x), _as_runs_by_tasks(y)
    rng = np.random.default_rng(seed)
    boots = np.empty(reps)
    for r in range(reps):
        ix, iy = rng.integers(0, len(x), x.shape), rng.integers(0, len(y), y.shape)
        boots[r] = _p_improvement(np.take_along_axis(x, ix, 0), np.take_along_axis(y, iy, 0))
    lo, hi = percentile_bounds(boots, level)
    return _p_improvement(x, y), lo, hi
