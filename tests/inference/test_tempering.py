"""Replica exchange keeps the posterior: its cold replica agrees with a plain long chain.

On the tiny model with a likelihood (noiseless data of one facet, so the posterior
differs from the prior and from its tempered versions), the cold replica of a
3-rung ladder and a plain chain (whose correctness the prior-recovery test
establishes) must give the same expectations within Monte Carlo error (batch means).
A negative control, swaps always accepted (a wrong ratio), must be caught by the same
comparison.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from tiny_model import chains_z, default_moves, tiny_posterior_with_data

from erti.inference.sampler import run_chain
from erti.inference.tempering import geometric_ladder, run_tempered

NUM_MOVES = 120_000
THIN = 20
Z_LIMIT = 4.5


def _features(res) -> dict[str, np.ndarray]:
    occupied1 = np.array([np.any(idx == 1) for idx, _ in res.samples], float)
    return {"num_facets": res.trace_num_facets.astype(float), "wedge1_occupied": occupied1}


def _z(a, b) -> dict[str, float]:
    return chains_z(a, b, _features)


@pytest.fixture(scope="module")
def plain():
    post = tiny_posterior_with_data()
    moves, weights = default_moves(post)
    res = run_chain(
        post,
        post.empty_state(3.0, 2.0),
        moves,
        weights,
        3 * NUM_MOVES,
        np.random.default_rng(1),
        burn_in=2000,
        thin=THIN,
    )
    # the likelihood matters: wedge 1 is occupied far more often than under the prior
    assert _features(res)["wedge1_occupied"].mean() > 0.8
    return res


def _tempered(rule=None):
    post = tiny_posterior_with_data()
    moves, weights = default_moves(post)
    kwargs = {} if rule is None else {"swap_log_ratio": rule}
    return run_tempered(
        post,
        post.empty_state(3.0, 2.0),
        moves,
        weights,
        NUM_MOVES,
        np.random.default_rng(2),
        betas=geometric_ladder(3, 20.0),
        swap_every=3,
        burn_in=2000,
        thin=THIN,
        **kwargs,
    )


def test_geometric_ladder():
    np.testing.assert_allclose(geometric_ladder(3, 16.0), [1.0, 0.25, 1 / 16])
    np.testing.assert_array_equal(geometric_ladder(1, 16.0), [1.0])


@pytest.mark.slow
def test_cold_replica_samples_the_posterior(plain):
    res = _tempered()
    assert np.all(res.swaps[:, 0] > 0)  # swaps do happen
    z = _z(res.chain, plain)
    assert max(z.values()) < Z_LIMIT, z


@pytest.mark.slow
def test_negative_control_swaps_always_accepted_is_caught(plain):
    res = _tempered(rule=lambda bi, bj, li, lj: math.inf)
    z = _z(res.chain, plain)
    assert max(z.values()) > Z_LIMIT, z
