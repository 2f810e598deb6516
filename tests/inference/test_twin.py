"""The twin move: its counts and proposal ratio against the formulas written out here.

Its correctness as a sampler is proven by the prior recovery test
(``test_prior_recovery.py``: every run of ``default_moves`` has it, and a twin that
forgets the offset's probability must fail); here its pieces, by brute force.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from tiny_model import TWIN, G, L, tiny_posterior

from erti.inference.moves import Twin
from erti.inference.moves.twin import twinned_count


def _state(post, wedges):
    """A state of the tiny model with ``wedges[k]`` the rows of wedge ``k``."""
    state = post.empty_state(3.0, 2.0)
    F, n = state.F.copy(), state.n.copy()
    for k, rows in enumerate(wedges):
        F[k, : len(rows)] = rows
        n[k] = len(rows)
    return state._replace(F=F, n=n)


def _twinned(wedges, D):
    return sum(
        any(0 < abs(r[0] - q[0]) <= D for j, q in enumerate(rows) if j != i)
        for rows in wedges
        for i, r in enumerate(rows)
    )


def _log_q(wedges, k, row, D, sd):
    """log of sum over parents j of (1/N)(1/2D) prod_c N(row_c | parent_c, sd_c)."""
    N = sum(len(rows) for rows in wedges)
    terms = [
        np.prod(stats.norm.pdf(row[1:], q[1:], sd)) / (N * 2 * D)
        for q in wedges[k]
        if 0 < abs(q[0] - row[0]) <= D
    ]
    return math.log(sum(terms))


WEDGES = [
    [[0.0, 0.1, 0.2, 0.0], [5.0, -0.3, 0.4, 0.1]],
    [[2.0, 0.5, -0.1, -0.2]],
    [[1.0, 0.0, 0.0, 0.3], [6.0, 0.2, 0.1, 0.0], [9.0, -0.1, 0.3, 0.2]],
]


@pytest.mark.parametrize("D", [1, 3, 5, 9])
def test_twinned_count_is_the_brute_force_count(D):
    post = tiny_posterior()
    state = _state(post, WEDGES)
    assert twinned_count(state.F, state.n, D) == _twinned(WEDGES, D)


def test_twin_and_untwin_ratios_are_the_written_out_formula():
    post = tiny_posterior()
    move = Twin(post, TWIN)
    sd = post.prior.mark_step_std
    state = _state(post, WEDGES)
    rng = np.random.default_rng(5)
    seen = {"twin": 0, "untwin": 0}
    for _ in range(400):
        prop = move.propose(state, rng)
        if prop is None:
            continue
        seen[prop.kind] += 1
        k = prop.wedge
        after = [list(map(list, rows)) for rows in WEDGES]
        after[k] = prop.rows.tolist()
        if prop.kind == "twin":
            new = prop.rows[-1]
            assert 0 <= new[0] < G and any(0 < abs(q[0] - new[0]) <= TWIN for q in WEDGES[k])
            want = -math.log(_twinned(after, TWIN)) - _log_q(WEDGES, k, new, TWIN, sd)
        else:
            (gone,) = [r for r in WEDGES[k] if r not in after[k]]
            assert any(0 < abs(q[0] - gone[0]) <= TWIN for q in after[k])
            want = _log_q(after, k, gone, TWIN, sd) + math.log(_twinned(WEDGES, TWIN))
        assert prop.log_ratio == pytest.approx(want, abs=1e-10)
    assert min(seen.values()) > 50
    assert L == 3


def test_twin_offset_in_cells_from_the_settings():
    from erti.inference.settings import ReconstructionSettings

    post = tiny_posterior()
    s = ReconstructionSettings(twin_offset_m=0.34)  # tiny model: 0.1 m cells
    assert Twin.from_settings(post, s).D == 3
    assert Twin.from_settings(post, ReconstructionSettings(twin_offset_m=0.01)).D == 1
