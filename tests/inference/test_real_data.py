"""Reconstructions of the 2020 experimental measurements (30 s dwell) at default settings."""

from __future__ import annotations

import json

import numpy as np
import pytest

from erti.inference.run import reconstruct
from erti.io.read import read_measurement
from erti.io.reference2020 import read_reference_reconstruction
from erti.reconstruction import Reconstruction

pytestmark = pytest.mark.slow

FILES = (
    "big_empty_room_30s.mat",
    "board_30s.mat",
    "empty_room_30s.mat",
    "mannequin_30s.mat",
    "mannequins_30s.mat",
    "staircase_30s.mat",
)
_CACHE: dict = {}


def _reconstruction(data_dir, name: str) -> Reconstruction:
    if name not in _CACHE:
        _CACHE[name] = reconstruct(read_measurement(data_dir / name), seed=0)
    return _CACHE[name]


@pytest.mark.parametrize("name", FILES)
def test_reconstructs(data_dir, name):
    result = _reconstruction(data_dir, name)
    assert result.input == name
    assert len(result.facets) > 0
    assert 2.5 < result.ceiling.height_m < 5.0
    for f in result.facets:
        # heights are posterior means of heights capped at each sample's ceiling, so they
        # may pass the reported (MAP) ceiling by a little, not by more than 1 cm
        assert f.distance_m > 0 and 0 < f.height_m <= result.ceiling.height_m + 0.01
        assert 0 <= f.existence_probability <= 1
    assert Reconstruction.from_dict(result.to_dict()) == result
    text = json.dumps(result.to_dict(), allow_nan=False)
    back = Reconstruction.from_dict(json.loads(text))
    assert back.facets == result.facets and back.wedges == result.wedges
    assert back.ceiling == result.ceiling and back.settings == result.settings


def _authors_steps(data_dir) -> dict[float, list[int]]:
    """Wedges of the three steps, from the authors' reconstruction alone.

    Rule: the staircase's span is the run of wedges in which the authors' reconstruction
    (``reference_out_staircase_30s.mat``) has a low facet (range < 1.5 m and height
    < 1.5 m). The steps stand side by side, so the span is cut into azimuth thirds (in
    wedge order); the thirds are matched to 30, 60 and 90 cm by the rank of the authors'
    median low-facet height in each. The authors' wedge-to-wedge heights do not locate a
    boundary between steps to better than a wedge, so the first and last wedge of each
    third are left out and each step is judged on the inner wedges of its third.
    """
    ref = read_reference_reconstruction(data_dir / "reference_out_staircase_30s.mat")
    low = {}
    for f in ref.facets:
        if f.distance_m < 1.5 and f.height_m < 1.5:
            low.setdefault(f.wedge, []).append(f.height_m)
    span = list(range(min(low), max(low) + 1))
    assert len(span) >= 9 and len(low) >= 0.9 * len(span)  # one run of wedges
    thirds = [[int(k) for k in t] for t in np.array_split(np.array(span), 3)]
    medians = [np.median([h for k in t if k in low for h in low[k]]) for t in thirds]
    order = np.argsort(medians)
    return {h: thirds[j][1:-1] for h, j in zip((0.3, 0.6, 0.9), order, strict=True)}


def test_staircase_steps(data_dir):
    result = _reconstruction(data_dir, "staircase_30s.mat")
    ref = read_reference_reconstruction(data_dir / "reference_out_staircase_30s.mat")
    wedges = {w.index: w for w in result.wedges}
    steps = _authors_steps(data_dir)
    assert sorted(steps) == [0.3, 0.6, 0.9]
    for height_m, step in steps.items():
        assert len(step) >= 2
        nearest = []
        for k in step:
            # the same wedge in both (both use the default 0.95 pi span of 44 wedges)
            assert wedges[k].theta_min_rad == pytest.approx(ref.wedges[k].theta_min_rad)
            facets = [f for f in result.facets if f.wedge == k]
            assert facets, f"wedge {k}: no facet"
            nearest.append(min(facets, key=lambda f: f.distance_m))
        mean_range = float(np.mean([f.distance_m for f in nearest]))
        mean_height = float(np.mean([f.height_m for f in nearest]))
        assert 1.0 <= mean_range <= 1.25, (height_m, mean_range)
        assert abs(mean_height - height_m) < 0.1, (height_m, mean_height, step)
