"""Comparing two maps of the same scan wedge by wedge (live against batch, short dwell
against long dwell)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from erti.reconstruction import FacetEstimate, Reconstruction

__all__ = ["Agreement", "nearest_facets", "nearest_ranges_m", "range_agreement"]


def nearest_facets(result: Reconstruction) -> dict[int, FacetEstimate | None]:
    """Each wedge index's nearest facet (None for a wedge without facets)."""
    out: dict[int, FacetEstimate | None] = {w.index: None for w in result.wedges}
    for f in result.facets:
        g = out.get(f.wedge)
        if g is None or f.distance_m < g.distance_m:
            out[f.wedge] = f
    return out


def nearest_ranges_m(result: Reconstruction) -> dict[int, float]:
    """Nearest facet distance (m) per wedge index; NaN for a wedge without facets."""
    return {k: math.nan if f is None else f.distance_m for k, f in nearest_facets(result).items()}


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
    z : ndarray of shape (num_wedges,)
        The same differences in units of the two facets' combined posterior standard
        deviation, ``d / hypot(sd_a, sd_b)`` with ``sd`` each facet's
        ``std["distance_m"]`` (NaN where either map has no facet; 0 where ``d`` is 0,
        +-inf where ``d`` is not but both stds are). If both maps are independent draws
        of calibrated posteriors of one scene, ``z`` is about standard normal.
    """

    fraction: float
    num_wedges: int
    differences_m: np.ndarray
    z: np.ndarray

    def within_uncertainty(self, z_max: float = 2.0) -> float:
        """Share of the wedges where both maps have a facet whose nearest ranges differ
        by at most ``z_max`` combined posterior standard deviations (NaN if none has;
        about 0.954 for ``z_max = 2`` if the posteriors are calibrated)."""
        z = self.z[~np.isnan(self.z)]
        return float(np.mean(np.abs(z) <= z_max)) if z.size else math.nan


def range_agreement(a: Reconstruction, b: Reconstruction, tolerance_m: float = 0.03) -> Agreement:
    """Agreement of the nearest-surface ranges of ``a`` and ``b`` (see :class:`Agreement`)."""
    fa, fb = nearest_facets(a), nearest_facets(b)
    common = sorted(set(fa) & set(fb))
    agree, diffs, zs = 0, [], []
    for k in common:
        x, y = fa[k], fb[k]
        if x is None or y is None:
            agree += x is None and y is None
            diffs.append(math.nan)
            zs.append(math.nan)
            continue
        d = x.distance_m - y.distance_m
        sd = math.hypot(x.std.get("distance_m", 0.0), y.std.get("distance_m", 0.0))
        diffs.append(d)
        zs.append(d / sd if sd > 0 else (0.0 if d == 0 else math.copysign(math.inf, d)))
        agree += abs(d) <= tolerance_m
    frac = agree / len(common) if common else math.nan
    return Agreement(frac, len(common), np.array(diffs), np.array(zs))
