"""Independent checks of erti.forward (no renderer): quadrature, ray casting, numpy.

The references here integrate the radiometric integrand of docs/model.md column by
column along each facet (an exact closed-form integral in z per column, a fine midpoint
rule along the facet) with visibility decided by explicit ray casting against the
nearer facets' rectangles, so they share neither the polar factorisation nor the shadow
line formula with the code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import dblquad

from erti.constants import SPEED_OF_LIGHT_M_PER_S
from erti.errors import ErtiError
from erti.forward import (
    ceiling_transient,
    convolve_irf_into,
    facet_transient,
    gaussian_loglik,
    model_into,
    transient_into,
    wedge_transient,
    work_size,
)
from erti.geometry import facet_endpoints
from erti.irf import gaussian_irf

HALF_C = 0.5 * SPEED_OF_LIGHT_M_PER_S
WEDGE = (1.25, 1.85)  # wide wedge: rotations and tilted shadows matter
G = 0.5 * (WEDGE[1] - WEDGE[0])


def _z_antiderivative(z, rho):
    """int_0^z t^2 / (rho^2 + t^2)^4 dt, by t = rho tan(T)."""
    t = np.arctan2(z, rho)
    return rho**-5 * (t / 16 + np.sin(2 * t) / 64 - np.sin(4 * t) / 64 - np.sin(6 * t) / 192)


def _blocked(points, z, nearer):
    """Whether the segment origin -> (points, z) crosses one of the ``nearer`` rectangles."""
    hit = np.zeros(points.shape[0], dtype=bool)
    for p0, p1, eta in nearer:
        # Solve origin + f (p, z) = p0 + s (p1 - p0) in plan view for f, s.
        d = p1 - p0
        det = points[:, 0] * (-d[1]) - points[:, 1] * (-d[0])
        f = (p0[0] * (-d[1]) - p0[1] * (-d[0])) / det
        s = (points[:, 0] * p0[1] - points[:, 1] * p0[0]) / det
        hit |= (f > 0) & (f < 1) & (s >= 0) & (s <= 1) & (f * z < eta)
    return hit


def column_reference(facets, edges_m, ceiling=None, num_cols=3000):
    """Per-bin transient of facets (+ ceiling) in WEDGE by columns and ray casting."""
    rects = []
    for u, eta, alb, phi in facets:
        p0, p1 = facet_endpoints(u, phi, *WEDGE)
        rects.append((u, p0, p1, eta, alb, phi))
    rects.sort(key=lambda r: r[0])
    out = np.zeros(edges_m.size - 1)
    for j, (_, p0, p1, eta, alb, phi) in enumerate(rects):
        nearer = [(q0, q1, e) for (_, q0, q1, e, _, _) in rects[:j]]
        t = (np.arange(num_cols) + 0.5) / num_cols
        pts = p0[None, :] + t[:, None] * (p1 - p0)[None, :]
        ds = np.linalg.norm(p1 - p0) / num_cols
        beta = 0.5 * (WEDGE[0] + WEDGE[1])
        n = np.array([math.cos(beta + phi), math.sin(beta + phi)])
        v = float(pts[0] @ n)  # perpendicular distance of the facet's line
        # Visible heights form [z_min, eta] per column: find z_min by bisection on rays.
        lo = np.zeros(num_cols)
        hi = np.full(num_cols, eta)
        if nearer:
            top_hidden = _blocked(pts, np.full(num_cols, eta), nearer)
            for _ in range(50):
                mid = 0.5 * (lo + hi)
                hid = _blocked(pts, mid, nearer)
                lo = np.where(hid, mid, lo)
                hi = np.where(hid, hi, mid)
            z_min = np.where(top_hidden, eta, hi)
        else:
            z_min = lo
        rho2 = np.sum(pts**2, axis=1)
        rho = np.sqrt(rho2)
        z_edge = np.sqrt(np.clip(edges_m[:, None] ** 2 - rho2[None, :], 0, None))
        z_edge = np.clip(z_edge, z_min[None, :], eta)
        # integrand albedo (v/R)^2 (z/R)^2 / R^4 = albedo v^2 z^2 / R^8
        out += alb * v * v * ds * np.diff(_z_antiderivative(z_edge, rho[None, :]), axis=0).sum(1)
    if ceiling is not None:
        zc, alb = ceiling
        num_az = 4000
        az = WEDGE[0] + (np.arange(num_az) + 0.5) * (WEDGE[1] - WEDGE[0]) / num_az
        dirs = np.stack([np.cos(az), np.sin(az)], axis=1)
        rho_far = np.full(num_az, 50.0)
        if rects:
            lo = np.zeros(num_az)
            hi = rho_far.copy()
            nearer = [(q0, q1, e) for (_, q0, q1, e, _, _) in rects]
            far_hidden = _blocked(dirs * hi[:, None], np.full(num_az, zc), nearer)
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                hid = _blocked(dirs * mid[:, None], np.full(num_az, zc), nearer)
                hi = np.where(hid, mid, hi)
                lo = np.where(hid, lo, mid)
            rho_far = np.where(far_hidden, hi, rho_far)
        big_r = np.clip(edges_m[:, None], zc, np.sqrt(rho_far**2 + zc**2)[None, :])
        # int z_c^4 / R^8 rho drho = z_c^4 [R^-6] / 6 (rho drho = R dR), per azimuth.
        dalpha = (WEDGE[1] - WEDGE[0]) / num_az
        out += alb * zc**4 / 6 * dalpha * (-np.diff(big_r**-6.0, axis=0)).sum(1)
    return out


def _edges(bin_width_s, num_bins):
    return HALF_C * bin_width_s * np.arange(num_bins + 1)


def _rel_l1(a, b):
    return np.abs(a - b).sum() / np.abs(b).sum()


@pytest.mark.parametrize(
    ("u", "eta", "phi"), [(0.5, 0.3, 0.0), (1.1, 0.6, 0.1), (2.0, 1.5, -0.6), (3.0, 2.0, 0.9)]
)
def test_single_facet_total_matches_dblquad(u, eta, phi):
    """The sum over bins is the integral over the whole rectangle (scipy dblquad)."""
    p0, p1 = facet_endpoints(u, phi, *WEDGE)
    length = float(np.linalg.norm(p1 - p0))
    e = (p1 - p0) / length
    beta = 0.5 * (WEDGE[0] + WEDGE[1])
    v = math.cos(beta + phi) * p0[0] + math.sin(beta + phi) * p0[1]

    def integrand(z, s):
        p = p0 + s * e
        big_r2 = p @ p + z * z
        return v * v * z * z / big_r2**4

    total, _ = dblquad(integrand, 0, length, 0, eta, epsabs=0, epsrel=1e-9)
    dt = 16e-12
    n = int(math.ceil((math.hypot(u + length, eta) + 0.1) / (HALF_C * dt)))
    closed = facet_transient(u, eta, 1.0, phi, G, 0.0, dt, n)
    assert closed.sum() == pytest.approx(total, rel=2e-4)


@pytest.mark.parametrize(
    ("facets", "ceiling", "bin_ps"),
    [
        ([[1.1, 0.6, 1.0, 0.0]], None, 64),
        ([[2.0, 1.2, 0.5, -0.5]], None, 16),
        ([[1.1, 0.6, 1.0, 0.0], [2.4, 3.0, 0.8, 0.0]], None, 16),  # top of the far one visible
        ([[1.0, 0.8, 1.0, 0.6], [2.5, 2.5, 1.0, 0.0]], None, 64),  # tilted shadow
        ([[1.0, 2.0, 1.0, 0.0], [2.0, 1.5, 1.0, 0.3]], None, 64),  # far one wholly hidden
        ([[0.8, 0.5, 1.0, 0.3], [1.6, 1.2, 1.0, -0.2], [3.0, 2.8, 1.0, 0.1]], None, 16),
        ([], (2.5, 0.6), 64),
        ([[1.5, 1.5, 1.0, 0.0]], (2.5, 0.6), 64),
        ([[2.0, 2.0, 1.0, 0.7], [1.2, 0.9, 1.0, -0.3]], (2.6, 0.8), 16),
    ],
)
def test_per_bin_matches_column_reference(facets, ceiling, bin_ps):
    dt = bin_ps * 1e-12
    n = int(6.0 / (HALF_C * dt))
    ref = column_reference(facets, _edges(dt, n), ceiling)
    closed = wedge_transient(np.array(facets).reshape(-1, 4), ceiling, G, 0.0, dt, n)
    assert _rel_l1(closed, ref) < 0.005


def test_facet_order_does_not_matter():
    facets = np.array([[3.0, 2.8, 1.0, 0.1], [0.8, 0.5, 1.0, 0.3], [1.6, 1.2, 1.0, -0.2]])
    a = wedge_transient(facets, (2.9, 0.5), G, 0.0, 64e-12, 300)
    b = wedge_transient(facets[[1, 2, 0]], (2.9, 0.5), G, 0.0, 64e-12, 300)
    np.testing.assert_array_equal(a, b)


def test_occlusion_only_removes_light():
    near, far = [1.0, 0.8, 1.0, 0.6], [2.5, 2.5, 1.0, 0.0]
    both = wedge_transient([near, far], None, G, 0.0, 64e-12, 300)
    apart = wedge_transient([near], None, G, 0.0, 64e-12, 300) + wedge_transient(
        [far], None, G, 0.0, 64e-12, 300
    )
    assert np.all(both <= apart + 1e-15)
    assert both.sum() < 0.9 * apart.sum()


def test_width_factor_scales_the_ceiling():
    a = wedge_transient([], (2.5, 1.0), G, 0.0, 64e-12, 300)
    b = wedge_transient([], (2.5, 1.0), G, 0.0, 64e-12, 300, width_factor=2.0)
    np.testing.assert_allclose(b, 2 * a, rtol=1e-12)


def test_ceiling_total_is_analytic():
    """Unoccluded ceiling up to range R: 2g albedo z^4 (z^-6 - R^-6) / 6."""
    dt, n, zc = 64e-12, 500, 2.5
    closed = ceiling_transient(zc, 0.7, G, 0.0, dt, n)
    r_end = HALF_C * dt * n
    assert closed.sum() == pytest.approx(2 * G * 0.7 * zc**4 * (zc**-6 - r_end**-6) / 6, 1e-12)


def test_time_offset_shifts_bins():
    a = facet_transient(1.1, 0.6, 1.0, 0.0, G, 0.0, 64e-12, 200)
    b = facet_transient(1.1, 0.6, 1.0, 0.0, G, 10 * 64e-12, 64e-12, 190)
    np.testing.assert_allclose(b, a[10:], rtol=1e-9, atol=1e-15)


def test_convolution_matches_numpy():
    rng = np.random.default_rng(1)
    src = np.zeros(200)
    src[40:150] = rng.uniform(size=110)
    src[0] = 1.0  # near the start: taps falling off the axis are dropped
    irf = rng.uniform(size=9)
    irf /= irf.sum()
    out = np.zeros(200)
    convolve_irf_into(out, src, irf, np.zeros(0))
    np.testing.assert_allclose(out, np.convolve(src, irf, mode="same"), rtol=1e-12, atol=1e-15)


def test_model_into_applies_irf():
    facets = np.array([[1.1, 0.6, 1.0, 0.1], [2.4, 3.0, 0.8, -0.2]])
    irf = gaussian_irf(300e-12, 64e-12)
    out = np.zeros(600)
    work = np.zeros(work_size(600, 2))
    model_into(out, facets, 2, 3.8, 0.5, G, 0.0, 64e-12, irf, work)
    bare = np.zeros(600)
    transient_into(bare, facets, 2, 3.8, 0.5, G, 0.0, 64e-12, np.zeros(2 * 9))
    np.testing.assert_allclose(out, np.convolve(bare, irf, mode="same"), rtol=1e-10, atol=1e-16)


def test_gaussian_loglik_matches_numpy():
    rng = np.random.default_rng(2)
    m, y, iv = rng.uniform(size=(3, 50))
    expected = -0.5 * np.sum((y - 3.0 * m) ** 2 * iv)
    assert gaussian_loglik(m, y, iv, 3.0) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(
    ("facets", "ceiling", "g", "match"),
    [
        ([[1.0, 1.0, 1.0]], None, G, "shape"),
        ([[-1.0, 1.0, 1.0, 0.0]], None, G, "distance_m"),
        ([[1.0, 0.0, 1.0, 0.0]], None, G, "height_m"),
        ([[1.0, 1.0, -1.0, 0.0]], None, G, "albedo"),
        ([[1.0, 1.0, 1.0, 1.4]], None, G, "orientation"),
        ([], (0.0, 1.0), G, "ceiling height"),
        ([], (2.0, 1.0), 2.0, "half-angle"),
        ([[np.nan, 1.0, 1.0, 0.0]], None, G, "NaN"),
    ],
)
def test_bad_input_raises(facets, ceiling, g, match):
    with pytest.raises(ErtiError, match=match):
        wedge_transient(facets, ceiling, g, 0.0, 64e-12, 100)
