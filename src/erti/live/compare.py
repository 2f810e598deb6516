"""Comparing two maps of the same scan wedge by wedge (live against batch, short dwell
against long dwell)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from erti.reconstruction import Reconstruction

__all__ = ["Agreement", "nearest_ranges_m", "range_agreement"]


def nearest_ranges_m(result: Reconstruction) -> dict[int, float]:
    """Nearest facet distance (m) per wedge index; NaN for a wedge without facets."""
    out = {w.index: math.nan for w in result.wedges}
    for f in result.facets:
        r = out.get(f.wedge, math.nan)
        out[f.wedge] = f.distance_m if math.isnan(r) else min(r, f.distance_m)
    return out


class Agreement(NamedTuple):
    """Wedge-by-wedge agreement of two maps' nearest surfaces.

    Attributes
    ----------
    fraction : float
        Share of the common wedges where both maps have a facet and their nearest
        ranges differ by at most the tolerance, or neither has a facet.
    num_wedges : int
        Common wedges.
    differences_m : ndarray of shape (num_wedges,)
        Nearest range of ``a`` minus that of ``b`` (NaN where either has none).
    """

    fraction: float
    num_wedges: int
    differences_m: np.ndarray


def range_agreement(a: Reconstruction, b: Reconstruction, tolerance_m: float = 0.03) -> Agreement:
    """Agreement of the nearest-surface ranges of ``a`` and ``b`` (see :class:`Agreement`)."""
    ra, rb = nearest_ranges_m(a), nearest_ranges_m(b)
    common = sorted(set(ra) & set(rb))
    agree, diffs = 0, []
    for k in common:
        x, y = ra[k], rb[k]
        if math.isnan(x) and math.isnan(y):
            agree += 1
            diffs.append(math.nan)
        elif math.isnan(x) or math.isnan(y):
            diffs.append(math.nan)
        else:
            diffs.append(x - y)
            agree += abs(x - y) <= tolerance_m
    frac = agree / len(common) if common else math.nan
    return Agreement(frac, len(common), np.array(diffs))
