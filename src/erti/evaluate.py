"""Accuracy of a reconstruction against a known scene (simulations).

For each wedge the ground truth's surfaces are found by casting rays from the edge base
at azimuths across the wedge against every wall and cylinder: the nearest hit is the
wedge's *nearest surface*, and every surface some ray reaches (before or behind others)
is a *true surface* of that wedge, at its nearest distance within the wedge.

* a wedge's nearest surface is **recovered** if the wedge's nearest facet lies within
  ``tolerance_m`` of it;
* a facet is **spurious** if no true surface of its wedge lies within ``tolerance_m``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from erti.reconstruction import Reconstruction
from erti.scene import Scene

__all__ = ["Accuracy", "evaluate", "ray_distances", "surface_distances"]


def ray_distances(scene: Scene, theta_rad: np.ndarray) -> np.ndarray:
    """Floor-plane distance along rays from the edge base to each wall and cylinder.

    Parameters
    ----------
    scene : Scene
    theta_rad : ndarray of shape (num_rays,)
        Ray azimuths (rad).

    Returns
    -------
    ndarray of shape (num_walls + num_cylinders, num_rays)
        Distance (m) from the origin to the surface's foot along each ray; walls first
        (in ``scene.walls`` order), then cylinders; ``inf`` where the ray misses.
    """
    theta = np.atleast_1d(np.asarray(theta_rad, dtype=float))
    d = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    hits = []
    for w in scene.walls:
        p0, p1 = np.asarray(w.p0, float), np.asarray(w.p1, float)
        e = p1 - p0
        # solve t d = p0 + s e  ->  [d, -e] [t, s]^T = p0
        det = d[:, 0] * (-e[1]) - d[:, 1] * (-e[0])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (p0[0] * (-e[1]) - p0[1] * (-e[0])) / det
            s = (d[:, 0] * p0[1] - d[:, 1] * p0[0]) / det
        ok = (np.abs(det) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1)
        hits.append(np.where(ok, t, np.inf))
    for c in scene.cylinders:
        cc = np.asarray(c.center, float)
        b = d @ cc
        disc = b * b - (cc @ cc - c.radius_m**2)
        with np.errstate(invalid="ignore"):
            t = b - np.sqrt(disc)
        hits.append(np.where((disc >= 0) & (t > 0), t, np.inf))
    return np.array(hits).reshape(len(hits), theta.size)


def surface_distances(
    scene: Scene, theta_min_rad: float, theta_max_rad: float, num_rays: int = 64
) -> tuple[float, np.ndarray]:
    """Nearest surface distance in a wedge, and the nearest distances of all surfaces hit.

    Returns
    -------
    nearest_m : float
        ``inf`` if no surface is hit.
    surfaces_m : ndarray
        Nearest in-wedge distance of each wall/cylinder some ray hits.
    """
    theta = np.linspace(theta_min_rad, theta_max_rad, num_rays)
    h = ray_distances(scene, theta)
    if h.shape[0] == 0:
        return np.inf, np.zeros(0)
    per_surface = h.min(axis=1)
    return float(h.min()), per_surface[np.isfinite(per_surface)]


@dataclass(frozen=True)
class Accuracy:
    """Reconstruction accuracy against ground truth.

    Attributes
    ----------
    recovered_fraction : float
        Fraction of wedges with a true surface whose nearest surface is recovered.
    spurious_fraction : float
        Fraction of facets that match no true surface of their wedge.
    range_errors_m : ndarray
        Per wedge, nearest facet distance minus nearest true surface distance (NaN where
        the wedge has no facet or no surface).
    num_wedges, num_facets : int
    """

    recovered_fraction: float
    spurious_fraction: float
    range_errors_m: np.ndarray
    num_wedges: int
    num_facets: int


def evaluate(result: Reconstruction, truth: Scene, tolerance_m: float = 0.1) -> Accuracy:
    """Compare a reconstruction with the ground-truth scene (see the module docstring)."""
    by_wedge: dict[int, list] = {}
    for f in result.facets:
        by_wedge.setdefault(f.wedge, []).append(f)
    errors, recovered, counted, spurious = [], 0, 0, 0
    for w in result.wedges:
        nearest, surfaces = surface_distances(truth, w.theta_min_rad, w.theta_max_rad)
        facets = by_wedge.get(w.index, [])
        if np.isfinite(nearest):
            counted += 1
            if facets:
                err = min(f.distance_m for f in facets) - nearest
                errors.append(err)
                recovered += abs(err) <= tolerance_m
            else:
                errors.append(np.nan)
        else:
            errors.append(np.nan)
        for f in facets:
            if surfaces.size == 0 or np.min(np.abs(surfaces - f.distance_m)) > tolerance_m:
                spurious += 1
    return Accuracy(
        recovered_fraction=recovered / counted if counted else float("nan"),
        spurious_fraction=spurious / len(result.facets) if result.facets else 0.0,
        range_errors_m=np.array(errors),
        num_wedges=len(result.wedges),
        num_facets=len(result.facets),
    )
