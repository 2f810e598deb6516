"""Random rooms for calibration studies, their facet form, and model-consistent data.

:func:`random_room` draws a hidden room from the documented generator :class:`RoomPrior`
(a room of three walls, 0-2 objects, a ceiling whose height follows the inference's Gamma
prior truncated to a visible range). Such a room can be measured two ways:

* with erti's simulator (:func:`erti.simulate.simulate`: brute-force renderer, Poisson
  counts), which is *not* the inference's likelihood;
* with :func:`model_measurement`: the room is first turned into the facet configuration
  the inference's model can represent (:func:`facetize`: per wedge, every surface the
  bisector ray hits becomes a facet spanning the wedge), which is then rendered with the
  inference's own closed-form model (:func:`erti.forward.wedge_transient`) and Poisson
  noise. Up to the inference's own approximations (Gaussian differences with variances
  estimated from the counts; the model evaluated at the analysis bins), this *is* the
  inference's likelihood, and the truth lies in the prior's support.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from erti.constants import DEFAULT_SPOT_SPAN_RAD
from erti.errors import ErtiError
from erti.forward import wedge_transient
from erti.irf import gaussian_irf
from erti.measurement import Measurement, Provenance, default_spot_angles_rad
from erti.scene import Ceiling, Cylinder, Scene, Wall
from erti.simulate import Acquisition, resolve_first_bin_s

__all__ = [
    "RoomPrior",
    "facetize",
    "model_measurement",
    "random_room",
    "truncated_gamma",
    "wedge_edges_rad",
]


@dataclass(frozen=True)
class RoomPrior:
    """The documented generator of random rooms (all lengths in metres).

    A room is three walls from floor to ceiling: the left wall ``x = -left`` from
    ``y = 0`` to ``y = back_left``, a (possibly slanted) back wall from
    ``(-left, back_left)`` to ``(right, back_right)``, and the right wall ``x = right``
    back to ``y = 0``. Every draw is independent and uniform on the stated interval
    unless said otherwise.

    Attributes
    ----------
    left_m, right_m, back_m : tuple of float
        Intervals of ``left``, ``right`` and of each of ``back_left``, ``back_right``.
    ceiling_shape, ceiling_scale_m : float
        The ceiling height follows Gamma(shape, scale) (the inference's default prior,
        :class:`erti.inference.settings.ReconstructionSettings`) truncated to
        ``ceiling_range_m``.
    ceiling_range_m : tuple of float
        Truncation of the ceiling height: below it the ceiling would cut the objects,
        above it the ceiling's return leaves the 50 ns window.
    albedo : tuple of float
        Interval of every surface's albedo (walls, objects, ceiling).
    max_objects : int
        The number of objects is uniform on ``0..max_objects``; each is a cylinder
        (probability 1/2; a person, a pillar) or a panel (a box front) facing the edge.
    object_range_m : tuple of float
        Distance of an object's centre from the edge base.
    object_azimuth_rad : tuple of float
        Azimuth of an object's centre.
    cylinder_radius_m, panel_width_m, object_height_m : tuple of float
        Object sizes; heights are also at most 0.9 x the ceiling.
    panel_tilt_rad : float
        A panel's normal deviates from the direction to the edge by up to this angle.
    clearance_m : float
        Minimum distance of an object from the walls, the occluding wall and the other
        objects (larger than the inference's 0.4 m hard core, so the facet form of the
        room lies in the prior's support).
    """

    left_m: tuple[float, float] = (1.0, 2.5)
    right_m: tuple[float, float] = (1.0, 3.0)
    back_m: tuple[float, float] = (1.5, 4.0)
    ceiling_shape: float = 4.0
    ceiling_scale_m: float = 1.0
    ceiling_range_m: tuple[float, float] = (2.0, 6.0)
    albedo: tuple[float, float] = (0.6, 1.0)
    max_objects: int = 2
    object_range_m: tuple[float, float] = (0.7, 2.5)
    object_azimuth_rad: tuple[float, float] = (0.2 * math.pi, 0.95 * math.pi)
    cylinder_radius_m: tuple[float, float] = (0.1, 0.3)
    panel_width_m: tuple[float, float] = (0.4, 1.0)
    object_height_m: tuple[float, float] = (0.3, 1.8)
    panel_tilt_rad: float = 0.4
    clearance_m: float = 0.5


def truncated_gamma(
    shape: float, scale: float, low: float, high: float, rng: np.random.Generator | int | None
) -> float:
    """One draw of Gamma(shape, scale) truncated to ``[low, high]`` (inverse CDF)."""
    from scipy import stats

    rng = np.random.default_rng(rng)
    dist = stats.gamma(shape, scale=scale)
    p_lo, p_hi = dist.cdf(low), dist.cdf(high)
    return float(dist.ppf(p_lo + (p_hi - p_lo) * rng.uniform()))


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    e = b - a
    s = float(np.clip((p - a) @ e / (e @ e), 0.0, 1.0))
    return float(np.hypot(*(a + s * e - p)))


def random_room(
    rng: np.random.Generator | int | None = None, prior: RoomPrior | None = None
) -> Scene:
    """Draw one hidden room from :class:`RoomPrior`.

    Parameters
    ----------
    rng : Generator, int or None
        The same seed gives the same room.
    prior : RoomPrior, optional
        Default: ``RoomPrior()``.

    Returns
    -------
    Scene
        Walls first (left, back, right), then panels as walls; cylinders; the ceiling.
    """
    rng = np.random.default_rng(rng)
    p = prior or RoomPrior()

    def u(interval: tuple[float, float]) -> float:
        return float(rng.uniform(*interval))

    left, right = u(p.left_m), u(p.right_m)
    back_l, back_r = u(p.back_m), u(p.back_m)
    zc = truncated_gamma(p.ceiling_shape, p.ceiling_scale_m, *p.ceiling_range_m, rng)
    corners = [(-left, 0.0), (-left, back_l), (right, back_r), (right, 0.0)]
    walls = [Wall(corners[i], corners[i + 1], height_m=zc, albedo=u(p.albedo)) for i in range(3)]
    wall_segments = [
        (np.array(a), np.array(b)) for a, b in zip(corners[:-1], corners[1:], strict=True)
    ]
    wall_segments.append((np.array([-left, 0.0]), np.array([right, 0.0])))  # occluding wall
    panels: list[Wall] = []
    cylinders: list[Cylinder] = []
    placed: list[tuple[np.ndarray, float]] = []  # sample points and radius of each object
    for _ in range(int(rng.integers(0, p.max_objects + 1))):
        is_cylinder = bool(rng.uniform() < 0.5)
        height = min(u(p.object_height_m), 0.9 * zc)
        albedo = u(p.albedo)
        for _attempt in range(50):
            r, az = u(p.object_range_m), u(p.object_azimuth_rad)
            centre = r * np.array([math.cos(az), math.sin(az)])
            if is_cylinder:
                pad = u(p.cylinder_radius_m)
                points = centre[None, :]
            else:
                half = 0.5 * u(p.panel_width_m)
                tilt = float(rng.uniform(-p.panel_tilt_rad, p.panel_tilt_rad))
                along = np.array([-math.sin(az + tilt), math.cos(az + tilt)])
                pad, points = 0.0, centre + np.linspace(-half, half, 9)[:, None] * along
            back_y = back_l + (centre[0] + left) / (left + right) * (back_r - back_l)
            clear = (
                -left < centre[0] < right
                and centre[1] < back_y
                and all(
                    _segment_distance(q, a, b) >= p.clearance_m + pad
                    for q in points
                    for a, b in wall_segments
                )
            )
            clear = clear and all(
                np.min(np.hypot(*(points[:, None, :] - other[None, :, :]).T)) - pad - other_pad
                >= p.clearance_m
                for other, other_pad in placed
            )
            if clear:
                break
        else:
            continue  # no room for this object
        placed.append((points, pad))
        if is_cylinder:
            cylinders.append(Cylinder((float(centre[0]), float(centre[1])), pad, height, albedo))
        else:
            panels.append(
                Wall(
                    (float(points[0, 0]), float(points[0, 1])),
                    (float(points[-1, 0]), float(points[-1, 1])),
                    height_m=height,
                    albedo=albedo,
                )
            )
    scene = Scene(
        walls=tuple(walls + panels),
        cylinders=tuple(cylinders),
        ceiling=Ceiling(zc, u(p.albedo)),
        name="random_room",
    )
    scene.validate()
    return scene


def wedge_edges_rad(num_spots: int, spot_span_rad: float = DEFAULT_SPOT_SPAN_RAD) -> np.ndarray:
    """Azimuth limits of the wedges, ``[phi_{k+1} + pi, phi_k + pi]`` (erti-model.md 1).

    Returns
    -------
    ndarray of shape (num_spots - 1, 2)
        ``theta_min_rad, theta_max_rad`` per wedge.
    """
    phi = default_spot_angles_rad(num_spots, spot_span_rad)
    return np.column_stack([phi[1:] + math.pi, phi[:-1] + math.pi])


def _surface_hits(scene: Scene, theta: float) -> list[tuple[float, np.ndarray, float, float]]:
    """Every surface the ray at azimuth ``theta`` hits: (distance, unit normal, height,
    albedo), the normal pointing towards the origin's side."""
    d = np.array([math.cos(theta), math.sin(theta)])
    hits = []
    for w in scene.walls:
        a, b = np.asarray(w.p0, float), np.asarray(w.p1, float)
        e = b - a
        det = -d[0] * e[1] + d[1] * e[0]
        if abs(det) < 1e-12:
            continue
        t = (-a[0] * e[1] + a[1] * e[0]) / det
        s = (d[0] * a[1] - d[1] * a[0]) / det
        if t > 0 and 0 <= s <= 1:
            n = np.array([-e[1], e[0]]) / math.hypot(*e)
            n = n if n @ (t * d) < 0 else -n
            hits.append((float(t), n, w.height_m, w.albedo))
    for c in scene.cylinders:
        cc = np.asarray(c.center, float)
        bb = float(d @ cc)
        disc = bb * bb - (cc @ cc - c.radius_m**2)
        if disc >= 0 and bb - math.sqrt(disc) > 0:
            t = bb - math.sqrt(disc)
            hits.append((float(t), (t * d - cc) / c.radius_m, c.height_m, c.albedo))
    return sorted(hits, key=lambda h: h[0])


def facetize(
    scene: Scene,
    edges_rad: np.ndarray,
    *,
    orientation_cap_rad: float = 1.2,
    hard_core_m: float = 0.45,
) -> list[np.ndarray]:
    """The room as the inference's model represents it: facets spanning each wedge.

    For wedge ``k`` with bisector ``beta`` and half-angle ``g``, each surface the bisector
    ray hits, at distance ``d_b`` with unit normal ``n``, becomes the plane through the
    hit point ``P`` with normal ``n``: foot distance ``v = |P . n|``, orientation
    ``phi = angle(foot) - beta`` (docs/model.md; ``geometry.ray_hit_distance_m``:
    ``d_b = v / cos(phi)``), capped at ``|phi| <= orientation_cap_rad`` keeping ``d_b``
    (``v = d_b cos(phi)``), and nearest distance in the wedge
    ``u = v / cos(max(0, |phi| - g))`` (the inverse of ``geometry.foot_distance_m``).
    Heights are capped at the ceiling. A facet within ``hard_core_m`` of a nearer kept
    one is dropped (the prior's hard core is 0.4 m).

    Parameters
    ----------
    scene : Scene
    edges_rad : ndarray of shape (num_wedges, 2)
        From :func:`wedge_edges_rad`.
    orientation_cap_rad : float
        Below the prior's ``orientation_max_rad`` (1.3 rad), so the facets lie inside it.
    hard_core_m : float

    Returns
    -------
    list of ndarray of shape (n_k, 4)
        Per wedge, rows ``[distance_m, height_m, albedo, orientation_rad]`` sorted by
        distance (the layout of :func:`erti.forward.wedge_transient`).
    """
    ceiling = scene.ceiling.height_m if scene.ceiling is not None else math.inf
    out = []
    for lo, hi in np.asarray(edges_rad, float):
        beta, g = 0.5 * (lo + hi), 0.5 * (hi - lo)
        rows: list[list[float]] = []
        for d_b, n, height, albedo in _surface_hits(scene, beta):
            point = d_b * np.array([math.cos(beta), math.sin(beta)])
            foot = (point @ n) * n
            phi = math.remainder(math.atan2(foot[1], foot[0]) - beta, 2 * math.pi)
            phi = max(-orientation_cap_rad, min(orientation_cap_rad, phi))
            v = d_b * math.cos(phi)
            u = v / math.cos(max(0.0, abs(phi) - g))
            if rows and u - rows[-1][0] < hard_core_m:
                continue
            rows.append([u, min(height, ceiling), albedo, phi])
        out.append(np.array(rows, dtype=float).reshape(-1, 4))
    return out


def model_measurement(
    scene: Scene,
    acquisition: Acquisition | None = None,
    *,
    rng: np.random.Generator | int | None = None,
) -> tuple[Measurement, list[np.ndarray]]:
    """Simulate a measurement with the inference's own model (see the module docstring).

    Spot ``k`` sees wedges ``0..k-1`` (erti-model.md section 1), so for the facets
    ``F_j = facetize(scene)[j]`` and the ceiling ``(z_c, a_c)``:

        mean[k, i] = dwell_s * ( gain * sum_{j < k} T_j[i] + visible + background )   (C.1)
        counts[k, i] ~ Poisson(mean[k, i])                                            (C.2)

    with ``T_j = wedge_transient(F_j, (z_c, a_c), g_j, ...)`` (the closed-form model of
    docs/model.md with the acquisition's Gaussian IRF), the light levels of
    :class:`erti.simulate.Acquisition` and the time axis of
    :func:`erti.simulate.resolve_first_bin_s`.

    Parameters
    ----------
    scene : Scene
        Needs a ceiling.
    acquisition : Acquisition, optional
    rng : Generator, int or None

    Returns
    -------
    measurement : Measurement
        ``truth`` is ``scene``; provenance notes say it is model-consistent data.
    facets : list of ndarray of shape (n_k, 4)
        The rendered facet configuration (the truth the inference can represent).
    """
    acq = acquisition or Acquisition()
    rng = np.random.default_rng(rng)
    if scene.ceiling is None:
        raise ErtiError("model_measurement needs a scene with a ceiling")
    edges = wedge_edges_rad(acq.num_spots, acq.spot_span_rad)
    facets = facetize(scene, edges)
    t0 = resolve_first_bin_s(scene, acq)
    irf = None if acq.irf_fwhm_s is None else gaussian_irf(acq.irf_fwhm_s, acq.bin_width_s)
    ceiling = (scene.ceiling.height_m, scene.ceiling.albedo)
    transients = np.array(
        [
            wedge_transient(f, ceiling, 0.5 * (hi - lo), t0, acq.bin_width_s, acq.num_bins, irf)
            for f, (lo, hi) in zip(facets, edges, strict=True)
        ]
    )
    hidden = np.vstack([np.zeros((1, acq.num_bins)), np.cumsum(transients, axis=0)])
    flat = acq.visible_counts_per_bin_per_s + acq.background_counts_per_bin_per_s
    mean = np.maximum(acq.dwell_s * (acq.gain * hidden + flat), 0.0)  # eq. (C.1)
    counts = rng.poisson(mean)  # eq. (C.2)
    meas = Measurement(
        counts=counts,
        bin_width_s=acq.bin_width_s,
        spot_angles_rad=default_spot_angles_rad(acq.num_spots, acq.spot_span_rad),
        dwell_s=acq.dwell_s,
        first_bin_s=t0,
        irf=irf,
        truth=scene,
        provenance=Provenance(
            source=scene.name or "model_consistent",
            format="simulated",
            notes="closed-form facet model with Poisson noise (erti.calibration.rooms)",
        ),
    )
    return meas, facets
