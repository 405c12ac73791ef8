"""The benchmark statistics against independent computations (sorting by hand, rliable, coverage)."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.stats import (
    bootstrap_ci,
    iqm,
    mean_se,
    median,
    percentile_bounds,
    probability_of_improvement,
)


def test_iqm_is_the_mean_of_the_middle_half():
    x = np.arange(1.0, 9.0)  # 8 values: the middle half is 3, 4, 5, 6
    assert iqm(x) == pytest.approx(4.5)
    assert iqm(x[:, None]) == iqm(x)
    runs_by_tasks = np.column_stack([x, x + 100])
    assert iqm(runs_by_tasks) == pytest.approx(np.mean(np.sort(runs_by_tasks.ravel())[4:12]))


def test_mean_se_of_one_sample_is_zero_and_of_many_is_std_over_sqrt_n():
    m, se = mean_se([2.0])
    assert m == 2.0 and se == 0.0
    x = np.random.default_rng(0).standard_normal(50)
    assert mean_se(x)[1] == pytest.approx(x.std(ddof=1) / np.sqrt(50))


def test_percentile_bounds_are_order_statistics_and_keep_infinities():
    r = np.arange(101.0)
    assert percentile_bounds(r) == (2.0, 98.0)  # floor(0.025 * 100), ceil(0.975 * 100)
    assert percentile_bounds(np.r_[np.zeros(50), np.full(51, np.inf)]) == (0.0, np.inf)


def test_the_vectorised_bootstrap_equals_the_loop_over_replicates():
    x = np.random.default_rng(4).standard_normal((9, 2))
    for stat in (iqm, median):
        looped = bootstrap_ci(x, stat=lambda r, s=stat: s(r), reps=300, seed=5)
        assert bootstrap_ci(x, stat=stat, reps=300, seed=5) == pytest.approx(looped, rel=1e-12)


def test_a_failed_run_counts_as_infinitely_bad_not_as_nan():
    point, lo, hi = bootstrap_ci([1.0, 2.0, None, 3.0, None], stat=median, reps=200)
    assert point == 3.0 and hi == np.inf and np.isfinite(lo)


def test_the_interval_covers_the_true_median_at_about_its_level():
    rng = np.random.default_rng(1)
    hits = 0
    trials = 300
    for t in range(trials):
        x = rng.standard_normal(40)  # true median 0
        _, lo, hi = bootstrap_ci(x, stat=median, reps=400, seed=t)
        hits += lo <= 0.0 <= hi
    assert 0.90 <= hits / trials <= 0.99, hits / trials


def test_agrees_with_rliable():
    rliable = pytest.importorskip("rliable")
    from rliable import library as rly
    from rliable import metrics as rm

    assert rliable
    rng = np.random.default_rng(2)
    x, y = rng.normal(1.0, 1.0, (20, 3)), rng.normal(0.5, 1.0, (20, 3))
    assert iqm(x) == pytest.approx(rm.aggregate_iqm(x))
    assert probability_of_improvement(x, y, reps=10)[0] == pytest.approx(
        rm.probability_of_improvement(x, y)
    )
    _, lo, hi = bootstrap_ci(x, reps=1000)
    _, ci = rly.get_interval_estimates(
        {"m": x}, lambda s: np.array([rm.aggregate_iqm(s)]), reps=1000
    )
    width = hi - lo
    assert abs(lo - ci["m"][0, 0]) < 0.2 * width and abs(hi - ci["m"][1, 0]) < 0.2 * width
