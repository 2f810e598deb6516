"""The closed-form forward model against the brute-force renderer (docs/model.md, table).

Each case renders, with :mod:`erti.render`, the scene made of the facets as ``Wall``s
(end points from ``erti.geometry.facet_endpoints``, extended 2 cm beyond the wedge's rays)
and the ``Ceiling``, restricted to the wedge's azimuth range, and compares it with
:func:`erti.forward.wedge_transient` by the relative L1 error
``sum |closed - brute| / sum |brute|``, which must stay below 1 %.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from erti.constants import SPEED_OF_LIGHT_M_PER_S
from erti.forward import wedge_transient
from erti.geometry import facet_endpoints
from erti.irf import gaussian_irf
from erti.render import render_azimuth_range
from erti.scene import Ceiling, Scene, Wall

#: Wedge 22 of the 45-spot 2020 layout (geometric), and a wide wedge that stresses
#: rotations and tilted shadows.
NARROW = (math.pi - 23 * 0.95 * math.pi / 44, math.pi - 22 * 0.95 * math.pi / 44)
WIDE = (1.25, 1.85)

# name, wedge, facets [u, eta, albedo, phi], ceiling (z_c, albedo) or None, bin (ps), IRF
CASES = [
    ("fronto near short", NARROW, [[0.5, 0.3, 1.0, 0.0]], None, 64, None),
    ("fronto near tall", NARROW, [[0.5, 2.0, 1.0, 0.0]], None, 16, None),
    ("fronto far short", NARROW, [[4.0, 0.5, 1.0, 0.0]], None, 64, None),
    ("fronto far tall", NARROW, [[4.0, 3.0, 0.7, 0.0]], None, 16, None),
    ("rotated + foot inside", NARROW, [[1.5, 1.0, 1.0, 0.02]], None, 16, None),
    ("rotated - foot outside", NARROW, [[2.0, 1.2, 1.0, -0.5]], None, 64, None),
    ("rotated + foot outside, wide", WIDE, [[1.2, 0.8, 1.0, 0.8]], None, 16, None),
    ("rotated - foot inside, wide", WIDE, [[1.0, 1.0, 1.0, -0.2]], None, 64, None),
    ("ceiling alone", NARROW, [], (2.5, 0.6), 64, None),
    ("ceiling alone, wide", WIDE, [], (3.0, 1.0), 16, None),
    (
        "two facets, far fully hidden",
        NARROW,
        [[1.0, 2.0, 1.0, 0.0], [2.0, 1.5, 1.0, 0.0]],
        None,
        64,
        None,
    ),
    (
        "two facets, partial (top visible)",
        NARROW,
        [[2.4, 3.0, 0.8, 0.0], [1.1, 0.6, 1.0, 0.0]],
        None,
        16,
        None,
    ),
    (
        "tilted shadow from rotated facet, wide",
        WIDE,
        [[1.0, 0.8, 1.0, 0.6], [2.5, 2.5, 1.0, 0.0]],
        None,
        16,
        None,
    ),
    (
        "tilted shadow, both rotated, wide",
        WIDE,
        [[1.2, 1.0, 1.0, -0.5], [2.2, 1.8, 0.9, 0.4]],
        None,
        64,
        None,
    ),
    (
        "three facets",
        WIDE,
        [[0.8, 0.5, 1.0, 0.3], [1.6, 1.2, 1.0, -0.2], [3.0, 2.8, 1.0, 0.1]],
        None,
        16,
        None,
    ),
    ("ceiling occluded by a facet", NARROW, [[1.5, 1.5, 1.0, 0.0]], (2.5, 0.6), 64, None),
    (
        "ceiling occluded by rotated facets, wide",
        WIDE,
        [[2.0, 2.0, 1.0, 0.7], [1.2, 0.9, 1.0, -0.3]],
        (2.6, 0.8),
        16,
        None,
    ),
    (
        "benchmark scene + IRF 300 ps",
        NARROW,
        [[1.1, 0.6, 1.0, 0.1], [2.4, 3.0, 0.8, -0.2]],
        (3.8, 0.5),
        64,
        300e-12,
    ),
    (
        "three facets + ceiling + IRF 200 ps",
        WIDE,
        [[0.8, 0.5, 1.0, 0.3], [1.6, 1.2, 1.0, -0.2], [3.0, 2.4, 1.0, 0.1]],
        (2.6, 0.7),
        16,
        200e-12,
    ),
]


def _scene(wedge, facets, ceiling) -> Scene:
    walls = []
    for u, eta, alb, phi in facets:
        p0, p1 = facet_endpoints(u, phi, wedge[0], wedge[1])
        e = (p1 - p0) / np.linalg.norm(p1 - p0)
        p0, p1 = p0 - 0.02 * e, p1 + 0.02 * e  # beyond the wedge's rays: exact edges
        walls.append(Wall(tuple(p0), tuple(p1), height_m=eta, albedo=alb))
    return Scene(walls=tuple(walls), ceiling=None if ceiling is None else Ceiling(*ceiling))


def _num_bins(facets, ceiling, bin_width_s) -> int:
    """Time axis long enough for every facet (whole support); ceilings end with the axis."""
    far = 6.0 if ceiling is not None else 0.0
    for u, eta, _, _ in facets:
        far = max(far, 1.5 * math.hypot(u, eta) + 0.3)
    return int(math.ceil(far / (0.5 * SPEED_OF_LIGHT_M_PER_S * bin_width_s)))


def relative_l1(case) -> float:
    """Relative L1 difference between the closed form and the renderer for one case."""
    _, wedge, facets, ceiling, bin_ps, fwhm_s = case
    dt = bin_ps * 1e-12
    n = _num_bins(facets, ceiling, dt)
    irf = None if fwhm_s is None else gaussian_irf(fwhm_s, dt)
    brute = render_azimuth_range(
        _scene(wedge, facets, ceiling), wedge[0], wedge[1], 0.0, dt, n, irf=irf
    )
    g = 0.5 * (wedge[1] - wedge[0])
    closed = wedge_transient(
        np.array(facets, dtype=float).reshape(-1, 4), ceiling, g, 0.0, dt, n, irf
    )
    return float(np.abs(closed - brute).sum() / np.abs(brute).sum())


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_closed_form_matches_renderer(case):
    assert relative_l1(case) < 0.01


def test_occlusion_changes_the_answer():
    """Negative control: dropping occlusion (facets rendered apart) must fail the 1 % test."""
    _, wedge, facets, _, bin_ps, _ = CASES[11]  # two facets, partial occlusion
    dt = bin_ps * 1e-12
    n = _num_bins(facets, None, dt)
    g = 0.5 * (wedge[1] - wedge[0])
    brute = render_azimuth_range(_scene(wedge, facets, None), wedge[0], wedge[1], 0.0, dt, n)
    no_occlusion = sum(wedge_transient([f], None, g, 0.0, dt, n) for f in facets)
    assert np.abs(no_occlusion - brute).sum() / brute.sum() > 0.05


if __name__ == "__main__":  # print the table of docs/model.md
    print("| case | bin | facets [u, eta, albedo, phi] | ceiling | IRF | rel. L1 |")
    print("|---|---|---|---|---|---|")
    for c in CASES:
        name, wedge, facets, ceiling, bin_ps, fwhm = c
        w = "narrow" if wedge == NARROW else "wide"
        irf = "-" if fwhm is None else f"{fwhm * 1e12:.0f} ps"
        print(
            f"| {name} ({w}) | {bin_ps} ps | {facets} | {ceiling or '-'} | {irf} | "
            f"{100 * relative_l1(c):.3f} % |"
        )
