"""``erti.live.compare``: wedge-by-wedge agreement of two maps, on hand-made maps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from erti.live.compare import nearest_ranges_m, range_agreement
from erti.reconstruction import FacetEstimate, Reconstruction, WedgeInfo

WEDGES = tuple(WedgeInfo(k, 0.1 * k, 0.1 * (k + 1)) for k in range(6))


def _facet(wedge: int, distance_m: float, sd_m: float) -> FacetEstimate:
    std = {"distance_m": sd_m, "height_m": 0.0, "albedo": 0.0, "orientation_rad": 0.0}
    return FacetEstimate(wedge, distance_m, 1.0, 1.0, 0.0, (0.0, 0.0), (0.0, 0.0), std=std)


def _map(facets, wedges=WEDGES) -> Reconstruction:
    return Reconstruction("scene", wedges, None, tuple(facets), 0.0)


A = _map(
    [
        _facet(0, 2.00, 0.5),  # farther than wedge 0's nearest: not compared
        _facet(0, 1.00, 0.01),
        _facet(1, 2.00, 0.03),
        _facet(3, 1.50, 0.02),  # only in A
        _facet(4, 1.20, 0.0),
        _facet(5, 1.20, 0.0),
    ]
)
B = _map(
    [
        _facet(0, 1.02, 0.01),
        _facet(1, 2.12, 0.04),
        _facet(4, 1.20, 0.0),
        _facet(5, 1.25, 0.0),
    ]
)


def test_hand_made_maps():
    """By hand: wedge 0 differs by -2 cm (z = -0.02 / hypot(0.01, 0.01) = -1.414), wedge 1
    by -12 cm (z = -0.12 / 0.05 = -2.4), wedge 2 has no facet in either (agrees), wedge 3
    only in A (disagrees), wedge 4 equal with no spread (z 0), wedge 5 differs by -5 cm
    with no spread (z -inf)."""
    assert nearest_ranges_m(A)[0] == 1.00 and math.isnan(nearest_ranges_m(B)[3])
    agr = range_agreement(A, B, tolerance_m=0.03)
    assert agr.num_wedges == 6
    assert agr.fraction == pytest.approx(3 / 6)  # wedges 0, 2 and 4
    np.testing.assert_allclose(agr.differences_m[[0, 1, 4, 5]], [-0.02, -0.12, 0.0, -0.05])
    assert np.isnan(agr.differences_m[[2, 3]]).all()
    np.testing.assert_allclose(agr.z[[0, 1, 4]], [-0.02 / math.sqrt(2e-4), -2.4, 0.0])
    assert agr.z[5] == -math.inf and np.isnan(agr.z[[2, 3]]).all()
    # |z| <= 2 in wedges 0 and 4 of the four with a facet in both maps
    assert agr.within_uncertainty(2.0) == pytest.approx(2 / 4)
    assert agr.within_uncertainty(2.5) == pytest.approx(3 / 4)


def test_no_common_facets():
    agr = range_agreement(_map([]), _map([]))
    assert agr.fraction == 1.0 and math.isnan(agr.within_uncertainty())
    assert math.isnan(range_agreement(_map([], WEDGES[:1]), _map([], WEDGES[1:])).fraction)


def test_calibrated_maps_are_within_their_uncertainty_as_often_as_a_normal():
    """Two maps whose nearest ranges are independent draws about one truth with their
    reported (unequal) stds: |z| <= 2 in P(|N(0,1)| <= 2) = 0.9545 of the wedges. With one
    map's std alone instead of the combined one the share would be 0.79 here, with the
    larger of the two 0.90 (both computed by quadrature over these stds)."""
    rng = np.random.default_rng(0)
    n = 4000
    wedges = tuple(WedgeInfo(k, 0.0, 0.1) for k in range(n))
    truth = rng.uniform(1.0, 4.0, n)
    sa, sb = rng.uniform(0.005, 0.03, n), rng.uniform(0.005, 0.03, n)
    a = _map([_facet(k, truth[k] + sa[k] * rng.normal(), sa[k]) for k in range(n)], wedges)
    b = _map([_facet(k, truth[k] + sb[k] * rng.normal(), sb[k]) for k in range(n)], wedges)
    p = stats.norm.cdf(2.0) - stats.norm.cdf(-2.0)
    share = range_agreement(a, b).within_uncertainty(2.0)
    assert share == pytest.approx(p, abs=4 * math.sqrt(p * (1 - p) / n))
