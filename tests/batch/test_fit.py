"""The batch's goodness of fit, against data drawn from a known distribution.

Spot histograms are drawn as independent Poisson counts whose means differ, spot to
spot, by exactly the model transient of a hand-made result: ``mu_{k+1} - mu_k =
g u_k``. Then ``y_k - g u_k`` has mean 0 and variance ``mu_k + mu_{k+1}``, which the
counts estimate, so the reduced chi^2 must be 1 within its sampling error; a result
with a 20 % wrong gain must fit far worse (a negative control).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from erti.batch import reduced_chi2
from erti.geometry import facet_endpoints
from erti.measurement import Measurement
from erti.plotting.fit import model_transients
from erti.reconstruction import CeilingEstimate, FacetEstimate, Reconstruction, WedgeInfo

NUM_SPOTS, NUM_BINS, BIN_WIDTH_S, GAIN = 7, 500, 64e-12, 2.0e6


def _case(seed: int):
    angles = -np.arange(NUM_SPOTS) * (0.9 * np.pi / (NUM_SPOTS - 1))
    edges = np.stack([angles[1:] + np.pi, angles[:-1] + np.pi], axis=1)
    wedges = tuple(WedgeInfo(k, float(lo), float(hi)) for k, (lo, hi) in enumerate(edges))
    facets = []
    for k, (lo, hi) in enumerate(edges):
        dist = 1.2 + 0.1 * k
        p0, p1 = facet_endpoints(dist, 0.0, float(lo), float(hi))
        facets.append(
            FacetEstimate(k, dist, 1.5, 1.0, 0.0, tuple(map(float, p0)), tuple(map(float, p1)))
        )
    result = Reconstruction(
        input="drawn",
        wedges=wedges,
        ceiling=CeilingEstimate(2.5, 1.0),
        facets=tuple(facets),
        runtime_s=0.0,
        model={"gain": GAIN, "time_rebin": 1, "irf_fwhm_s": 1e-10, "min_range_m": 0.05},
    )
    u = model_transients(result, 0.0, BIN_WIDTH_S, NUM_BINS)
    mu = np.empty((NUM_SPOTS, NUM_BINS))
    mu[0] = 800.0
    for k in range(NUM_SPOTS - 1):
        mu[k + 1] = mu[k] + GAIN * u[k]
    assert mu.min() > 100  # Poisson means well above the variance floor
    counts = np.random.default_rng(seed).poisson(mu)
    meas = Measurement(counts=counts, bin_width_s=BIN_WIDTH_S, spot_angles_rad=angles, dwell_s=1.0)
    return result, meas, u, mu


def test_reduced_chi2_is_one_for_data_drawn_from_the_model():
    result, meas, _, _ = _case(0)
    n = (NUM_SPOTS - 1) * NUM_BINS
    # chi^2_nu of n unit-variance residuals has std sqrt(2/n) = 0.026 here; variance
    # estimated from the counts adds a little spread; 5 sigma:
    assert abs(reduced_chi2(result, meas) - 1.0) < 5 * np.sqrt(2.0 / n)


def test_a_wrong_gain_adds_the_expected_misfit():
    # with the gain 20 % too high, E[chi^2_nu] = 1 + mean((0.2 g u)^2 / (mu_k + mu_{k+1}))
    # over the bins at ranges >= min_range_m (0.05 m)
    result, meas, u, mu = _case(1)
    wrong = dataclasses.replace(result, model={**result.model, "gain": 1.2 * GAIN})
    centres_m = 0.5 * 299_792_458.0 * (np.arange(NUM_BINS) + 0.5) * BIN_WIDTH_S
    used = centres_m >= 0.05
    extra = ((0.2 * GAIN * u) ** 2 / (mu[:-1] + mu[1:]))[:, used].mean()
    assert extra > 0.5  # the control is not vacuous
    n = (NUM_SPOTS - 1) * used.sum()
    assert abs(reduced_chi2(wrong, meas) - (1.0 + extra)) < 5 * np.sqrt(2.0 / n) * (1 + extra)
