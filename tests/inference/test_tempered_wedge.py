"""The tempered wedge move keeps the posterior: a chain made mostly of it agrees with a
plain chain.

On the tiny model with a likelihood (noiseless data of one facet in wedge 1, so the
posterior differs clearly from the prior and from its tempered versions), a chain whose
moves are mostly tempered transitions and a plain chain without them (whose correctness
the prior-recovery test establishes; that test also runs the move, with the likelihood
off) must give the same expectations within Monte Carlo error (batch means), at the
posterior and at a tempered target (inverse temperature 0.5, which the move reads from
the sampler). A negative control, the move's path end always accepted (its tempering
factors dropped), must be caught by the same comparison.
"""

from __future__ import annotations

import numpy as np
import pytest
from tiny_model import chains_z, default_moves, tempered_wedge, tiny_posterior_with_data

from erti.errors import ErtiError
from erti.inference.moves import Move, TemperedWedge
from erti.inference.moves.tempered_wedge import bin_of_cell, onset_log_q, tempered_ladder
from erti.inference.sampler import run_chain

NUM_MOVES = 120_000
THIN = 20
Z_LIMIT = 4.5


def _features(res) -> dict[str, np.ndarray]:
    occupied1 = np.array([np.any(idx == 1) for idx, _ in res.samples], float)
    # the range cell and log albedo of wedge 1's nearest facet (NaN-free: 0 if empty)
    cell1, albedo1 = [], []
    for idx, rows in res.samples:
        r = rows[idx == 1]
        cell1.append(r[:, 0].min() if r.size else 0.0)
        albedo1.append(r[np.argmin(r[:, 0]), 1] if r.size else 0.0)
    return {
        "num_facets": res.trace_num_facets.astype(float),
        "wedge1_occupied": occupied1,
        "wedge1_cell": np.array(cell1),
        "wedge1_log_albedo": np.array(albedo1),
    }


def _z(a, b) -> dict[str, float]:
    return chains_z(a, b, _features)


def _tt(post, guided: bool = False) -> TemperedWedge:
    return tempered_wedge(post, max_temperature=20.0, steps=2, guided=guided)


class _PathEndAlwaysTaken(Move):
    """The tempered transition with its tempering factors dropped: the end is always taken."""

    name = "tempered_wrong"

    def __init__(self, post) -> None:
        self.post, self.inner = post, _tt(post)

    def propose(self, state, rng):
        prop = self.inner.propose(state, rng)
        if prop is None:
            return None
        d_prior, ll = self.post.evaluate_wedge(state, prop.wedge, prop.rows)
        return prop._replace(log_ratio=-(d_prior + ll - state.loglik[prop.wedge]))


def _run(moves, weights, seed, beta=1.0, num_moves=NUM_MOVES):
    post = moves[0].post
    return run_chain(
        post,
        post.empty_state(3.0, 2.0),
        moves,
        weights,
        num_moves,
        np.random.default_rng(seed),
        burn_in=2000,
        thin=THIN,
        inverse_temperature=beta,
    )


def _plain(post):
    return default_moves(post)  # every move but the tempered wedge


@pytest.fixture(scope="module", params=[1.0, 0.5], ids=["posterior", "tempered-target"])
def target(request):
    beta = request.param
    post = tiny_posterior_with_data()
    moves, weights = _plain(post)
    plain = _run(moves, weights, 1, beta, 3 * NUM_MOVES)
    # the likelihood matters: wedge 1 is occupied far more often than under the prior
    assert _features(plain)["wedge1_occupied"].mean() > 0.6
    return post, beta, plain


def test_ladder_is_geometric_below_the_chain():
    np.testing.assert_allclose(tempered_ladder(4, 16.0), [0.5, 0.25, 0.125, 1 / 16])


@pytest.mark.slow
@pytest.mark.parametrize("guided", [False, True], ids=["births-from-q_k", "guided-births"])
def test_tempered_transitions_sample_the_target(target, guided):
    post, beta, plain = target
    moves, weights = _plain(post)
    res = _run([*moves, _tt(post, guided)], [*weights, 3.0], 2, beta)
    accepted, proposed = res.acceptance["tempered"]
    assert proposed > 0.5 * NUM_MOVES and 0.05 < accepted / proposed < 0.98
    z = _z(res, plain)
    assert max(z.values()) < Z_LIMIT, z


@pytest.mark.slow
def test_negative_control_path_end_always_taken_is_caught(target):
    post, beta, plain = target
    moves, weights = _plain(post)
    res = _run([*moves, _PathEndAlwaysTaken(post)], [*weights, 3.0], 2, beta)
    z = _z(res, plain)
    assert max(z.values()) > Z_LIMIT, z


def test_needs_the_gaussian_likelihood():
    post = tiny_posterior_with_data()
    post.likelihood = "skellam"
    with pytest.raises(ErtiError, match="tempered_wedge needs likelihood: gaussian"):
        tempered_wedge(post)


def test_onset_distribution_against_a_direct_computation():
    """``onset_log_q`` against the formula computed here with numpy, on a residual with
    one unexplained step: normalised, and largest on the cells of the step's bin."""
    post = tiny_posterior_with_data()
    d = post.data
    T, G = d.y.shape[1], d.num_cells
    model = np.zeros(T)
    y = np.zeros(T)
    y[19:] = 3.0  # unexplained light starting at bin 19 (which holds a cell)
    d = d._replace(y=np.tile(y, (d.y.shape[0], 1)), inv_var=np.ones_like(d.y))
    cells, per_bin = bin_of_cell(d)
    # a facet at the cell's range starts returning light at 2 r / c: its bin, here
    r = d.min_range_m + d.range_step_m * np.arange(G)
    expected_bins = np.floor((2 * r / 299_792_458.0 - d.first_bin_s) / d.bin_width_s)
    expected_bins[(expected_bins < 0) | (expected_bins >= T)] = -1
    np.testing.assert_array_equal(cells, expected_bins)
    lq = onset_log_q(d, 1, model, 0.05, cells, per_bin, np.empty(G))
    z = y.copy()
    o = np.array(
        [(z[b : b + 3].sum() - z[max(b - 3, 0) : b].sum()) / np.sqrt(6.0) for b in range(T)]
    )
    s2 = np.maximum(o, 0.0) ** 2
    n_b = np.bincount(cells[cells >= 0], minlength=T).astype(float)
    np.testing.assert_array_equal(per_bin, n_b)
    held = n_b > 0
    q = np.full(G, 0.05 / G)
    inside = cells >= 0
    q[inside] += 0.95 * s2[cells[inside]] / (s2[held].sum() * n_b[cells[inside]])
    np.testing.assert_allclose(np.exp(lq), q, rtol=1e-12)
    assert np.exp(lq).sum() == pytest.approx(1.0)
    assert set(cells[np.exp(lq) == np.exp(lq).max()]) == {19}
