"""Binomial thinning of Poisson counts gives Poisson counts of the shorter dwell."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from erti.errors import ErtiError
from erti.live.thinning import dwell_ladder, thin_counts, thin_measurement


def _poisson_gof(x: np.ndarray, mean: float) -> float:
    """p-value of a chi-square goodness-of-fit test of ``x`` against Poisson(mean)."""
    hi = int(stats.poisson.ppf(1 - 1e-4, mean))
    lo = int(stats.poisson.ppf(1e-4, mean))
    edges = np.arange(lo, hi + 1)
    observed = np.array(
        [np.sum(x < lo + 1)] + [np.sum(x == v) for v in edges[1:-1]] + [np.sum(x >= hi)]
    )
    p = np.concatenate(
        [
            [stats.poisson.cdf(lo, mean)],
            stats.poisson.pmf(edges[1:-1], mean),
            [stats.poisson.sf(hi - 1, mean)],
        ]
    )
    return float(stats.chisquare(observed, p * x.size).pvalue)


@pytest.mark.parametrize("lam, p", [(40.0, 0.25), (7.0, 0.5), (120.0, 0.1)])
def test_thinned_poisson_is_poisson_of_p_lambda(lam, p):
    rng = np.random.default_rng(1)
    x = rng.poisson(lam, 200_000)
    y = thin_counts(x, p, rng)
    n = y.size
    # mean and variance both p * lambda (within 5 standard errors)
    assert abs(y.mean() - p * lam) < 5 * np.sqrt(p * lam / n)
    var_se = np.sqrt(2 * (p * lam) ** 2 / n + p * lam / n)
    assert abs(y.var() - p * lam) < 5 * var_se
    assert _poisson_gof(y, p * lam) > 1e-3


def test_negative_control_thinning_a_fixed_count_is_not_poisson():
    # Binomial(40, 0.25) has mean 10 but variance 7.5: the same test must reject it
    y = thin_counts(np.full(200_000, 40), 0.25, np.random.default_rng(2))
    assert _poisson_gof(y, 10.0) < 1e-6


def test_dwell_ladder_is_nested_and_each_rung_poisson():
    rng = np.random.default_rng(3)
    lam60 = 60.0
    x = rng.poisson(lam60, 100_000)
    dwells = [5.0, 20.0, 45.0, 60.0]
    ladder = dwell_ladder(x, 60.0, dwells, rng)
    assert ladder.shape == (4, x.size)
    np.testing.assert_array_equal(ladder[-1], x)  # the full dwell is the data itself
    assert np.all(np.diff(ladder, axis=0) >= 0)  # photons only accumulate
    for row, d in zip(ladder, dwells, strict=True):
        assert _poisson_gof(row, lam60 * d / 60.0) > 1e-3
    # increments of a Poisson process are independent: corr(rung 1, rung 2 - rung 1) ~ 0
    inc = ladder[1] - ladder[0]
    assert abs(np.corrcoef(ladder[0], inc)[0, 1]) < 0.02


def test_same_seed_same_thinning_and_bad_arguments(box_measurement):
    a = thin_measurement(box_measurement, 10.0, rng=4)
    b = thin_measurement(box_measurement, 10.0, rng=4)
    np.testing.assert_array_equal(a.counts, b.counts)
    assert a.dwell_s == 10.0 and np.all(a.counts <= box_measurement.counts)
    with pytest.raises(ErtiError):
        thin_counts(np.ones(3, int), 1.5)
    with pytest.raises(ErtiError):
        thin_measurement(box_measurement, 2 * box_measurement.dwell_s)
    with pytest.raises(ErtiError):
        dwell_ladder(np.ones(3, int), 10.0, [5.0, 3.0])
