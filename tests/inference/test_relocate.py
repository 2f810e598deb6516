"""The relocate move: its brightness model against quadrature, its reverse map exactly.

The move's correctness as a sampler (proposal ratio, Jacobian) is proven by the prior
recovery test (``test_prior_recovery.py``, with two negative controls); here its pieces.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate
from tiny_model import LOG_CANDIDATES, L, tiny_posterior

from erti.inference.moves import Relocate
from erti.inference.moves.relocate import log_facet_brightness


@pytest.mark.parametrize(("u", "eta"), [(0.5, 0.05), (1.0, 1.0), (2.5, 3.9), (4.0, 0.3), (1.2, 30)])
def test_brightness_is_the_single_bounce_integral(u, eta):
    # integral over the facet's height of cos_in cos_out (z/R)^2 / R^4 times the area
    # element's width u: z^2 u^3 / (u^2 + z^2)^4 (module docstring), by adaptive quadrature
    value, _ = integrate.quad(lambda z: z**2 * u**3 / (u**2 + z**2) ** 4, 0.0, eta, epsabs=0)
    assert math.exp(log_facet_brightness(u, eta)) == pytest.approx(value, rel=1e-9)


def test_relocate_and_its_reverse_restore_the_albedo():
    post = tiny_posterior()
    move = Relocate(post)
    state = post.empty_state(3.0, 2.0)
    F, n = state.F.copy(), state.n.copy()
    F[1, 0] = [2.0, 0.3, 0.1, -0.2]
    n[1] = 1
    state = state._replace(F=F, n=n)
    rng = np.random.default_rng(3)
    seen = 0
    for _ in range(200):
        prop = move.propose(state, rng)
        if prop is None:
            continue
        seen += 1
        new = prop.rows[0]
        assert prop.wedge == 1 and new[0] != 2.0 and new[2:].tolist() == [0.1, -0.2]
        # the log ratio is log q(t) - log q(t') of the (normalised) candidate distribution
        expected = LOG_CANDIDATES[1, 2] - LOG_CANDIDATES[1, int(new[0])]
        assert prop.log_ratio == pytest.approx(expected, abs=1e-12)
        # the reverse jump (back to cell 2) maps the albedo back exactly
        r0, step = post.data.min_range_m, post.data.range_step_m
        eta = min(math.exp(0.1), 3.0)
        u_old, u_new = r0 + 2 * step, r0 + new[0] * step
        back = new[1] + log_facet_brightness(u_new, eta) - log_facet_brightness(u_old, eta)
        assert back == pytest.approx(0.3, abs=1e-12)
    assert seen > 100  # cells other than 2 are drawn most of the time (q(2) = 3/55)
    assert L == 3
