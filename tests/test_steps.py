"""Tests of erti.steps: low facets, the step split and truth-based step wedges."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from erti.reconstruction import CeilingEstimate, FacetEstimate, Reconstruction, WedgeInfo
from erti.scene import Ceiling, Scene, Wall
from erti.steps import low_facets, split_steps, step_heights, truth_step_groups


def _result(facets: list[tuple[int, float, float]], num_wedges: int = 12) -> Reconstruction:
    d = math.pi / num_wedges
    wedges = tuple(WedgeInfo(k, math.pi - (k + 1) * d, math.pi - k * d) for k in range(num_wedges))
    return Reconstruction(
        input="test",
        wedges=wedges,
        ceiling=CeilingEstimate(3.0, 1.0),
        facets=tuple(
            FacetEstimate(k, dist, h, 1.0, 0.0, (0.0, 1.0), (1.0, 1.0)) for k, dist, h in facets
        ),
        runtime_s=0.0,
    )


def test_low_facets_takes_the_nearest_facet_in_the_window():
    r = _result([(0, 1.1, 0.5), (0, 2.0, 3.0), (1, 2.0, 0.5), (2, 1.2, 2.9), (3, 1.3, 0.4)])
    low = low_facets(r)
    assert list(low) == [0, 3]  # wedge 1 too far, wedge 2 too tall
    assert low[0].distance_m == 1.1


def _cost(runs):
    return sum(np.abs(np.array(r) - np.median(r)).sum() for r in runs)


def _brute_force_cost(h, num_steps, min_wedges):
    """The least L1 deviation from run medians over every split into runs."""
    n = len(h)
    best = math.inf
    for cuts in itertools.combinations(range(1, n), num_steps - 1):
        bounds = (0, *cuts, n)
        runs = [h[a:b] for a, b in itertools.pairwise(bounds)]
        if min(len(r) for r in runs) >= min_wedges:
            best = min(best, _cost(runs))
    return best


@pytest.mark.parametrize("seed", range(6))
def test_split_steps_matches_exhaustive_enumeration(seed):
    rng = np.random.default_rng(seed)
    h = list(rng.uniform(0.2, 1.0, size=9))
    wedges = list(range(5, 14))
    runs = split_steps(wedges, h, num_steps=3, min_wedges=2)
    assert [k for r in runs for k in r] == wedges
    assert min(len(r) for r in runs) >= 2
    by_wedge = dict(zip(wedges, h, strict=True))
    cost = _cost([[by_wedge[k] for k in r] for r in runs])
    assert cost == pytest.approx(_brute_force_cost(h, 3, 2), abs=1e-12)


def test_split_steps_is_robust_to_one_odd_wedge_and_too_few_wedges():
    h = [0.4, 0.45, 0.4, 0.42, 0.6, 0.62, 0.58, 0.9, 0.92, 0.95, 0.3]
    runs = split_steps(list(range(11)), h)
    assert runs == [(0, 1, 2, 3), (4, 5, 6), (7, 8, 9, 10)]
    assert split_steps([1, 2, 3, 4, 5], [0.3] * 5) == []


def test_step_heights_uses_given_groups_and_medians():
    r = _result([(1, 1.1, 0.3), (2, 1.1, 0.32), (3, 1.1, 0.7), (4, 1.2, 0.6), (5, 1.2, 0.62)])
    steps = step_heights(r, [(1, 2, 3), (4, 5, 6)])
    assert steps[0].height_m == pytest.approx(0.32)
    assert steps[0].mean_height_m == pytest.approx(0.44)
    assert steps[1].num_facets == 2  # wedge 6 has no low facet
    assert steps[1].height_m == pytest.approx(0.61)
    own = step_heights(r, num_steps=2, min_wedges=2)
    assert [s.wedges for s in own] == [(1, 2), (3, 4, 5)]


def test_truth_step_groups_follow_the_bisector_hits():
    # 12 wedges of 15 deg; a low wall in front of a tall one on the left half only
    scene = Scene(
        walls=(
            Wall((-3.0, 0.01), (-3.0, 3.0), 3.0),
            Wall((-3.0, 3.0), (3.0, 3.0), 3.0),
            Wall((-1.0, 0.5), (-0.2, 1.0), 0.5),
        ),
        cylinders=(),
        ceiling=Ceiling(3.0, 1.0),
    )
    r = _result([], num_wedges=12)
    groups = truth_step_groups(scene, r)
    # the low wall spans azimuths atan2(0.5,-1)=153.4 deg to atan2(1,-0.2)=101.3 deg;
    # bisectors are at 180 - 15 (k + 0.5): k = 2 (142.5) .. k = 5 (97.5 is outside)
    assert groups == {0.5: (2, 3, 4)}
