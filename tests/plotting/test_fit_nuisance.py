"""The fit figure's nuisance part draws what the likelihood used.

:func:`erti.plotting.fit.nuisance_part` rebuilds the occluded ceiling's column
(docs/model.md, N.8) from a result's facets with the Python forward model
(:func:`erti.plotting.fit.model_transients`: the free ceiling minus the ceiling behind the
facets); the likelihood builds it with the compiled kernel
(:meth:`erti.inference.posterior.Posterior.occluded_ceiling`). The two must agree.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from erti.geometry import facet_endpoints
from erti.inference.init import prepare_level
from erti.inference.run import build_posterior
from erti.inference.settings import ReconstructionSettings
from erti.inference.transforms import transformed_rows
from erti.measurement import Measurement
from erti.plotting.fit import model_transients, nuisance_part, wedge_rows
from erti.reconstruction import CeilingEstimate, FacetEstimate, Reconstruction, WedgeInfo

NUM_SPOTS, NUM_BINS, BIN_WIDTH_S, GAIN = 6, 700, 64e-12, 2.0e6
SETTINGS = dict(
    pedestal=False, relay_band=False, interreflection=False, occluded_ceiling=True, time_rebin=1
)


def _case():
    angles = -np.arange(NUM_SPOTS) * (0.9 * np.pi / (NUM_SPOTS - 1))
    edges = np.stack([angles[1:] + np.pi, angles[:-1] + np.pi], axis=1)
    wedges = tuple(WedgeInfo(k, float(lo), float(hi)) for k, (lo, hi) in enumerate(edges))
    facets = []
    for k, (lo, hi) in enumerate(edges):
        dist = 1.2 + 0.1 * k  # walls 2.4 m tall below a 2.8 m ceiling: some of it hidden
        p0, p1 = facet_endpoints(dist, 0.05, float(lo), float(hi))
        facets.append(
            FacetEstimate(k, dist, 2.4, 1.0, 0.05, tuple(map(float, p0)), tuple(map(float, p1)))
        )
    zeta = [0.1 * k for k in range(len(wedges))]
    result = Reconstruction(
        input="drawn",
        wedges=wedges,
        ceiling=CeilingEstimate(2.8, 0.9),
        facets=tuple(facets),
        runtime_s=0.0,
        model={
            "gain": GAIN,
            "time_rebin": 1,
            "irf_fwhm_s": 1e-10,
            "min_range_m": 0.05,
            "nuisance": {
                "terms": ["occluded_ceiling"],
                "posterior_mean": {"occluded_ceiling": zeta},
            },
        },
        settings=SETTINGS,
    )
    u = model_transients(result, 0.0, BIN_WIDTH_S, NUM_BINS)
    mu = np.empty((NUM_SPOTS, NUM_BINS))
    mu[0] = 800.0
    for k in range(NUM_SPOTS - 1):
        mu[k + 1] = mu[k] + GAIN * u[k]
    meas = Measurement(
        counts=np.round(mu).astype(np.int64),
        bin_width_s=BIN_WIDTH_S,
        spot_angles_rad=angles,
        dwell_s=1.0,
    )
    return result, meas, np.array(zeta)


def test_nuisance_part_is_the_likelihoods_occluded_ceiling():
    result, meas, zeta = _case()
    expected = GAIN * model_transients(result, 0.0, BIN_WIDTH_S, NUM_BINS)
    part = nuisance_part(result, meas, expected)
    assert part is not None and part.shape == expected.shape

    s = ReconstructionSettings(**SETTINGS)
    data, _ = prepare_level(meas, s, gain=GAIN, ceiling=(2.8, 0.9))
    post = build_posterior(data, s)
    for k, w in enumerate(result.wedges):
        rows = transformed_rows(wedge_rows(result, w.index), post.grid)
        col = post.occluded_ceiling(k, rows, 2.8, 0.9)
        assert col.max() > 0  # the wall hides some ceiling in every wedge
        np.testing.assert_allclose(part[k], zeta[k] * col, rtol=1e-6, atol=1e-6 * col.max())
    assert not part[0].any()  # zeta_0 = 0


def test_nuisance_part_is_the_likelihoods_facet_following_band():
    """The same for the relay band following the facets (docs/model.md, N.7b)."""
    result, meas, gains = _case()
    settings = {**SETTINGS, "occluded_ceiling": False, "relay_band": True}
    settings["relay_band_follows_facets"] = True
    nuis = {"terms": ["relay_band"], "posterior_mean": {"relay_band": list(gains)}}
    result = dataclasses.replace(
        result, settings=settings, model={**result.model, "nuisance": nuis}
    )
    expected = GAIN * model_transients(result, 0.0, BIN_WIDTH_S, NUM_BINS)
    part = nuisance_part(result, meas, expected)
    assert part is not None and part.shape == expected.shape

    s = ReconstructionSettings(**settings)
    data, _ = prepare_level(meas, s, gain=GAIN, ceiling=(2.8, 0.9))
    post = build_posterior(data, s)
    for k, w in enumerate(result.wedges):
        col = post.band_column(k, transformed_rows(wedge_rows(result, w.index), post.grid), 2.8)
        assert col.max() > 0
        np.testing.assert_allclose(part[k], gains[k] * col, rtol=1e-9, atol=1e-9 * col.max())
