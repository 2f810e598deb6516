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
from test_occluded_ceiling import CEILING, ROWS, L, T, _data, _dense, _physical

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


def test_follows_facets_is_validated():
    with pytest.raises(ErtiError, match="relay_band_follows_facets"):
        ReconstructionSettings(relay_band_follows_facets="yes")
    with pytest.raises(ErtiError, match="relay_band_gain_prior_std"):
        ReconstructionSettings(relay_band_gain_prior_std=0.0)
    with pytest.raises(ErtiError, match="relay_band_gain_prior_std must be at most 1e6"):
        ReconstructionSettings(relay_band_gain_prior_std=1e300)
    s = ReconstructionSettings(relay_band_follows_facets=True)
    assert s.relay_band_params is None  # no fixed column then
