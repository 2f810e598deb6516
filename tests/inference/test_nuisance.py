"""The marginalised linear nuisance terms against independent computations.

The likelihood with nuisance columns ``B_k`` and amplitudes ``beta ~ N(mu, S)``
marginalised (docs/model.md, N.3) must equal

* the dense multivariate normal density ``N(y; gain u + B mu, W^-1 + B S B')``
  (``scipy.stats.multivariate_normal``), up to the constant the Gaussian likelihood
  drops without nuisance terms (``-T/2 log 2 pi + 1/2 sum log w``);
* brute-force numerical integration of ``N(y; gain u + B beta, W^-1) N(beta; mu, S)``
  over ``beta`` (J = 1 by adaptive quadrature, J = 2 on a fine grid).

``u`` comes from the public forward model :func:`erti.forward.wedge_transient`.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, stats

from erti.constants import SPEED_OF_LIGHT_M_PER_S
from erti.errors import ErtiError
from erti.forward import gaussian_irf, wedge_transient
from erti.inference.nuisance import marginal_terms
from erti.inference.posterior import LevelData
from erti.inference.run import build_posterior
from erti.inference.settings import ReconstructionSettings

L, T = 2, 50
FIRST_BIN_S, BIN_WIDTH_S = 4.0e-9, 6.4e-11
MIN_RANGE_M, RANGE_STEP_M, NUM_CELLS = 0.6, 0.01, 100
PHI_MAX = ReconstructionSettings().orientation_max_rad
GAIN = 2.0e5
ROWS = np.array([[10.0, math.log(0.8), math.log(0.4), 0.2]])  # transformed [t, a, h, o]


def _physical(rows):
    out = np.empty_like(rows)
    out[:, 0] = MIN_RANGE_M + rows[:, 0] * RANGE_STEP_M
    out[:, 1] = np.exp(rows[:, 2])
    out[:, 2] = np.exp(rows[:, 1])
    out[:, 3] = PHI_MAX * np.tanh(rows[:, 3])
    return out


def _model():
    irf = gaussian_irf(1.0e-10, BIN_WIDTH_S)
    return GAIN * wedge_transient(_physical(ROWS), None, 0.05, FIRST_BIN_S, BIN_WIDTH_S, T, irf)


def _posterior(J: int, rng):
    """A posterior over random data with ``J`` random nuisance columns per wedge."""
    var = rng.uniform(50.0, 400.0, size=(L, T))
    inv_var = 1.0 / var
    basis = np.zeros((L, J, T))
    basis[:, 0] = 1.0  # a pedestal
    if J > 1:
        basis[:, 1] = np.linspace(0.0, 3.0, T) ** 2 / 9.0  # a ramp
    mu = rng.uniform(-5.0, 10.0, size=(L, J))
    std = rng.uniform(1.0, 6.0, size=(L, J))
    y = _model()[None, :] + 30.0 * rng.standard_normal((L, T)) + 8.0
    bw, a_inv, b0, const = marginal_terms(basis, mu, std, y, inv_var)
    bisectors = np.array([2.9, 2.8])
    data = LevelData(
        y=y,
        inv_var=inv_var,
        lower=np.full((L, T), 100, np.int64),
        upper=np.full((L, T), 100, np.int64),
        wedge_edges_rad=np.stack([bisectors - 0.05, bisectors + 0.05], axis=1),
        wedge_index=np.arange(L),
        model_half_angle_rad=np.full(L, 0.05),
        bisectors_rad=bisectors,
        first_bin_s=FIRST_BIN_S,
        bin_width_s=BIN_WIDTH_S,
        irf=gaussian_irf(1.0e-10, BIN_WIDTH_S),
        gain=GAIN,
        min_range_m=MIN_RANGE_M,
        range_step_m=RANGE_STEP_M,
        num_cells=NUM_CELLS,
        log_candidates=np.full((L, NUM_CELLS), -math.log(NUM_CELLS)),
        nuis_basis=basis,
        nuis_bw=bw,
        nuis_a_inv=a_inv,
        nuis_b0=b0,
        nuis_const=const,
        nuis_mean=mu,
        nuis_std=std,
    )
    return build_posterior(data, ReconstructionSettings()), basis, mu, std


def _dropped_constant(inv_var):
    """What erti's Gaussian log-likelihood leaves out: ``-T/2 log 2pi + 1/2 sum log w``."""
    return -0.5 * inv_var.size * math.log(2 * math.pi) + 0.5 * float(np.sum(np.log(inv_var)))


@pytest.mark.parametrize("J", [1, 2])
def test_marginal_matches_dense_multivariate_normal(J):
    rng = np.random.default_rng(5 + J)
    post, basis, mu, std = _posterior(J, rng)
    d = post.data
    m = _model()
    for k in range(L):
        got = post.wedge_loglik(k, ROWS, 0.0, 0.0) + _dropped_constant(d.inv_var[k])
        cov = np.diag(1.0 / d.inv_var[k]) + basis[k].T @ np.diag(std[k] ** 2) @ basis[k]
        want = stats.multivariate_normal(mean=m + mu[k] @ basis[k], cov=cov).logpdf(d.y[k])
        assert got == pytest.approx(want, rel=1e-10, abs=1e-8)


def _joint_logpdf(y, m, inv_var, basis, mu, std, beta):
    """``log N(y; m + B beta, W^-1) + log N(beta; mu, S)`` written out."""
    r = y - m - beta @ basis
    return (
        -0.5 * np.sum(r * r * inv_var)
        + _dropped_constant(inv_var)
        + float(np.sum(stats.norm.logpdf(beta, mu, std)))
    )


def test_marginal_matches_quadrature_one_column():
    rng = np.random.default_rng(1)
    post, basis, mu, std = _posterior(1, rng)
    d = post.data
    m = _model()
    for k in range(L):
        got = post.wedge_loglik(k, ROWS, 0.0, 0.0) + _dropped_constant(d.inv_var[k])

        def f(b, k=k):
            return _joint_logpdf(d.y[k], m, d.inv_var[k], basis[k], mu[k], std[k], np.array([b]))

        # centre and scale of the integrand from a coarse scan (independent of erti)
        grid = np.linspace(-100, 100, 4001)
        vals = np.array([f(b) for b in grid])
        peak, top = grid[np.argmax(vals)], vals.max()
        val, _ = integrate.quad(
            lambda b, top=top: math.exp(f(b) - top), peak - 20, peak + 20, limit=200
        )
        assert got == pytest.approx(top + math.log(val), abs=1e-7)


def test_marginal_matches_grid_integration_two_columns():
    rng = np.random.default_rng(2)
    post, basis, mu, std = _posterior(2, rng)
    d = post.data
    m = _model()
    for k in range(L):
        got = post.wedge_loglik(k, ROWS, 0.0, 0.0) + _dropped_constant(d.inv_var[k])
        # locate the peak by a coarse grid, then integrate on a fine one about it
        coarse = np.linspace(-60, 60, 121)
        best = max(
            ((a, b) for a in coarse for b in coarse),
            key=lambda ab: _joint_logpdf(
                d.y[k], m, d.inv_var[k], basis[k], mu[k], std[k], np.array(ab)
            ),
        )
        h = 0.05
        a_grid = best[0] + np.arange(-30.0, 30.0 + h / 2, h)
        b_grid = best[1] + np.arange(-30.0, 30.0 + h / 2, h)
        logs = np.empty((a_grid.size, b_grid.size))
        for i, a in enumerate(a_grid):  # one row of the grid at a time (memory)
            betas = np.stack([np.full(b_grid.size, a), b_grid], axis=1)
            r = d.y[k][None, :] - m[None, :] - betas @ basis[k]
            logs[i] = (
                -0.5 * np.sum(r * r * d.inv_var[k][None, :], axis=1)
                + _dropped_constant(d.inv_var[k])
                + stats.norm.logpdf(betas, mu[k], std[k]).sum(axis=1)
            )
        top = logs.max()
        assert logs[0].max() < top - 20 and logs[-1].max() < top - 20  # grid covers the mass
        assert logs[:, 0].max() < top - 20 and logs[:, -1].max() < top - 20
        total = integrate.trapezoid(integrate.trapezoid(np.exp(logs - top), b_grid), a_grid)
        assert got == pytest.approx(top + math.log(total), abs=1e-5)


def test_fit_statistics_use_the_conditional_mean():
    """chi^2 of ``fit_statistics`` = the weighted residual sum with ``beta`` at the
    generalised-least-squares posterior mean, computed here by ``numpy.linalg.solve``."""
    rng = np.random.default_rng(9)
    post, basis, mu, std = _posterior(2, rng)
    d = post.data
    m = _model()
    F = np.zeros((L, post.capacity, 4))
    F[:, 0] = ROWS[0]
    state = post.make_state(F, np.ones(L, np.int64), 0.0, 0.0)
    fit = post.fit_statistics(state)
    for k in range(L):
        W = d.inv_var[k]
        A = basis[k] @ (basis[k] * W).T + np.diag(1.0 / std[k] ** 2)
        beta = np.linalg.solve(A, basis[k] @ (W * (d.y[k] - m)) + mu[k] / std[k] ** 2)
        r = d.y[k] - m - beta @ basis[k]
        assert fit.nuisance[k] == pytest.approx(beta, rel=1e-8)
        assert fit.chi2[k] == pytest.approx(float(np.sum(r * r * W)), rel=1e-8)
        assert fit.dof[k] == pytest.approx(T - 4 - 2 - 2.0 / L)


@pytest.mark.parametrize("key", ["pedestal", "late_light", "visible_shift"])
def test_nuisance_switches_are_validated(key):
    with pytest.raises(ErtiError, match=key):
        ReconstructionSettings.from_mapping({key: "yes"})


def test_samples_file_holds_the_normalised_residuals(tmp_path):
    h5py = pytest.importorskip("h5py")
    from erti.inference.samples import write_samples

    rng = np.random.default_rng(4)
    post, basis, mu, std = _posterior(1, rng)
    d = post.data
    F = np.zeros((L, post.capacity, 4))
    F[:, 0] = ROWS[0]
    state = post.make_state(F, np.ones(L, np.int64), 0.0, 0.0)
    write_samples(tmp_path / "s.h5", [], post, wedge_offset=1, state=state)
    m = _model()
    with h5py.File(tmp_path / "s.h5", "r") as f:
        assert f.attrs["format_version"] == 1  # the fit group is an optional addition
        z = f["fit/residuals"][()]
        np.testing.assert_array_equal(f["fit/wedge"][()], np.arange(L) + 1)
        assert f["fit/range_m"].shape == (T,)
        for k in range(L):
            W = d.inv_var[k]
            A = float(np.sum(W * basis[k, 0] ** 2)) + 1.0 / std[k, 0] ** 2
            beta = (float(np.sum(W * basis[k, 0] * (d.y[k] - m))) + mu[k, 0] / std[k, 0] ** 2) / A
            want = (d.y[k] - m - beta * basis[k, 0]) * np.sqrt(W)
            np.testing.assert_allclose(z[k], want, rtol=1e-5, atol=1e-5)


# --- the relay band (docs/model.md, N.7) ------------------------------------------------
def test_band_transient_matches_quadrature():
    """Each bin of the band's transient equals the adaptive quadrature over the heights
    whose range falls in the bin of ``d^2 z^2 / R^8 exp(-(e - e0)^2 / 2 w^2)``."""
    from erti.inference.nuisance import band_transient

    d, e0, w = 1.7, 20.0, 4.0
    edges = np.arange(1.60, 2.60, 0.0096)
    got = band_transient(d, edges, e0, w)

    def f(z):
        r2 = d * d + z * z
        return (
            d
            * d
            * z
            * z
            / r2**4
            * math.exp(-0.5 * ((math.degrees(math.atan2(z, d)) - e0) / w) ** 2)
        )

    want = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        z_lo, z_hi = math.sqrt(max(lo * lo - d * d, 0.0)), math.sqrt(max(hi * hi - d * d, 0.0))
        want.append(
            integrate.quad(f, z_lo, z_hi, epsabs=0.0, epsrel=1e-10)[0] if z_hi > z_lo else 0.0
        )
    want = np.array(want)
    assert np.abs(got - want).max() < 1e-5 * want.max()
    assert got.sum() == pytest.approx(want.sum(), rel=1e-6)


def test_relay_band_columns_start_at_the_first_wall():
    """On a simulated empty room, each wedge whose first wall is nearer than 2.1 m gets
    its band column at that wall: the onset estimate lies within -3.5 cm (the 5-bin
    smoothing reaches two 64 ps bins ahead, and the 100 ps response spreads the first
    light earlier) to +15 cm (the smoothed data must rise 5 sd above the level, late
    where an oblique wall's first light is faint) of the wedge's first light in a
    noise-free render, and the
    column peaks where the band's elevation meets a wall there, ``R = d / cos(e0)``
    (within 3 cm: the response's blur and the weight's slope across the band)."""
    from erti.inference.init import prepare_level
    from erti.render import render_wedges
    from erti.simulate import load_scene, simulate

    scene, acq = load_scene("empty_room")
    meas = simulate(scene, acq, rng=3)
    s = ReconstructionSettings(
        relay_band=True,
        relay_band_elevation_deg=18.0,
        relay_band_follows_facets=False,
        relay_band_prior_std=1.0,
    )
    data, guess = prepare_level(meas, s)
    j = guess.nuisance.names.index("relay_band")
    onsets = np.array(guess.nuisance.estimates["relay_band"]["first_return_m"], dtype=float)
    truth = render_wedges(scene, meas.wedge_edges_rad, 0.0, 1.0e-11, 3000)
    first = 0.5 * SPEED_OF_LIGHT_M_PER_S * 1.0e-11 * np.argmax(truth > 1e-6 * truth.max(), axis=1)
    lit = (truth.max(axis=1) > 0) & (first < 2.1)
    assert lit.sum() >= 12  # 15 of the 44 wedges
    assert np.isfinite(onsets[lit]).all()
    assert np.all(onsets[lit] - first[lit] >= -0.035)
    assert np.all(onsets[lit] - first[lit] <= 0.15)
    centres = (
        data.first_bin_s * 0.5 * SPEED_OF_LIGHT_M_PER_S
        + (np.arange(data.y.shape[1]) + 0.5) * 0.5 * SPEED_OF_LIGHT_M_PER_S * data.bin_width_s
    )
    peaks = centres[np.argmax(data.nuis_basis[:, j, :], axis=1)]
    want = onsets / math.cos(math.radians(18.0))
    assert np.abs(peaks[lit] - want[lit]).max() < 0.03


@pytest.mark.parametrize(
    "change",
    [
        {"relay_band": 1},
        {"relay_band_elevation_deg": 90.0},
        {"relay_band_elevation_deg": float("nan")},
        {"relay_band_width_deg": 0.0},
        {"relay_band_width_deg": 50.0},
        {"relay_band_prior_std": -1.0},
    ],
)
def test_relay_band_settings_are_validated(change):
    key = next(iter(change))
    with pytest.raises(ErtiError, match=f"settings: {key} must be"):
        ReconstructionSettings(**change)
