"""Split R-hat (Gelman et al., Bayesian Data Analysis, 3rd ed., eq. 11.4).

Each chain is cut into two halves; with ``m`` half-chains of ``n`` draws,
``W`` = mean of the half-chains' variances, ``B = n/(m-1) sum_j (mean_j - mean)^2``,
``var+ = (n-1)/n W + B/n`` and ``R-hat = sqrt(var+ / W)``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from erti.inference.summary import split_rhat


def test_hand_computed_bda3_eq_11_4():
    # chains [1, 2, 3, 4] and [2, 4, 6, 8] -> halves [1, 2], [3, 4], [2, 4], [6, 8], n = 2:
    # means 1.5, 3.5, 3, 7 (grand mean 3.75); variances 0.5, 0.5, 2, 2 -> W = 1.25;
    # B = 2/3 * (2.25^2 + 0.25^2 + 0.75^2 + 3.25^2) = 2/3 * 16.25 = 65/6;
    # var+ = 1/2 * 1.25 + (65/6)/2 = 145/24; R-hat = sqrt(var+ / W) = sqrt(29/6)
    got = split_rhat([np.array([1.0, 2.0, 3.0, 4.0]), np.array([2.0, 4.0, 6.0, 8.0])])
    assert got == pytest.approx(math.sqrt(29.0 / 6.0), rel=1e-12)


def test_single_chain_is_compared_with_itself():
    # [0, 1, 0, 1, 5, 6, 5, 6]: halves [0, 1, 0, 1] and [5, 6, 5, 6], n = 4;
    # W = 1/3 (each half's variance), B = 4/1 * ((0.5 - 3)^2 + (5.5 - 3)^2) = 50;
    # var+ = 3/4 * 1/3 + 50/4 = 12.75; R-hat = sqrt(12.75 * 3) = sqrt(38.25)
    got = split_rhat([np.array([0.0, 1.0, 0.0, 1.0, 5.0, 6.0, 5.0, 6.0])])
    assert got == pytest.approx(math.sqrt(38.25), rel=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_iid_normal_chains_agree(seed):
    rng = np.random.default_rng(seed)
    chains = [rng.normal(size=2000) for _ in range(4)]
    assert abs(split_rhat(chains) - 1.0) < 0.05


@pytest.mark.parametrize("seed", range(3))
def test_chains_with_shifted_means_disagree(seed):
    """Negative control: two chains of N(0, 1) and two of N(1, 1)."""
    rng = np.random.default_rng(seed)
    chains = [rng.normal(size=2000) + shift for shift in (0.0, 0.0, 1.0, 1.0)]
    assert split_rhat(chains) > 1.1


def test_a_trend_within_one_chain_is_caught_by_splitting():
    """Negative control: each chain drifts from mean 0 to mean 1 (not stationary)."""
    rng = np.random.default_rng(7)
    drift = np.linspace(0.0, 3.0, 2000)
    chains = [rng.normal(size=2000) + drift for _ in range(2)]
    assert split_rhat(chains) > 1.1


def test_too_few_draws_is_nan():
    assert math.isnan(split_rhat([np.array([1.0, 2.0, 3.0]), np.array([1.0, 2.0, 4.0])]))


def _facet(diagnostics):
    from erti.reconstruction import FacetEstimate

    return FacetEstimate(0, 1.0, 1.0, 1.0, 0.0, (0.0, 1.0), (0.1, 1.0), diagnostics=diagnostics)


def test_shadow_only_needs_little_own_light_and_a_large_shadow():
    from erti.reconstruction import OWN_LIGHT_SIGMAS, SHADOW_SIGMAS

    noise = 20.0

    def light(own, shadow, n=noise):
        return _facet(
            {"light": {"own_counts": own, "shadow_counts": shadow, "bin_noise_counts": n}}
        )

    assert light(0.9 * OWN_LIGHT_SIGMAS * noise, 1.1 * SHADOW_SIGMAS * noise).shadow_only
    assert not light(1.1 * OWN_LIGHT_SIGMAS * noise, 10 * SHADOW_SIGMAS * noise).shadow_only
    assert not light(0.0, 0.9 * SHADOW_SIGMAS * noise).shadow_only
    assert not light(0.0, 500.0, math.nan).shadow_only
    assert not _facet({}).shadow_only


def _stats_with_matches(present: list[list[bool]]):
    from erti.inference.summary import FacetStatistics

    rng = np.random.default_rng(0)
    matched = []
    for flags in present:
        m = np.full((len(flags), 4), np.nan)
        m[np.array(flags)] = rng.normal(1.0, 0.01, size=(int(np.sum(flags)), 4))
        matched.append(m)
    row = np.array([1.0, 1.0, 1.0, 0.0])
    total = sum(map(sum, present)) / sum(map(len, present))
    return FacetStatistics(0, row, row, np.zeros(4), total, 1.0, tuple(matched))


def test_existence_per_chain_and_a_split_between_chains():
    from erti.inference.assemble import facet_diagnostics

    def existence_split(d):
        return _facet(d).existence_split

    always, never = [True] * 10, [False] * 10
    d = facet_diagnostics(_stats_with_matches([always, [True, True] + [False] * 8]))
    assert d["existence"] == {"chain_0": 1.0, "chain_1": 0.2}
    assert existence_split(d)
    d = facet_diagnostics(_stats_with_matches([always, never]))
    assert d["existence"] == {"chain_0": 1.0, "chain_1": 0.0} and existence_split(d)
    half = [True, False] * 5
    d = facet_diagnostics(_stats_with_matches([half, [True] * 9 + [False]]))
    assert d["existence"] == {"chain_0": 0.5, "chain_1": 0.9} and not existence_split(d)
    assert not existence_split(facet_diagnostics(_stats_with_matches([always])))


def test_reaches_ceiling_probability_counts_the_capped_samples():
    """Of 40 samples of one facet, those whose height exp(h) is at least their own
    ceiling reach it: 15 of 40, counted by hand."""
    from tiny_model import L, tiny_posterior

    from erti.inference.assemble import facet_diagnostics
    from erti.inference.sampler import ChainResult
    from erti.inference.state import State
    from erti.inference.summary import facet_statistics

    post = tiny_posterior()
    row = np.array([5.0, 0.0, math.log(2.0), 0.0])
    F = np.zeros((L, 4, 4))
    F[0, 0] = row
    n = np.array([1, 0, 0], np.int64)
    state = State(F, n, 3.0, 1.0, np.zeros(L), 0.0)
    rng = np.random.default_rng(1)
    chains, reached = [], 0
    for _ in range(2):
        ceilings = rng.uniform(2.5, 3.5, 20)
        heights = np.where(np.arange(20) < 7 + len(chains), ceilings * 1.2, ceilings * 0.8)
        reached += int(np.sum(heights >= ceilings))
        samples = [(np.array([0]), np.array([[5.0, 0.0, math.log(h), 0.0]])) for h in heights]
        chains.append(
            ChainResult(
                final=state,
                map_state=state,
                map_log_posterior=0.0,
                trace_log_posterior=np.zeros(20),
                trace_num_facets=np.ones(20, np.int64),
                trace_ceiling=np.column_stack([ceilings, np.ones(20)]),
                samples=samples,
            )
        )
    (stats,) = facet_statistics(state, post, chains, match_radius_m=0.2)
    assert reached == 15
    assert stats.reaches_ceiling == pytest.approx(15 / 40)
    assert facet_diagnostics(stats)["reaches_ceiling"]["probability"] == pytest.approx(15 / 40)
    assert _facet(facet_diagnostics(stats)).reaches_ceiling_probability == pytest.approx(15 / 40)
    assert math.isnan(_facet({}).reaches_ceiling_probability)
    # and it survives the result's JSON (whose facet diagnostics are {statistic: {name: x}})
    import json

    from erti.reconstruction import Reconstruction, WedgeInfo

    r = Reconstruction(
        "x.mat", (WedgeInfo(0, 3.0, 3.1),), None, (_facet(facet_diagnostics(stats)),), 0.0
    )
    back = Reconstruction.from_dict(json.loads(json.dumps(r.to_dict())))
    assert back.facets[0].reaches_ceiling_probability == pytest.approx(15 / 40)
