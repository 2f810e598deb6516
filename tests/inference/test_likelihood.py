"""The two likelihoods of the posterior against independent computations.

* exact Skellam (``likelihood="skellam"``): ``y = m_{k+1} - m_k`` with
  ``mu1 = m_k + gain * u`` and ``mu2 = m_k`` (src/erti/inference/posterior.py docstring),
  checked against ``scipy.stats.skellam.logpmf``, which scipy computes through the
  non-central chi-square density (a route independent of erti's ``ive`` formula);
* Gaussian: ``-1/2 sum_t (y_t - gain u_t)^2 / (m_k + m_{k+1})`` written out by hand, with
  ``u`` from the public forward model :func:`erti.forward.wedge_transient`;
* a short reconstruction with the exact likelihood finds the walls of a small room.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy import stats

from erti.evaluate import evaluate
from erti.forward import gaussian_irf, wedge_transient
from erti.inference.posterior import LevelData, Posterior
from erti.inference.run import build_posterior, reconstruct
from erti.inference.settings import ReconstructionSettings
from erti.scene import Scene
from erti.simulate import Acquisition, simulate

L, T = 3, 60
FIRST_BIN_S, BIN_WIDTH_S = 4.0e-9, 6.4e-11
MIN_RANGE_M, RANGE_STEP_M, NUM_CELLS = 0.6, 0.01, 120
PHI_MAX = ReconstructionSettings().orientation_max_rad
GAIN = 5.0e5


def _posterior(lower, upper, likelihood: str, gate=None) -> Posterior:
    """A posterior over hand-made data ``lower``/``upper`` (L, T); bins off ``gate`` unused."""
    lower = np.asarray(lower, np.int64)
    upper = np.asarray(upper, np.int64)
    gate = np.ones(lower.shape, bool) if gate is None else gate
    inv_var = np.where(gate, 1.0 / np.maximum(lower + upper, 1), 0.0)
    bisectors = np.array([2.9, 2.8, 2.7])
    edges = np.stack([bisectors - 0.05, bisectors + 0.05], axis=1)
    data = LevelData(
        y=(upper - lower).astype(float),
        inv_var=inv_var,
        lower=lower,
        upper=upper,
        wedge_edges_rad=edges,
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
    )
    # the prior plays no part in the likelihood; build it as the pipeline does
    return build_posterior(data, ReconstructionSettings(likelihood=likelihood))


def _physical(rows: np.ndarray, ceiling_height_m: float) -> np.ndarray:
    """Transformed rows ``[t, a, h, o]`` to ``[distance_m, height_m, albedo, phi]``, written
    out from the documented parameter map (posterior.to_physical docstring)."""
    out = np.empty_like(rows)
    out[:, 0] = MIN_RANGE_M + rows[:, 0] * RANGE_STEP_M
    out[:, 1] = np.minimum(np.exp(rows[:, 2]), ceiling_height_m)
    out[:, 2] = np.exp(rows[:, 1])
    out[:, 3] = PHI_MAX * np.tanh(rows[:, 3])
    return out


def _random_counts(rng, mu_lower, signal):
    lower = rng.poisson(mu_lower)
    upper = rng.poisson(mu_lower + signal)
    return np.maximum(lower, 1), upper  # lower >= 1: erti floors a zero count at 0.5


# (mean count of the lower spot, scale of the hidden signal) per regime
REGIMES = {
    "photon-starved": ((1.0, 40.0), 15.0),
    # the 2020 files after x4 rebinning: ~1e3-1e4 counts per bin, differences of 1-2 %
    "2020 count levels": ((1.0e3, 3.0e4), 200.0),
}


@pytest.mark.parametrize("regime", sorted(REGIMES))
def test_skellam_matches_scipy_on_random_data(regime):
    rng = np.random.default_rng(11)
    (lo, hi), scale = REGIMES[regime]
    mu_lower = rng.uniform(lo, hi, size=(L, T))
    signal = scale * rng.uniform(0.0, 1.0, size=(L, T))
    lower, upper = _random_counts(rng, mu_lower, signal)
    gate = rng.uniform(size=(L, T)) > 0.2
    post = _posterior(lower, upper, "skellam", gate)
    for k in range(L):
        mean = scale * rng.uniform(0.0, 1.2, size=T)  # a model, not the truth
        got = post._skellam(k, mean)
        y = upper[k] - lower[k]
        want = stats.skellam.logpmf(y, lower[k] + mean, lower[k])[gate[k]].sum()
        assert np.isfinite(want)
        assert got == pytest.approx(want, rel=1e-9, abs=1e-8)


def test_skellam_matches_scipy_at_high_per_bin_snr():
    """Bins with ``y^2 / (4 m_k) > ~700`` (a strong nearby wall seen with the simulator's
    30 s dwell: a differenced bin of ~1e4 counts on ~3e4) have a perfectly ordinary log
    pmf (about -100 here) but ``ive(|y|, x)`` underflows there, so the log-likelihood must
    not be computed as ``log(ive(...))``."""
    lower = np.array([[28344, 30393, 30000, 20000, 5000]] * L)
    upper = lower + np.array([[9685, 10352, 9833, 7000, 3000]])
    post = _posterior(lower, upper, "skellam")
    mean = np.array([6097.0, 6576.0, 6397.0, 7100.0, 2900.0])
    got = post._skellam(0, mean)
    want = stats.skellam.logpmf(upper[0] - lower[0], lower[0] + mean, lower[0]).sum()
    assert np.isfinite(want) and want < -100
    assert np.isfinite(got)
    assert got == pytest.approx(want, rel=1e-6)


def test_skellam_wedge_loglik_uses_the_forward_model():
    """``Posterior.wedge_loglik`` (skellam) with facet rows = scipy's log pmf with
    ``mu1 = m_k + gain * u`` where ``u`` comes from :func:`erti.forward.wedge_transient`."""
    rng = np.random.default_rng(3)
    rows = np.array([[8.0, math.log(0.8), math.log(0.3), 0.3], [40.0, 0.2, math.log(0.9), -0.5]])
    ceiling = (1.1, 0.7)  # every range in the window: 0.60-1.18 m
    u = wedge_transient(
        _physical(rows, ceiling[0]),
        ceiling,
        0.05,
        FIRST_BIN_S,
        BIN_WIDTH_S,
        T,
        gaussian_irf(1.0e-10, BIN_WIDTH_S),
    )
    assert u.max() > 0
    mu_lower = rng.uniform(50.0, 400.0, size=(L, T))
    lower, upper = _random_counts(rng, mu_lower, GAIN * u[None, :])
    post = _posterior(lower, upper, "skellam")
    for k in range(L):
        got = post.wedge_loglik(k, rows, *ceiling)
        want = stats.skellam.logpmf(upper[k] - lower[k], lower[k] + GAIN * u, lower[k]).sum()
        assert got == pytest.approx(want, rel=1e-9)
    # the likelihood prefers the true scene to one without the far facet
    assert post.wedge_loglik(0, rows, *ceiling) > post.wedge_loglik(0, rows[:1], *ceiling) + 5


def test_gaussian_wedge_loglik_is_the_hand_computed_sum():
    rng = np.random.default_rng(5)
    rows = np.array([[10.0, math.log(1.2), math.log(0.5), -0.2], [45.0, -0.3, math.log(2.0), 0.6]])
    ceiling = (1.0, 1.1)  # the second facet's height is capped at the ceiling
    u = wedge_transient(
        _physical(rows, ceiling[0]),
        ceiling,
        0.05,
        FIRST_BIN_S,
        BIN_WIDTH_S,
        T,
        gaussian_irf(1.0e-10, BIN_WIDTH_S),
    )
    lower, upper = _random_counts(rng, rng.uniform(100.0, 900.0, size=(L, T)), GAIN * u[None, :])
    gate = np.ones((L, T), bool)
    gate[:, :7] = False  # outside the gate: no weight, whatever the data there
    upper[:, :7] += 10_000
    post = _posterior(lower, upper, "gaussian", gate)
    for k in range(L):
        total = 0.0
        for t in range(T):
            if not gate[k, t]:
                continue
            residual = (upper[k, t] - lower[k, t]) - GAIN * u[t]
            total += residual**2 / (lower[k, t] + upper[k, t])
        assert post.wedge_loglik(k, rows, *ceiling) == pytest.approx(-0.5 * total, rel=1e-10)
    # an empty wedge is the sum of squared data over variances
    y, w = post.data.y[0], post.data.inv_var[0]
    empty = post.wedge_loglik(0, np.zeros((0, 4)), 0.0, 0.0)
    assert empty == pytest.approx(-0.5 * float(np.sum(y * y * w)), rel=1e-12)


def _box() -> Scene:
    return Scene.from_dict(
        {
            "name": "box",
            "walls": [
                {"p0": [-1.0, 0.0], "p1": [-1.0, 1.2], "height_m": 1.8},
                {"p0": [-1.0, 1.2], "p1": [1.2, 1.2], "height_m": 1.8},
                {"p0": [1.2, 1.2], "p1": [1.2, 0.0], "height_m": 1.8},
            ],
            "ceiling": {"height_m": 1.8, "albedo": 1.0},
        }
    )


@pytest.mark.parametrize("dwell_s", [1.0, 30.0])
def test_short_skellam_reconstruction_finds_the_walls(dwell_s):
    """A 1.2 m box, 9 spots, 60 iterations with the exact likelihood: most wedges' nearest
    wall recovered within 10 cm, the ceiling within 10 cm. ``dwell_s = 30`` (the
    simulator's default) gives bins with ``y^2/(4 m_k)`` in the thousands (see
    :func:`test_skellam_matches_scipy_at_high_per_bin_snr`)."""
    scene = _box()
    meas = simulate(scene, Acquisition(num_spots=9, num_bins=1100, dwell_s=dwell_s), rng=0)
    settings = ReconstructionSettings(iterations=60, chains=1, likelihood="skellam")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = reconstruct(meas, settings, seed=0)
    acc = evaluate(result, scene)
    assert result.model["likelihood"] == "skellam"
    assert acc.recovered_fraction >= 0.75
    assert acc.spurious_fraction <= 0.25
    assert abs(result.ceiling.height_m - 1.8) < 0.1
