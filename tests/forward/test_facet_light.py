"""A facet's own light and shadow (erti.forward.facet_light) against the renderer.

The shadow of a nearly black facet in front of a wall is the wall's (and the ceiling's)
light that the renderer's ray tests find hidden; its own light is its own patches'. Both
are read off the renderer's transients of the scene with and without the facet, an
independent computation (brute-force patch sums with visibility rays, erti.render).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from erti.errors import ErtiError
from erti.forward import facet_light, facet_transient
from erti.geometry import facet_endpoints
from erti.irf import gaussian_irf
from erti.render import render_azimuth_range
from erti.scene import Ceiling, Scene, Wall

WEDGE = (math.pi - 23 * 0.95 * math.pi / 44, math.pi - 22 * 0.95 * math.pi / 44)
BIN_S = 64e-12
NUM_BINS = 700


def _scene(facets, ceiling) -> Scene:
    walls = []
    for u, eta, alb, phi in facets:
        p0, p1 = facet_endpoints(u, phi, WEDGE[0], WEDGE[1])
        e = (p1 - p0) / np.linalg.norm(p1 - p0)
        walls.append(Wall(tuple(p0 - 0.02 * e), tuple(p1 + 0.02 * e), height_m=eta, albedo=alb))
    return Scene(walls=tuple(walls), ceiling=None if ceiling is None else Ceiling(*ceiling))


def _rendered_delta(facets, index, ceiling, irf) -> np.ndarray:
    rest = [f for i, f in enumerate(facets) if i != index]
    args = (WEDGE[0], WEDGE[1], 0.0, BIN_S, NUM_BINS)
    with_it = render_azimuth_range(_scene(facets, ceiling), *args, irf=irf)
    without = render_azimuth_range(_scene(rest, ceiling), *args, irf=irf)
    return with_it - without


@pytest.mark.parametrize(
    "facets, ceiling",
    [
        # a black short facet in front of a wall that reaches a ceiling (docs/open-side.md)
        ([[0.8, 0.4, 0.01, 0.0], [1.6, 3.0, 1.0, 0.0]], (3.0, 0.8)),
        # a rotated, brighter occluder in front of a rotated wall, no ceiling
        ([[0.9, 0.6, 0.3, 0.3], [2.0, 2.5, 1.0, -0.2]], None),
    ],
)
def test_own_light_and_shadow_match_the_renderer(facets, ceiling):
    irf = gaussian_irf(100e-12, BIN_S)
    light = facet_light(facets, 0, ceiling, 0.5 * (WEDGE[1] - WEDGE[0]), 0.0, BIN_S, NUM_BINS, irf)
    delta = _rendered_delta(facets, 0, ceiling, irf)
    own, shadow = float(delta.max()), float(-delta.min())
    assert light.own == pytest.approx(own, rel=0.03)
    assert light.shadow == pytest.approx(shadow, rel=0.03)
    # the bins of the two peaks: the own light before the shadow, as the geometry says
    assert abs(light.own_bin - int(np.argmax(delta))) <= 1
    assert abs(light.shadow_bin - int(np.argmin(delta))) <= 1
    assert light.own_bin < light.shadow_bin


def test_a_facet_hiding_nothing_has_no_shadow_and_its_own_transient_as_light():
    g = 0.5 * (WEDGE[1] - WEDGE[0])
    row = [1.2, 1.0, 0.7, 0.1]
    light = facet_light([row], 0, None, g, 0.0, BIN_S, NUM_BINS)
    alone = facet_transient(*row, g, 0.0, BIN_S, NUM_BINS)
    assert light.shadow == 0.0 and light.shadow_bin == -1
    assert light.own == pytest.approx(alone.max(), rel=1e-12)
    assert light.own_bin == int(np.argmax(alone))


def test_the_farther_facet_casts_no_shadow_on_the_nearer():
    g = 0.5 * (WEDGE[1] - WEDGE[0])
    # the near facet's shadow reaches 0.4 / 0.8 * 2.0 = 1.0 m up the far one: its top shows
    rows = [[0.8, 0.4, 1.0, 0.0], [2.0, 2.0, 1.0, 0.0]]
    light = facet_light(rows, 1, None, g, 0.0, BIN_S, 500)
    assert light.shadow == 0.0 and light.shadow_bin == -1
    assert light.own > 0.0


def test_an_index_out_of_range_is_refused():
    with pytest.raises(ErtiError, match="index 2 out of range for 2 facets"):
        facet_light([[1, 1, 1, 0], [2, 2, 1, 0]], 2, None, 0.03, 0.0, BIN_S, 100)


@pytest.mark.parametrize("index", [0.5, True, "0", None])
def test_an_index_that_is_not_an_integer_is_refused(index):
    with pytest.raises(ErtiError, match="index must be an integer"):
        facet_light([[1, 1, 1, 0], [2, 2, 1, 0]], index, None, 0.03, 0.0, BIN_S, 100)


@pytest.mark.parametrize(
    "facets, words",
    [
        ("abc", "facets must be numbers"),
        ([[1, 1, 1, 0, 5]], r"shape \(n, 4\)"),
        ([[float("nan"), 1, 1, 0]], "NaN or infinite"),
        ([[-1, 1, 1, 0]], "distance_m must be > 0"),
    ],
)
def test_bad_facets_are_refused_in_one_line(facets, words):
    with pytest.raises(ErtiError, match=words):
        facet_light(facets, 0, None, 0.03, 0.0, BIN_S, 100)
