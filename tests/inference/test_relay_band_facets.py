"""The relay band placed on the sampled facets (docs/model.md, N.7) against independent
computations.

Its table of columns must be the single-distance quadrature of :func:`band_transient`
(itself checked against adaptive quadrature in test_nuisance.py), blurred and gated; the
column of a wedge is the sum over its facets of the table's entry at each facet's
distance times the share of the band's Gaussian in elevation the facet shows above the
nearer ones; and the likelihood with it (alone, with the tail, with the tail and the
occluded ceiling) must equal the dense multivariate normal density.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_occluded_ceiling import (
    CEILING,
    ROWS,
    L,
    T,
    _data,
    _dense,
    _dense_density,
    _fixed_fields,
    _physical,
)

from erti.errors import ErtiError
from erti.inference.nuisance import band_spans, band_table, band_transient, band_transients
from erti.inference.run import build_posterior
from erti.inference.settings import ReconstructionSettings

E0, W = 18.0, 4.0


def test_band_transients_are_the_single_distance_quadrature():
    edges = np.arange(0.6, 7.5, 0.0096)
    d = np.array([0.8, 1.13, 1.73, 2.6, 4.4])
    many = band_transients(d, edges, E0, W)
    for i, di in enumerate(d):
        one = band_transient(float(di), edges, E0, W)
        np.testing.assert_allclose(many[i], one, rtol=0, atol=1e-5 * one.max())


def test_table_entries_are_blurred_gated_columns():
    centres = 0.6 + 0.0096 * (np.arange(500) + 0.5)
    irf = np.array([0.1, 0.2, 0.4, 0.2, 0.1])
    eff = np.clip(np.arange(500) / 20.0, 0.0, 1.0)
    table, r0, step = band_table(centres, irf, eff, E0, W)
    edges = np.concatenate([centres - 0.0048, [centres[-1] + 0.0048]])
    for j in (40, 200, 500):
        want = np.convolve(band_transient(r0 + j * step, edges, E0, W), irf, "same") * eff
        np.testing.assert_allclose(table[j], want, rtol=0, atol=1e-5 * want.max())


def _with_band(d, rng):
    r = 0.5 * 299792458.0 * (d.first_bin_s + d.bin_width_s * (np.arange(T) + 0.5))
    table, r0, step = band_table(r, d.irf, d.tail_efficiency, E0, W)
    lo, hi = band_spans(table)
    assert np.all(table[np.arange(T)[None, :] < lo[:, None]] == 0)  # the spans hold it all
    assert np.all(table[np.arange(T)[None, :] >= hi[:, None]] == 0)
    return d._replace(
        band_table=table,
        band_lo=lo,
        band_hi=hi,
        band_r0=r0,
        band_step=step,
        band_e0=math.radians(E0),
        band_w=math.radians(W),
        band_scale=2.0 * d.gain * d.model_half_angle_rad * rng.uniform(0.5, 2.0, size=L),
        band_mean=0.1,
        band_std=0.8,
    )


def _band_column(d, k, phys) -> np.ndarray:
    """The rule written out: each facet's share of the band's Gaussian in elevation
    between the tops of the nearer facets and its own top (scipy's normal CDF), times the
    wedge's scale and the facet's albedo, times the mean over three rays across the wedge
    (at -2g/3, 0, 2g/3 from the bisector) of ``r table(r)``, ``r`` the facet's distance
    along the ray, the table interpolated linearly."""
    from scipy.stats import norm

    g = d.model_half_angle_rad[k]
    out = np.zeros(T)
    for f in phys:
        tops = [math.atan2(h[1], h[0]) for h in phys if h[0] < f[0]]
        lo, hi = max(tops, default=0.0), math.atan2(f[1], f[0])
        if hi <= lo:
            continue
        share = norm.cdf(hi, math.radians(E0), math.radians(W)) - norm.cdf(
            lo, math.radians(E0), math.radians(W)
        )
        foot = f[0] * math.cos(abs(f[3]) - g) if abs(f[3]) > g else f[0]
        for delta in (-2 * g / 3, 0.0, 2 * g / 3):
            r = foot / math.cos(delta - f[3])
            x = (r - d.band_r0) / d.band_step
            j = int(math.floor(x))
            table = (j + 1 - x) * d.band_table[j] + (x - j) * d.band_table[j + 1]
            out += share * d.band_scale[k] * f[2] * r * table / 3
    return out


@pytest.mark.parametrize("rows_case", ["near tall", "near low"])
def test_column_sits_on_the_facet_above_the_band(rows_case):
    rng = np.random.default_rng(4)
    d = _with_band(_data(1, rng, tail=False, occl=(0.0, 0.0)), rng)
    post = build_posterior(d, ReconstructionSettings())
    rows = ROWS.copy()
    if rows_case == "near low":
        rows[0, 2] = math.log(0.2)  # 0.2 m at 1.0 m: 11 deg, below the band's 18 deg
    phys = _physical(rows)
    for k in range(L):
        got = post.band_column(k, rows, CEILING[0])
        np.testing.assert_allclose(got, _band_column(d, k, phys), rtol=1e-12, atol=1e-9)
    # a near facet below the band (11 deg: 5 % of its Gaussian, from 1.0 m) adds little,
    # one through it (27 deg: 98 %) almost all
    r = 0.5 * 299792458.0 * (d.first_bin_s + d.bin_width_s * (np.arange(T) + 0.5))
    col = post.band_column(0, rows, CEILING[0])
    near = col[r < 1.5].sum() / col.sum()
    assert near < 0.15 if rows_case == "near low" else near > 0.95
    assert not post.band_column(0, rows[:0], CEILING[0]).any()  # no facets, no band


@pytest.mark.parametrize("tail, occl", [(False, 0.0), (True, 0.0), (True, 0.3)])
@pytest.mark.parametrize("J", [0, 2])
def test_marginal_with_band_matches_dense_multivariate_normal(J, tail, occl):
    rng = np.random.default_rng(21 + J + 3 * tail + 7 * (occl > 0))
    d = _with_band(_data(J, rng, tail=tail, occl=(0.4, occl)), rng)
    post = build_posterior(d, ReconstructionSettings())
    phys = _physical(ROWS)
    for k in range(L):
        extra = (_band_column(d, k, phys), d.band_mean, d.band_std)
        want = _dense(d, k, extra=extra)
        assert post.wedge_loglik(k, ROWS, *CEILING) == pytest.approx(want, rel=1e-9, abs=1e-6)


def _with_data(d, y):
    """``d`` with the data ``y``; the fixed columns' data-dependent fields recomputed."""
    if d.nuis_b0.shape[0] == 0:
        return d._replace(y=y)
    return d._replace(y=y, **_fixed_fields(d.nuis_basis, d.nuis_mean, d.nuis_std, y, d.inv_var))


@pytest.mark.parametrize("mean", [0.0, 0.8])
@pytest.mark.parametrize("J, tail", [(0, False), (2, True)])
@pytest.mark.parametrize("shift", [0.0, -1.5, 3.0])
def test_positive_band_marginal_is_the_quadrature_over_the_gain(J, tail, mean, shift):
    """With the gain's prior truncated to >= 0 the marginal is
    ``log int_0^inf N(beta; m, s^2) / Phi(m/s) p(y | beta) dbeta`` (scipy's adaptive
    quadrature over the band's amplitude, every other column marginalised densely at each
    ``beta``), and the reported posterior mean of the gain that integral's first moment.
    ``shift`` moves the data along the band's column (its light added or taken out), so
    that the unconstrained optimum lies on either side of 0."""
    from scipy import integrate
    from scipy.stats import norm

    rng = np.random.default_rng(31 + J)
    d = _with_band(_data(J, rng, tail=tail, occl=(0.0, 0.0)), rng)
    d = d._replace(band_mean=mean, band_std=0.8, band_positive=True)
    phys = _physical(ROWS)
    for k in range(L):
        column = _band_column(d, k, phys)
        y = d.y.copy()
        y[k] = y[k] + shift * column
        dk = _with_data(d, y)
        post = build_posterior(dk, ReconstructionSettings())
        # every other column marginalised (the dense normal), the band's amplitude held at
        # beta: its light moved out of the data
        normal = _dense_density(dk, k)

        def _loglik_band_fixed(dk, k, beta, column, normal=normal):
            return normal(dk.y[k] - beta * column)

        # the integrand's scale, from three evaluations (log p(y | beta) is quadratic in
        # beta): the quadrature runs over [0, mode + 40 widths] with a break at one width
        l0, l1, l2 = (_loglik_band_fixed(dk, k, b, column) for b in (-1.0, 0.0, 1.0))
        curv = -(l0 - 2 * l1 + l2) + 1 / 0.8**2
        width = 1 / math.sqrt(curv)
        mode = (0.5 * (l2 - l0) + mean / 0.8**2) / curv
        upper = max(mode, 0.0) + 40 * width
        peak = _loglik_band_fixed(dk, k, max(mode, 0.0), column)

        def density(b, dk=dk, k=k, column=column, peak=peak):
            prior = norm.pdf(b, mean, 0.8) / norm.cdf(mean / 0.8)
            return prior * math.exp(_loglik_band_fixed(dk, k, b, column) - peak)

        opts = dict(epsabs=0, limit=400, points=[width, max(mode, width)])
        mass, _ = integrate.quad(density, 0.0, upper, epsrel=1e-11, **opts)
        first, _ = integrate.quad(lambda b: b * density(b), 0.0, upper, epsrel=1e-10, **opts)
        got = post.wedge_loglik(k, ROWS, *CEILING)
        assert got == pytest.approx(peak + math.log(mass), rel=1e-9, abs=1e-6)
        _, beta = post.wedge_fit(k, ROWS, *CEILING)
        assert beta[-1] == pytest.approx(first / mass, rel=1e-6, abs=1e-9)
        assert beta[-1] > 0


def test_positive_band_is_the_unconstrained_marginal_far_from_zero():
    """A gain whose posterior lies far above 0 is hardly touched by the truncation: the
    two marginals differ by ``log Phi(m/s) - log Phi(0) ~ log 2``."""
    rng = np.random.default_rng(40)
    d = _with_band(_data(0, rng, tail=False, occl=(0.0, 0.0)), rng)
    d = d._replace(band_mean=0.0, band_std=5.0)
    phys = _physical(ROWS)
    column = _band_column(d, 0, phys)
    y = d.y.copy()
    y[0] = y[0] + 20.0 * column
    d = d._replace(y=y)
    free = build_posterior(d, ReconstructionSettings()).wedge_loglik(0, ROWS, *CEILING)
    pos = build_posterior(d._replace(band_positive=True), ReconstructionSettings())
    assert pos.wedge_loglik(0, ROWS, *CEILING) - free == pytest.approx(math.log(2), abs=1e-6)


def test_log_ndtr_against_scipy():
    from scipy import special

    from erti.inference.posterior import log_ndtr

    for x in (-300.0, -40.0, -35.01, -34.99, -8.0, -1.0, 0.0, 0.5, 3.0, 12.0, 40.0):
        assert log_ndtr(x) == pytest.approx(float(special.log_ndtr(x)), rel=1e-11, abs=1e-15)


def test_follows_facets_is_validated():
    with pytest.raises(ErtiError, match="relay_band_follows_facets"):
        ReconstructionSettings(relay_band_follows_facets="yes")
    with pytest.raises(ErtiError, match="relay_band_gain_prior_std"):
        ReconstructionSettings(relay_band_gain_prior_std=0.0)
    with pytest.raises(ErtiError, match="relay_band_gain_prior_std must be in \\[1e-6, 1e6\\]"):
        ReconstructionSettings(relay_band_gain_prior_std=1e300)
    with pytest.raises(ErtiError, match="relay_band_gain_positive"):
        ReconstructionSettings(relay_band_gain_positive=1)
    s = ReconstructionSettings(relay_band_follows_facets=True)
    assert s.relay_band_params is None  # no fixed column then
