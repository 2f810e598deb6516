"""Checks of the fast paths of erti.forward.kernels against numpy and a fine quadrature.

The vectorised strip passes, the grouped IRF taps, the fused log-likelihood and the
allocation fallback for a short ``work`` buffer; expected values come from numpy or from
an independent midpoint quadrature of the radiometric integrand (docs/model.md).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from erti.constants import SPEED_OF_LIGHT_M_PER_S
from erti.forward import (
    convolve_irf_into,
    gaussian_irf,
    gaussian_loglik,
    model_into,
    model_loglik,
    transient_into,
    work_size,
)

HALF_C = 0.5 * SPEED_OF_LIGHT_M_PER_S
G = 0.5 * 0.95 * math.pi / 44  # wedge 22 of the 45-spot 2020 layout
SCENE = np.array([[1.1, 0.6, 1.0, 0.1], [2.4, 3.0, 0.8, -0.2]])


@pytest.mark.parametrize(("nk", "first", "last"), [(17, 114, 510), (9, 0, 40), (25, 3, 199)])
def test_grouped_taps_match_numpy(nk, first, last):
    """Support near either end of the axis and IRFs of 9-25 taps (groups of 8 + rest)."""
    rng = np.random.default_rng(nk)
    src = np.zeros(200 if last < 200 else 600)
    src[first : last + 1] = rng.uniform(size=last + 1 - first)
    irf = rng.uniform(size=nk)
    irf /= irf.sum()
    out = np.full(src.size, np.nan)
    convolve_irf_into(out, src, irf, np.zeros(0))
    np.testing.assert_allclose(out, np.convolve(src, irf, mode="same"), rtol=1e-12, atol=1e-15)


def test_model_loglik_is_model_plus_loglik():
    rng = np.random.default_rng(3)
    n = 781
    irf = gaussian_irf(300e-12, 64e-12)
    y = rng.normal(size=n)
    inv_var = rng.uniform(0.5, 2.0, size=n)
    out = np.zeros(n)
    work = np.zeros(work_size(n, 4))
    ll = model_loglik(out, SCENE, 2, 3.8, 0.5, G, 0.0, 64e-12, irf, y, inv_var, 1e4, work)
    model = np.zeros(n)
    model_into(model, SCENE, 2, 3.8, 0.5, G, 0.0, 64e-12, irf, np.zeros(work_size(n, 2)))
    np.testing.assert_array_equal(out, model)
    assert ll == pytest.approx(-0.5 * np.sum((y - 1e4 * model) ** 2 * inv_var), rel=1e-12)
    assert gaussian_loglik(model, y, inv_var, 1e4) == pytest.approx(ll, rel=1e-12)


def test_short_work_buffer_gives_the_same_transient():
    """``transient_into`` allocates its strip scratch when ``work`` is too short."""
    n = 600
    short = np.zeros(2 * 9)
    long = np.zeros(work_size(n, 2))
    a = np.zeros(n)
    b = np.zeros(n)
    transient_into(a, SCENE, 2, 3.8, 0.5, G, 0.0, 64e-12, short)
    transient_into(b, SCENE, 2, 3.8, 0.5, G, 0.0, 64e-12, long)
    np.testing.assert_array_equal(a, b)
    assert a.sum() > 0


def test_many_bins_per_strip_span_several_chunks():
    """A tall far facet at 16 ps (~1000 bins) crosses many chunks; its total is exact."""
    u, eta = 3.0, 3.5
    dt = 16e-12
    n = int(math.ceil(math.hypot(u / math.cos(G) + 0.1, eta) / (HALF_C * dt))) + 5
    out = np.zeros(n)
    transient_into(out, np.array([[u, eta, 1.0, 0.0]]), 1, 1.0, 0.0, G, 0.0, dt, np.zeros(0))
    # Whole fronto-parallel facet: 2 half strips [0, u tan g] x [0, eta] at distance u,
    # integrand u^2 z^2 / R^8, by a fine midpoint rule in x and z.
    x = (np.arange(2000) + 0.5) / 2000 * u * math.tan(G)
    z = (np.arange(4000) + 0.5) / 4000 * eta
    r2 = u * u + x[:, None] ** 2 + z[None, :] ** 2
    total = 2 * np.sum(u * u * z[None, :] ** 2 / r2**4) * (x[1] - x[0]) * (z[1] - z[0])
    assert out.sum() == pytest.approx(total, rel=1e-5)


def test_first_bin_of_a_strip_is_subdivided():
    """The bin where a strip with ``x_lo > 0`` begins is within 1 % of a fine quadrature.

    A facet whose foot lies outside the wedge (``|phi| > g``) is seen from in-plane offset
    ``x_lo = v tan(|phi| - g)``: its visible angular width grows like ``sqrt(r - x_lo)``
    inside the first bin, which one evaluation at mid-range gets wrong by ~10 %.
    """
    u, eta, phi = 0.5903599477386139, 0.7862365289582655, -0.4791686232918311
    dt = 64e-12
    v = u * math.cos(abs(phi) - G)
    x_lo, x_hi = v * math.tan(abs(phi) - G), v * math.tan(abs(phi) + G)
    n = 200
    out = np.zeros(n)
    transient_into(out, np.array([[u, eta, 1.0, phi]]), 1, 1.0, 0.0, G, 0.0, dt, np.zeros(0))
    first = int(np.flatnonzero(out)[0])
    r_lo, r_hi = HALF_C * dt * first, HALF_C * dt * (first + 1)
    # Fine midpoint rule over the strip [x_lo, x_hi] x [0, eta], restricted to the shell.
    x = x_lo + (np.arange(3000) + 0.5) / 3000 * (x_hi - x_lo)
    z = (np.arange(3000) + 0.5) / 3000 * eta
    r2 = v * v + x[:, None] ** 2 + z[None, :] ** 2
    inside = (r2 >= r_lo**2) & (r2 < r_hi**2)
    ref = np.sum(np.where(inside, v * v * z[None, :] ** 2 / r2**4, 0.0))
    ref *= (x[1] - x[0]) * (z[1] - z[0])
    assert out[first] == pytest.approx(ref, rel=0.01)
