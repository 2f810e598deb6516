"""Frame, wedges and facets: the plan-view geometry shared by every layer.

Frame: origin at the base of the edge; occluding wall along +x at y = 0; hidden scene at
y > 0; z up; metres and radians. Azimuth ``theta`` is measured from +x towards +y, so the
hidden half-plane is ``theta`` in (0, pi); wedge 0 lies at ``theta`` ~ pi.

A **facet** lives in one wedge ``[theta_min, theta_max]`` with bisector
``beta = (theta_min + theta_max) / 2`` and half-angle ``g = (theta_max - theta_min) / 2``.
It is a vertical rectangle from the floor to ``height_m`` on the line ``p . n = v`` with
unit normal ``n = (cos(beta + phi), sin(beta + phi))``, where ``phi = orientation_rad``
is the signed rotation of the normal from the bisector (positive: counter-clockwise,
the facet's nearer end towards ``theta_max``). ``distance_m`` is the distance ``u`` from
the origin to the facet's nearest point inside the wedge, so the foot of the
perpendicular lies at ``v = u cos(max(0, |phi| - g))`` (docs/model.md, Facets).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "facet_endpoints",
    "foot_distance_m",
    "ray_hit_distance_m",
    "wedge_bisector_half_angle",
]


def wedge_bisector_half_angle(theta_min_rad: float, theta_max_rad: float) -> tuple[float, float]:
    """Bisector azimuth ``beta`` and half-angle ``g`` (rad) of a wedge."""
    return 0.5 * (theta_min_rad + theta_max_rad), 0.5 * (theta_max_rad - theta_min_rad)


def foot_distance_m(distance_m, orientation_rad, half_angle_rad):
    """Distance ``v`` (m) from the origin to the foot of the facet's perpendicular.

    ``v = u cos(max(0, |phi| - g))``: equal to the nearest distance ``u`` when the foot
    lies inside the wedge (``|phi| <= g``), smaller when it lies outside.
    """
    excess = np.maximum(0.0, np.abs(orientation_rad) - half_angle_rad)
    return distance_m * np.cos(excess)


def ray_hit_distance_m(distance_m, orientation_rad, theta_min_rad, theta_max_rad, theta_rad):
    """Distance (m) along the ray at azimuth ``theta_rad`` to the facet's line.

    ``v / cos(theta - beta - phi)``; ``inf`` where the ray runs parallel to or away
    from the line.
    """
    beta, g = wedge_bisector_half_angle(theta_min_rad, theta_max_rad)
    v = foot_distance_m(distance_m, orientation_rad, g)
    c = np.cos(np.asarray(theta_rad) - beta - orientation_rad)
    with np.errstate(divide="ignore"):
        return np.where(c > 0, v / np.where(c > 0, c, 1.0), np.inf)


def facet_endpoints(
    distance_m: float, orientation_rad: float, theta_min_rad: float, theta_max_rad: float
) -> tuple[np.ndarray, np.ndarray]:
    """Plan-view end points of a facet where it crosses its wedge's bounding rays.

    Returns
    -------
    p0, p1 : ndarray of shape (2,)
        (x, y) in metres of the crossings with the rays at ``theta_min_rad`` and
        ``theta_max_rad``.
    """
    out = []
    for theta in (theta_min_rad, theta_max_rad):
        r = float(
            ray_hit_distance_m(distance_m, orientation_rad, theta_min_rad, theta_max_rad, theta)
        )
        out.append(np.array([r * np.cos(theta), r * np.sin(theta)]))
    return out[0], out[1]
