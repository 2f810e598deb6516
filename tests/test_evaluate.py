"""``erti.evaluate``: recovered and spurious fractions on a hand-made case.

Scene: a wall along y = 2 m (x from -3 to 3 m) and a cylinder of radius 0.2 m centred at
(0, 1) m. Nearest distances, by hand:

* wedge [1.52, 1.62] rad (contains azimuth pi/2, the direction of the cylinder's centre):
  the cylinder at 1 - 0.2 = 0.8 m, and the wall behind it at 2 m;
* wedge [2.0, 2.1] rad: only the wall, nearest at 2 / sin(2.0) = 2.1995 m (the cylinder
  subtends pi/2 +- asin(0.2) = [1.37, 1.77] rad);
* wedge [0.3, 0.4] rad: nothing (the ray at 0.4 rad reaches y = 2 at x = 4.7 m > 3 m);
* wedge [2.5, 2.6] rad: the wall at 2 / sin(2.5) = 3.3425 m.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from erti.evaluate import evaluate
from erti.reconstruction import FacetEstimate, Reconstruction, WedgeInfo
from erti.scene import Scene

SCENE = Scene.from_dict(
    {
        "walls": [{"p0": [-3.0, 2.0], "p1": [3.0, 2.0], "height_m": 2.5}],
        "cylinders": [{"center": [0.0, 1.0], "radius_m": 0.2, "height_m": 1.7}],
    }
)
WEDGES = (
    WedgeInfo(0, 1.52, 1.62),
    WedgeInfo(1, 2.0, 2.1),
    WedgeInfo(2, 0.3, 0.4),
    WedgeInfo(3, 2.5, 2.6),
)


def _facet(wedge: int, distance_m: float) -> FacetEstimate:
    return FacetEstimate(wedge, distance_m, 1.0, 1.0, 0.0, (0.0, 0.0), (0.0, 0.0))


def _result(facets) -> Reconstruction:
    return Reconstruction("scene", WEDGES, None, tuple(facets), 0.0)


FACETS = [
    _facet(0, 0.83),  # the cylinder (0.8 m): recovered
    _facet(0, 2.05),  # the wall behind it (2 m): a true surface, not spurious
    _facet(0, 1.40),  # nothing within 10 cm: spurious
    _facet(1, 2.35),  # 0.15 m behind the wall (2.1995 m): not recovered, spurious
    _facet(2, 1.00),  # a wedge without surfaces: spurious
]


def test_hand_made_case():
    acc = evaluate(_result(FACETS), SCENE)
    assert acc.num_wedges == 4 and acc.num_facets == 5
    assert acc.recovered_fraction == pytest.approx(1 / 3)  # wedges 0, 1, 3 have surfaces
    assert acc.spurious_fraction == pytest.approx(3 / 5)
    wall_1 = 2.0 / math.sin(2.0)
    np.testing.assert_allclose(acc.range_errors_m[:2], [0.03, 2.35 - wall_1], atol=1e-4)
    assert np.isnan(acc.range_errors_m[2]) and np.isnan(acc.range_errors_m[3])


def test_tolerance_is_a_parameter():
    acc = evaluate(_result(FACETS), SCENE, tolerance_m=0.2)
    assert acc.recovered_fraction == pytest.approx(2 / 3)  # wedge 1's 0.15 m now counts
    assert acc.spurious_fraction == pytest.approx(2 / 5)


def test_facet_order_does_not_matter_and_nearest_facet_decides():
    acc = evaluate(_result(FACETS[::-1]), SCENE)
    assert acc.recovered_fraction == pytest.approx(1 / 3)
    # with only the far facet in wedge 0 the cylinder is missed (the wall is not nearest)
    acc = evaluate(_result([_facet(0, 2.0)]), SCENE)
    assert acc.recovered_fraction == 0.0 and acc.spurious_fraction == 0.0


def test_empty_reconstruction():
    acc = evaluate(_result([]), SCENE)
    assert acc.recovered_fraction == 0.0
    assert acc.spurious_fraction == 0.0
    assert np.all(np.isnan(acc.range_errors_m))


def test_exact_answer_is_fully_recovered():
    facets = [
        _facet(0, 0.8),
        _facet(1, 2.0 / math.sin(2.0)),
        _facet(3, 2.0 / math.sin(2.5)),
    ]
    acc = evaluate(_result(facets), SCENE, tolerance_m=0.01)
    assert acc.recovered_fraction == 1.0 and acc.spurious_fraction == 0.0
    np.testing.assert_allclose(acc.range_errors_m[[0, 1, 3]], 0.0, atol=2e-3)
