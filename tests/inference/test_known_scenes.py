"""Reconstructions of the built-in simulated scenes at default settings recover the truth.

Each scene is simulated once (Poisson seed 0, the scene's own acquisition: 45 spots,
30 s dwell) and reconstructed at the default settings with chain seed 0. Accuracy is
measured by :func:`erti.evaluate.evaluate` against the ground truth: the fraction of
wedges whose nearest surface has a facet within 10 cm, and the fraction of facets near no
true surface of their wedge.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from erti.evaluate import evaluate
from erti.inference.run import reconstruct
from erti.simulate import builtin_scenes, load_scene, simulate

pytestmark = pytest.mark.slow

SCENES = ("empty_room", "staircase", "cylinder", "l_room")
_CACHE: dict = {}


def _reconstruction(name: str):
    if name not in _CACHE:
        scene, acquisition = load_scene(name)
        meas = simulate(scene, acquisition, rng=0)
        _CACHE[name] = (scene, reconstruct(meas, seed=0))
    return _CACHE[name]


def test_every_builtin_scene_is_covered():
    assert set(SCENES) == set(builtin_scenes())


@pytest.mark.parametrize("name", SCENES)
def test_walls_recovered_few_spurious(name):
    scene, result = _reconstruction(name)
    acc = evaluate(result, scene, tolerance_m=0.1)
    assert acc.recovered_fraction >= 0.9, acc
    assert acc.spurious_fraction < 0.1, acc
    assert abs(result.ceiling.height_m - scene.ceiling.height_m) < 0.1


def _step_wedges(scene, result) -> dict[float, list[int]]:
    """Wedges of each step, from the truth: the scene's three step fronts are its walls
    lower than 1 m lying entirely within 1.35 m of the edge (the step sides reach farther);
    a wedge belongs to a step when its
    bisector lies within the azimuth span of that step's front (so a wedge straddling two
    steps counts for the one covering more of it)."""
    fronts = [
        w
        for w in scene.walls
        if w.height_m < 1.0 and max(math.hypot(*w.p0), math.hypot(*w.p1)) < 1.35
    ]
    out = {}
    for w in fronts:
        lo, hi = sorted(math.atan2(p[1], p[0]) for p in (w.p0, w.p1))
        out[w.height_m] = [
            v.index for v in result.wedges if lo <= 0.5 * (v.theta_min_rad + v.theta_max_rad) <= hi
        ]
    return out


def test_staircase_step_heights():
    scene, result = _reconstruction("staircase")
    steps = _step_wedges(scene, result)
    assert sorted(steps) == [0.3, 0.6, 0.9]
    for height_m, wedges in steps.items():
        assert len(wedges) >= 3
        near = [f for f in result.facets if f.wedge in wedges and f.distance_m < 1.35]
        assert {f.wedge for f in near} == set(wedges)  # every wedge of the step sees it
        mean = float(np.mean([f.height_m for f in near]))
        assert abs(mean - height_m) < 0.1, (height_m, mean, near)


@pytest.mark.parametrize("name", SCENES)
def test_no_facet_is_seen_only_by_its_shadow_in_a_simulation(name):
    """The simulated scenes hold nothing the facets cannot draw, so no reported facet may
    be a shadow without light of its own (the artefact of docs/open-side.md), and every
    facet carries its own light and shadow (counts per bin) with the bin's noise."""
    _, result = _reconstruction(name)
    for f in result.facets:
        light = f.diagnostics["light"]
        assert light["own_counts"] >= 0 and light["shadow_counts"] >= 0
        assert math.isfinite(light["bin_noise_counts"]) and light["bin_noise_counts"] > 0
        assert not f.shadow_only, (f.wedge, f.distance_m, light)
    assert not any("shadow" in n for n in result.diagnostics["notes"])
