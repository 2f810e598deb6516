"""Rank-normalised R-hat and bulk/tail ESS: against ArviZ, and on inputs of known answer."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from erti.inference.diagnostics import ess_bulk, ess_tail, rank_rhat, summarise_draws

with warnings.catch_warnings():
    # ArviZ 0.2x announces its refactor with a FutureWarning once a day on import
    warnings.simplefilter("ignore", FutureWarning)
    import arviz


def _ar1(rng, chains: int, draws: int, phi: float) -> np.ndarray:
    x = np.zeros((chains, draws))
    e = rng.standard_normal((chains, draws))
    x[:, 0] = e[:, 0] / math.sqrt(1 - phi * phi)
    for t in range(1, draws):
        x[:, t] = phi * x[:, t - 1] + e[:, t]
    return x


CASES = {
    "iid normal": lambda rng: rng.standard_normal((2, 500)),
    "odd draw count": lambda rng: rng.standard_normal((3, 201)),
    "AR(1) 0.9": lambda rng: _ar1(rng, 4, 400, 0.9),
    "shifted chains": lambda rng: rng.standard_normal((2, 300)) + np.array([[0.0], [3.0]]),
    "discrete with ties": lambda rng: rng.poisson(3.0, (2, 400)).astype(float),
    "heavy tails": lambda rng: rng.standard_cauchy((2, 500)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_same_numbers_as_arviz(case):
    x = CASES[case](np.random.default_rng(1))
    assert rank_rhat(x) == pytest.approx(float(arviz.rhat(x, method="rank")), rel=1e-10)
    assert ess_bulk(x) == pytest.approx(float(arviz.ess(x, method="bulk")), rel=1e-10)
    assert ess_tail(x) == pytest.approx(float(arviz.ess(x, method="tail")), rel=1e-10)


@pytest.mark.parametrize("seed", range(5))
def test_iid_chains_rhat_near_one_ess_near_the_draw_count(seed):
    x = np.random.default_rng(seed).standard_normal((2, 1000))
    d = summarise_draws(x)
    assert d.rhat < 1.01
    assert 0.8 * x.size < d.ess_bulk < 1.25 * x.size
    assert 0.6 * x.size < d.ess_tail < 1.4 * x.size


def test_ar1_ess_matches_its_integrated_autocorrelation_time():
    """AR(1) with coefficient phi: tau = (1 + phi) / (1 - phi); ESS ~ S / tau."""
    phi = 0.8
    x = _ar1(np.random.default_rng(3), 4, 5000, phi)
    expected = x.size * (1 - phi) / (1 + phi)
    assert ess_bulk(x) == pytest.approx(expected, rel=0.15)


def test_chains_in_different_modes_have_a_large_rhat():
    rng = np.random.default_rng(4)
    x = rng.standard_normal((2, 500)) + np.array([[0.0], [2.0]])
    assert rank_rhat(x) > 1.3


def test_different_spread_is_caught_by_the_tail_rhat():
    """Same location, different scale: the bulk R-hat misses it, the folded one not."""
    rng = np.random.default_rng(5)
    x = rng.standard_normal((2, 2000)) * np.array([[1.0], [3.0]])
    assert rank_rhat(x) > 1.1


def test_too_few_draws_or_one_chain_or_nan_is_nan():
    rng = np.random.default_rng(6)
    assert math.isnan(rank_rhat(rng.standard_normal((2, 3))))
    assert math.isnan(rank_rhat(rng.standard_normal((1, 100))))  # R-hat needs 2 chains
    assert not math.isnan(ess_bulk(rng.standard_normal((1, 100))))
    x = rng.standard_normal((2, 50))
    x[0, 3] = np.nan
    assert math.isnan(ess_bulk(x)) and math.isnan(rank_rhat(x))


def test_unequal_chains_are_truncated_to_the_shortest():
    rng = np.random.default_rng(7)
    a, b = rng.standard_normal(300), rng.standard_normal(200)
    d = summarise_draws([a, b])
    assert d.ess_bulk == pytest.approx(ess_bulk(np.array([a[:200], b])))


def test_constant_chains():
    assert math.isnan(rank_rhat(np.ones((2, 50))))
    assert rank_rhat(np.array([[1.0] * 50, [2.0] * 50])) == math.inf
    assert ess_bulk(np.ones((2, 50))) == 100
