"""Brute-force reference renderer: transients of a :class:`~erti.scene.Scene` by patch sums.

This module is the *independent check* of the closed-form forward model and the light
source of the simulator. It shares no code and no formula with :mod:`erti.forward`: every
surface is cut into small patches and the transient is the sum of their contributions.
(Both take their instrument response from :mod:`erti.irf`; it is not part of the light
transport under check.)

Radiometry (docs/simulator.md; confocal Lambertian): a visible patch of area ``dA``
at distance ``R`` from the origin, height ``z``, whose normal makes cosine ``cos_s`` with
the line to the origin, contributes

    albedo * cos_s**2 * (z / R)**2 / R**4 * dA                                 (3.1)

to the time bin containing ``t = 2 R / c``. Units of the transient: 1/m^2.

Discretisation
--------------
* walls: a grid along the foot and up the height; cylinders: a grid in the angle about
  the axis (near, front-facing arc only: a surface seen from behind gives nothing) and
  in height; the ceiling: a polar grid about the vertical through the origin, over the
  hidden half-plane, out to the largest range the time axis covers. Walls and cylinders
  are clipped at the ceiling height (the ceiling hides whatever stands above it).
* Every surface is first cut where the requested azimuth boundaries cross it, so a patch
  never straddles two wedges; azimuth is a plan-view quantity, so vertical surfaces cut
  into columns exactly.
* Each patch's weight (3.1) is evaluated at its centre and spread over the range interval
  the patch covers: to first order ``R = R0 + a U + b V`` with ``U, V ~ Uniform(-1/2, 1/2)``
  along the two patch axes, so its range density is a trapezoid whose exact CDF is used to
  split the weight between bins (this is what keeps cm-sized patches accurate at 2.4 mm
  range bins).
* Visibility: explicit ray tests from the origin ``(0, 0, 0)`` against every wall
  rectangle and every cylinder, to the patch centre and to the four corners of a sub-grid;
  where they disagree (the patch straddles a shadow edge) the patch's weight is scaled by
  its visible fraction over the whole ``m x m`` sub-grid.

Optionally (``relay_lobe``, a :class:`RelayLobe`) the relay spots are not Lambertian: a
glossy lobe multiplies each patch's weight by ``1 + gain exp(-(e - e0)^2 / 2 w_e^2)
exp(-(a - a0)^2 / 2 w_a^2)``, ``e`` the patch's elevation and ``a`` its azimuth seen from
the origin (docs/simulator.md, eq. S.3's relay lobe; the light docs/model.md N.7 models).

Optionally (``occluded_ceiling``, a fraction ``zeta`` in [0, 1]) the ceiling's patches
hidden behind walls or cylinders still reach the relay with ``zeta`` of their weight:
each ceiling patch's weight is multiplied by ``v + zeta (1 - v)``, ``v`` its visible
fraction (the light docs/model.md N.8 models).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, replace

import numpy as np

from erti.constants import SPEED_OF_LIGHT_M_PER_S
from erti.errors import ErtiError
from erti.scene import Scene

__all__ = [
    "DEFAULT_PATCH_SIZE_M",
    "RelayLobe",
    "DEFAULT_VISIBILITY_SAMPLES",
    "apply_irf",
    "render_azimuth_range",
    "render_spot_histograms",
    "render_wedges",
]

#: Default patch edge length (m). Halving it changes a room transient by well under
#: 0.1 % relative L1 (tests/test_render.py, docs/simulator.md).
DEFAULT_PATCH_SIZE_M = 0.01

#: Sub-grid size of the visibility test on patches that straddle a shadow edge.
DEFAULT_VISIBILITY_SAMPLES = 8

#: Patches per batch (bounds memory: a batch holds ~20 arrays of this length).
_BATCH = 100_000

#: A segment from the origin to a patch is blocked only by hits strictly before the patch.
_T_EPS = 1e-9

#: Smallest trapezoid side (in bins), avoids 0/0 in the CDF; a 1e-3-bin blur is invisible.
_MIN_SPREAD_BINS = 1e-3


@dataclass(frozen=True)
class RelayLobe:
    """A glossy lobe of the relay spots (module docstring): extra light at one elevation.

    Attributes
    ----------
    gain : float
        Peak extra weight relative to the Lambertian relay (0: none).
    elevation_rad, elevation_width_rad : float
        Centre and Gaussian width of the lobe in elevation seen from the edge's base.
    azimuth_rad, azimuth_width_rad : float
        Centre and Gaussian width in azimuth (``atan2(y, x)``).
    """

    gain: float
    elevation_rad: float
    elevation_width_rad: float
    azimuth_rad: float
    azimuth_width_rad: float

    def factor(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        """The weight factor at points ``(x, y, z)`` (m), ndarray of their shape."""
        elev = np.arctan2(z, np.hypot(x, y))
        azim = np.arctan2(y, x)
        de = (elev - self.elevation_rad) / self.elevation_width_rad
        da = (azim - self.azimuth_rad) / self.azimuth_width_rad
        return 1.0 + self.gain * np.exp(-0.5 * (de * de + da * da))


@dataclass(frozen=True)
class _Patches:
    """A batch of surface patches (internal). All arrays of shape (n,)."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    weight: np.ndarray  # albedo * cos_s^2 * (z/R)^2 / R^4 * dA, eq. (3.1), before visibility
    spread_a_m: np.ndarray  # range extent along the first patch axis (m)
    spread_b_m: np.ndarray  # range extent along the second patch axis (m)
    edge_a: np.ndarray  # (n, 3) the patch's first edge vector (m)
    edge_b: np.ndarray  # (n, 3) the patch's second edge vector (m)

    def take(self, index) -> _Patches:
        return _Patches(*(getattr(self, f)[index] for f in self.__dataclass_fields__))


# --- the instrument response (built by erti.irf.gaussian_irf) -------------------------
def apply_irf(transients: np.ndarray, irf: np.ndarray | None) -> np.ndarray:
    """Convolve transients along their last axis with a centred instrument response.

    Parameters
    ----------
    transients : ndarray of shape (..., num_bins)
    irf : ndarray of shape (num_irf_bins,) or None
        Odd length, time zero at the centre sample ('same' alignment). ``None``: no blur.

    Returns
    -------
    ndarray of the same shape as ``transients``.
    """
    transients = np.asarray(transients, dtype=float)
    if irf is None:
        return transients
    irf = np.asarray(irf, dtype=float)
    if irf.ndim != 1 or irf.size % 2 != 1:
        raise ErtiError(f"irf must be 1-D with an odd number of samples, got shape {irf.shape}")
    half = irf.size // 2
    flat = transients.reshape(-1, transients.shape[-1])
    n = flat.shape[-1]
    out = np.empty_like(flat)
    for i, row in enumerate(flat):
        # full convolution, then the window aligned so that the centre sample is lag zero
        out[i] = np.convolve(row, irf, mode="full")[half : half + n]
    return out.reshape(transients.shape)


# --- discretisation -------------------------------------------------------------------
def _ray_segment_params(p0: np.ndarray, p1: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Foot parameters ``u`` in (0, 1) where rays from the origin at ``theta`` cross p0->p1."""
    e = p1 - p0
    d = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    # origin + s d = p0 + u e  ->  [d, -e] [s, u]^T = p0
    det = -d[:, 0] * e[1] + e[0] * d[:, 1]
    ok = np.abs(det) > 1e-15
    det = np.where(ok, det, 1.0)
    s = (-p0[0] * e[1] + e[0] * p0[1]) / det
    u = (d[:, 0] * p0[1] - d[:, 1] * p0[0]) / det
    keep = ok & (s > 0) & (u > 0) & (u < 1)
    return np.sort(u[keep])


def _inside(theta: np.ndarray, theta_lo: float, theta_hi: float) -> np.ndarray:
    return (theta >= theta_lo) & (theta <= theta_hi)


def _wall_patches(
    wall, height_m: float, cuts: np.ndarray, patch_m: float, rng
) -> Iterator[_Patches]:
    p0 = np.asarray(wall.p0, dtype=float)
    p1 = np.asarray(wall.p1, dtype=float)
    e = p1 - p0
    length = float(np.hypot(*e))
    tangent = e / length
    normal = np.array([-tangent[1], tangent[0]])
    us = np.concatenate([[0.0], _ray_segment_params(p0, p1, cuts), [1.0]])
    n_z = max(1, math.ceil(height_m / patch_m))
    dz = height_m / n_z
    zc = (np.arange(n_z) + 0.5) * dz
    for ua, ub in zip(us[:-1], us[1:], strict=True):
        mid = p0 + 0.5 * (ua + ub) * e
        if not _inside(np.arctan2(mid[1:], mid[:1]), cuts[0], cuts[-1])[0]:
            continue
        piece = (ub - ua) * length
        if piece <= 0:
            continue
        n_s = max(1, math.ceil(piece / patch_m))
        ds = piece / n_s
        sc = ua * length + (np.arange(n_s) + 0.5) * ds
        s, z = np.meshgrid(sc, zc, indexing="ij")
        s, z = s.ravel(), z.ravel()
        if rng is not None:  # stratified jitter of the evaluation point inside each patch
            s = s + (rng.random(s.size) - 0.5) * ds
            z = z + (rng.random(z.size) - 0.5) * dz
        x = p0[0] + s * tangent[0]
        y = p0[1] + s * tangent[1]
        r = np.sqrt(x * x + y * y + z * z)
        cos_s = np.abs(x * normal[0] + y * normal[1]) / r  # two-sided: the face towards 0
        weight = wall.albedo * cos_s**2 * (z / r) ** 2 / r**4 * (ds * dz)  # eq. (3.1)
        grad_s = np.abs(x * tangent[0] + y * tangent[1]) / r  # dR/ds
        edge_a = np.broadcast_to(ds * np.array([tangent[0], tangent[1], 0.0]), (x.size, 3))
        edge_b = np.broadcast_to(np.array([0.0, 0.0, dz]), (x.size, 3))
        yield _Patches(x, y, z, weight, ds * grad_s, dz * z / r, edge_a, edge_b)


def _cylinder_patches(
    cyl, height_m: float, cuts: np.ndarray, patch_m: float, rng
) -> Iterator[_Patches]:
    c = np.asarray(cyl.center, dtype=float)
    rho = cyl.radius_m
    d = float(np.hypot(*c))
    # front-facing arc: outward normal n(psi) with n . (0 - P) > 0  <=>  cos(psi - psi_o) > rho/d
    psi_o = math.atan2(-c[1], -c[0])
    half = math.acos(rho / d)
    # cut where the wedge-boundary rays meet the near arc
    u = np.stack([np.cos(cuts), np.sin(cuts)], axis=1)
    uc = u @ c
    disc = uc**2 - (d * d - rho * rho)
    hit = (disc > 0) & (uc > 0)
    s_near = uc[hit] - np.sqrt(disc[hit])
    pts = s_near[:, None] * u[hit] - c
    psi_cut = np.arctan2(pts[:, 1], pts[:, 0]) - psi_o
    psi_cut = (psi_cut + np.pi) % (2 * np.pi) - np.pi
    psi_cut = np.sort(psi_cut[np.abs(psi_cut) < half])
    psis = np.concatenate([[-half], psi_cut, [half]]) + psi_o
    n_z = max(1, math.ceil(height_m / patch_m))
    dz = height_m / n_z
    zc = (np.arange(n_z) + 0.5) * dz
    for pa, pb in zip(psis[:-1], psis[1:], strict=True):
        pm = 0.5 * (pa + pb)
        mid = c + rho * np.array([math.cos(pm), math.sin(pm)])
        if not _inside(np.arctan2(mid[1:], mid[:1]), cuts[0], cuts[-1])[0]:
            continue
        arc = (pb - pa) * rho
        if arc <= 0:
            continue
        n_psi = max(1, math.ceil(arc / patch_m), math.ceil((pb - pa) / 0.05))
        dpsi = (pb - pa) / n_psi
        pc = pa + (np.arange(n_psi) + 0.5) * dpsi
        psi, z = np.meshgrid(pc, zc, indexing="ij")
        psi, z = psi.ravel(), z.ravel()
        if rng is not None:
            psi = psi + (rng.random(psi.size) - 0.5) * dpsi
            z = z + (rng.random(z.size) - 0.5) * dz
        nx, ny = np.cos(psi), np.sin(psi)
        x = c[0] + rho * nx
        y = c[1] + rho * ny
        r = np.sqrt(x * x + y * y + z * z)
        cos_s = np.maximum(0.0, -(x * nx + y * ny) / r)  # outward normal; back faces give 0
        weight = cyl.albedo * cos_s**2 * (z / r) ** 2 / r**4 * (rho * dpsi * dz)  # eq. (3.1)
        grad_s = np.abs(-x * ny + y * nx) / r  # dR/ds along the tangent (-sin, cos)
        edge_a = rho * dpsi * np.stack([-ny, nx, np.zeros_like(nx)], axis=1)
        edge_b = np.broadcast_to(np.array([0.0, 0.0, dz]), (x.size, 3))
        yield _Patches(x, y, z, weight, rho * dpsi * grad_s, dz * z / r, edge_a, edge_b)


def _ceiling_patches(
    ceiling, cuts: np.ndarray, r_min_m: float, r_max_m: float, patch_m: float, rng
) -> Iterator[_Patches]:
    zc = ceiling.height_m
    if r_max_m <= r_min_m:
        return
    n_r = max(1, math.ceil((r_max_m - r_min_m) / patch_m))
    dr = (r_max_m - r_min_m) / n_r
    rings = r_min_m + (np.arange(n_r) + 0.5) * dr
    widths = np.diff(cuts)
    # patches per (ring, azimuth piece): about patch_m along the arc
    n_theta = np.maximum(1, np.ceil(rings[:, None] * widths[None, :] / patch_m)).astype(np.int64)
    per_ring = n_theta.sum(axis=1)
    ring_batch = max(1, _BATCH // max(1, int(per_ring.max())))
    for start in range(0, n_r, ring_batch):
        sl = slice(start, start + ring_batch)
        counts = n_theta[sl].ravel()
        r_rep = np.repeat(np.repeat(rings[sl], widths.size), counts)
        lo_rep = np.repeat(np.tile(cuts[:-1], rings[sl].size), counts)
        w_rep = np.repeat(np.tile(widths, rings[sl].size), counts)
        n_rep = np.repeat(counts, counts)
        first = np.cumsum(counts) - counts
        j = np.arange(counts.sum()) - np.repeat(first, counts)
        dtheta = w_rep / n_rep
        theta = lo_rep + (j + 0.5) * dtheta
        r = r_rep
        if rng is not None:
            theta = theta + (rng.random(theta.size) - 0.5) * dtheta
            r = r + (rng.random(r.size) - 0.5) * dr
        x, y = r * np.cos(theta), r * np.sin(theta)
        z = np.full_like(x, zc)
        big_r = np.sqrt(r * r + zc * zc)
        cos_s = zc / big_r  # normal (0, 0, -1)
        area = r * dr * dtheta
        weight = ceiling.albedo * cos_s**2 * (zc / big_r) ** 2 / big_r**4 * area  # eq. (3.1)
        ct, st = np.cos(theta), np.sin(theta)
        edge_a = dr * np.stack([ct, st, np.zeros_like(ct)], axis=1)
        edge_b = (r * dtheta)[:, None] * np.stack([-st, ct, np.zeros_like(ct)], axis=1)
        yield _Patches(x, y, z, weight, dr * r / big_r, np.zeros_like(r), edge_a, edge_b)


# --- visibility -----------------------------------------------------------------------
def _visible(x: np.ndarray, y: np.ndarray, z: np.ndarray, scene: Scene, clip_m: float):
    """Boolean (n,): the segment from the origin to each point hits no surface."""
    vis = np.ones(x.size, dtype=bool)
    for wall in scene.walls:
        h = min(wall.height_m, clip_m)
        ex, ey = wall.p1[0] - wall.p0[0], wall.p1[1] - wall.p0[1]
        # t P_xy = p0 + u e  ->  [P_xy, -e] [t, u]^T = p0
        det = -x * ey + ex * y
        ok = np.abs(det) > 1e-15
        det = np.where(ok, det, 1.0)
        t = (-wall.p0[0] * ey + ex * wall.p0[1]) / det
        u = (x * wall.p0[1] - y * wall.p0[0]) / det
        blocked = ok & (t > 0) & (t < 1 - _T_EPS) & (u >= 0) & (u <= 1) & (t * z < h)
        vis &= ~blocked
    for cyl in scene.cylinders:
        h = min(cyl.height_m, clip_m)
        cx, cy = cyl.center
        pp = x * x + y * y
        pc = x * cx + y * cy
        disc = pc * pc - pp * (cx * cx + cy * cy - cyl.radius_m**2)
        ok = disc > 0
        t1 = (pc - np.sqrt(np.where(ok, disc, 0.0))) / np.where(pp > 0, pp, 1.0)
        # the ray rises from z = 0: if it enters the footprint above the top it never hits
        blocked = ok & (t1 > 0) & (t1 < 1 - _T_EPS) & (t1 * z < h)
        vis &= ~blocked
    return vis


def _visible_fraction(p: _Patches, scene: Scene, clip_m: float, m: int) -> np.ndarray:
    """Visible fraction (n,) of each patch.

    The centre and the four corners of an ``m x m`` sub-grid are tested; where they
    disagree (the patch straddles a shadow edge) the fraction is the mean over all
    ``m * m`` sub-grid points, so a shadow edge costs ~1/(2m) of a patch, not 1/2.
    """
    if not scene.walls and not scene.cylinders:
        return np.ones(p.x.size)
    centre = np.stack([p.x, p.y, p.z], axis=1)
    vis = _visible(p.x, p.y, p.z, scene, clip_m).astype(float)
    if m <= 1:
        return vis
    off = (np.arange(m) + 0.5) / m - 0.5  # sub-grid offsets in patch units
    mixed = np.zeros(p.x.size, dtype=bool)
    for a in (off[0], off[-1]):
        for b in (off[0], off[-1]):
            q = centre + a * p.edge_a + b * p.edge_b
            mixed |= _visible(q[:, 0], q[:, 1], q[:, 2], scene, clip_m) != (vis > 0)
    idx = np.flatnonzero(mixed)
    if idx.size:
        a, b = np.meshgrid(off, off, indexing="ij")
        a, b = a.ravel(), b.ravel()
        step = max(1, _BATCH // (m * m))
        for s in range(0, idx.size, step):
            i = idx[s : s + step]
            q = (
                centre[i, None, :]
                + a[None, :, None] * p.edge_a[i, None, :]
                + b[None, :, None] * p.edge_b[i, None, :]
            ).reshape(-1, 3)
            v = _visible(q[:, 0], q[:, 1], q[:, 2], scene, clip_m).reshape(i.size, m * m)
            vis[i] = v.mean(axis=1)
    return vis


# --- binning --------------------------------------------------------------------------
def _trapezoid_cdf(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """CDF at ``x`` of ``a U + b V`` (U, V ~ Uniform(-1/2, 1/2)), ``a, b > 0``.

    ``F(x) = [q(x + p) - q(x + m) - q(x - m) + q(x - p)] / (a b)`` with
    ``q(t) = max(t, 0)^2 / 2``, ``p = (a + b)/2``, ``m = |a - b|/2``.
    """
    p = 0.5 * (a + b)
    m = 0.5 * np.abs(a - b)

    def q(t):
        return 0.5 * np.maximum(t, 0.0) ** 2

    f = (q(x + p) - q(x + m) - q(x - m) + q(x - p)) / (a * b)
    return np.clip(f, 0.0, 1.0)


def _bin_patches(
    p: _Patches,
    groups: np.ndarray,
    num_groups: int,
    first_range_m: float,
    bin_range_m: float,
    num_bins: int,
) -> np.ndarray:
    """Histogram (num_groups, num_bins) of patch weights split over their range intervals."""
    r = np.sqrt(p.x * p.x + p.y * p.y + p.z * p.z)
    centre = (r - first_range_m) / bin_range_m  # in bins
    a = np.maximum(p.spread_a_m / bin_range_m, _MIN_SPREAD_BINS)
    b = np.maximum(p.spread_b_m / bin_range_m, _MIN_SPREAD_BINS)
    lo = centre - 0.5 * (a + b)
    i0 = np.floor(lo).astype(np.int64)
    k = int(np.ceil(np.max(a + b))) + 2 if r.size else 1
    edges = i0[:, None] + np.arange(k + 1)[None, :]
    cdf = _trapezoid_cdf(edges - centre[:, None], a[:, None], b[:, None])
    frac = np.diff(cdf, axis=1)  # (n, k): share of the patch in bins i0 .. i0+k-1
    idx = edges[:, :-1]
    ok = (idx >= 0) & (idx < num_bins) & (frac > 0)
    flat = (groups[:, None] * num_bins + idx)[ok]
    vals = (frac * p.weight[:, None])[ok]
    return np.bincount(flat, weights=vals, minlength=num_groups * num_bins).reshape(
        num_groups, num_bins
    )


# --- public API -----------------------------------------------------------------------
def _check_axis(first_bin_s: float, bin_width_s: float, num_bins: int) -> None:
    if not (math.isfinite(bin_width_s) and bin_width_s > 0):
        raise ErtiError(f"bin_width_s must be a positive number of seconds, got {bin_width_s}")
    if not math.isfinite(first_bin_s):
        raise ErtiError(f"first_bin_s must be finite, got {first_bin_s}")
    if int(num_bins) != num_bins or num_bins < 1:
        raise ErtiError(f"num_bins must be a positive integer, got {num_bins}")


def render_wedges(
    scene: Scene,
    wedge_edges_rad: np.ndarray,
    first_bin_s: float,
    bin_width_s: float,
    num_bins: int,
    *,
    patch_size_m: float = DEFAULT_PATCH_SIZE_M,
    irf: np.ndarray | None = None,
    rng: np.random.Generator | int | None = None,
    visibility_samples: int = DEFAULT_VISIBILITY_SAMPLES,
    relay_lobe: RelayLobe | None = None,
    occluded_ceiling: float = 0.0,
) -> np.ndarray:
    """Transients of the parts of a scene lying in azimuth wedges, by brute-force patch sums.

    The scene is discretised once (cut at every wedge boundary); each patch is assigned to
    the wedges containing its azimuth and its weight, eq. (3.1), split over the time bins
    its range interval covers.

    Parameters
    ----------
    scene : Scene
        Walls, cylinders and ceiling (metres).
    wedge_edges_rad : ndarray of shape (L, 2)
        ``[theta_lo, theta_hi]`` azimuths per wedge (rad), within [0, pi].
    first_bin_s : float
        Leading edge of bin 0 (s, round-trip time of flight from the edge base).
    bin_width_s : float
        Bin width (s). Bin ``i`` collects ranges ``c t / 2`` for ``t`` in
        ``[first_bin_s + i bin_width_s, first_bin_s + (i + 1) bin_width_s]``.
    num_bins : int
    patch_size_m : float
        Patch edge length (m); the default keeps the discretisation error of a room-scale
        transient far below 0.1 % relative L1.
    irf : ndarray of shape (num_irf_bins,) or None
        Instrument response at ``bin_width_s`` (odd length, centred, sum 1), convolved
        after binning; ``None`` for the bare transient.
    rng : Generator, int or None
        ``None`` (default): deterministic midpoint patches. Otherwise each patch's
        evaluation point is drawn uniformly inside it (stratified sampling).
    visibility_samples : int
        Patches that straddle a shadow edge (their centre and sub-grid corners disagree)
        get a visible fraction from ``visibility_samples**2`` ray tests; 1: centre only.
    relay_lobe : RelayLobe or None
        A glossy lobe of the relay spots (module docstring); ``None``: Lambertian.
    occluded_ceiling : float
        Share in [0, 1] of a hidden ceiling patch's light that reaches the relay all the
        same (module docstring); 0: the ceiling behind walls is dark.

    Returns
    -------
    ndarray of shape (L, num_bins)
        Transient per wedge (1/m^2 per bin).
    """
    _check_axis(first_bin_s, bin_width_s, num_bins)
    if not (math.isfinite(patch_size_m) and patch_size_m > 0):
        raise ErtiError(f"patch_size_m must be a positive number of metres, got {patch_size_m}")
    edges = np.asarray(wedge_edges_rad, dtype=float)
    if edges.ndim != 2 or edges.shape[1] != 2 or edges.shape[0] < 1:
        raise ErtiError(f"wedge_edges_rad must have shape (L, 2), got {edges.shape}")
    if np.any(edges[:, 0] > edges[:, 1]) or np.any(edges < -1e-12) or np.any(edges > np.pi + 1e-12):
        raise ErtiError("wedge_edges_rad: each row must be [lo, hi] with 0 <= lo <= hi <= pi")
    edges = np.clip(edges, 0.0, np.pi)
    rng = None if rng is None else np.random.default_rng(rng)
    num_bins = int(num_bins)
    if int(visibility_samples) != visibility_samples or visibility_samples < 1:
        raise ErtiError(f"visibility_samples must be an integer >= 1, got {visibility_samples}")
    visibility_samples = int(visibility_samples)
    zeta = float(occluded_ceiling)
    if not 0.0 <= zeta <= 1.0:
        raise ErtiError(f"occluded_ceiling must be a fraction in [0, 1], got {occluded_ceiling}")

    cuts = np.unique(edges)
    if cuts.size < 2:
        return np.zeros((edges.shape[0], num_bins))
    num_groups = cuts.size - 1
    # membership (L, num_groups): elementary interval j lies inside wedge l
    member = (cuts[None, :-1] >= edges[:, :1] - 1e-12) & (cuts[None, 1:] <= edges[:, 1:] + 1e-12)

    half_c = 0.5 * SPEED_OF_LIGHT_M_PER_S
    first_range_m = half_c * first_bin_s
    bin_range_m = half_c * bin_width_s
    last_range_m = first_range_m + num_bins * bin_range_m
    clip_m = scene.ceiling.height_m if scene.ceiling is not None else np.inf

    def batches() -> Iterator[tuple[_Patches, bool]]:
        for wall in scene.walls:
            for p in _wall_patches(wall, min(wall.height_m, clip_m), cuts, patch_size_m, rng):
                yield p, False
        for cyl in scene.cylinders:
            for p in _cylinder_patches(cyl, min(cyl.height_m, clip_m), cuts, patch_size_m, rng):
                yield p, False
        if scene.ceiling is not None:
            zc = scene.ceiling.height_m
            r_lo = math.sqrt(max(0.0, first_range_m**2 - zc**2))
            r_hi = math.sqrt(max(0.0, last_range_m**2 - zc**2))
            for p in _ceiling_patches(scene.ceiling, cuts, r_lo, r_hi, patch_size_m, rng):
                yield p, True

    hist = np.zeros((num_groups, num_bins))
    for p, is_ceiling in batches():
        for s in range(0, p.x.size, _BATCH):
            q = p.take(slice(s, s + _BATCH))
            keep = _inside(np.arctan2(q.y, q.x), cuts[0], cuts[-1]) & (q.weight > 0)
            q = q.take(keep)
            if q.x.size == 0:
                continue
            frac = _visible_fraction(q, scene, clip_m, visibility_samples)
            if is_ceiling and zeta > 0.0:
                frac = frac + zeta * (1.0 - frac)
            if relay_lobe is not None:
                frac = frac * relay_lobe.factor(q.x, q.y, q.z)
            q = replace(q, weight=q.weight * frac).take(frac > 0)
            if q.x.size == 0:
                continue
            groups = np.clip(
                np.searchsorted(cuts, np.arctan2(q.y, q.x), side="right") - 1, 0, num_groups - 1
            )
            hist += _bin_patches(q, groups, num_groups, first_range_m, bin_range_m, num_bins)
    return apply_irf(member.astype(float) @ hist, irf)


def render_azimuth_range(
    scene: Scene,
    theta_lo_rad: float,
    theta_hi_rad: float,
    first_bin_s: float,
    bin_width_s: float,
    num_bins: int,
    *,
    patch_size_m: float = DEFAULT_PATCH_SIZE_M,
    irf: np.ndarray | None = None,
    rng: np.random.Generator | int | None = None,
    visibility_samples: int = DEFAULT_VISIBILITY_SAMPLES,
    occluded_ceiling: float = 0.0,
) -> np.ndarray:
    """Transient of the part of a scene whose azimuth lies in ``[theta_lo_rad, theta_hi_rad]``.

    See :func:`render_wedges` for the parameters.

    Returns
    -------
    ndarray of shape (num_bins,)
        Transient (1/m^2 per bin).
    """
    return render_wedges(
        scene,
        np.array([[theta_lo_rad, theta_hi_rad]]),
        first_bin_s,
        bin_width_s,
        num_bins,
        patch_size_m=patch_size_m,
        irf=irf,
        rng=rng,
        visibility_samples=visibility_samples,
        occluded_ceiling=occluded_ceiling,
    )[0]


def render_spot_histograms(
    scene: Scene,
    spot_angles_rad: np.ndarray,
    first_bin_s: float,
    bin_width_s: float,
    num_bins: int,
    **kw,
) -> np.ndarray:
    """Hidden-scene light seen by each floor spot: the azimuths ``[phi_k + pi, pi]``.

    Rendered once as wedges and accumulated, so ``out[k + 1] - out[k]`` is exactly the
    transient of wedge ``k`` = ``[phi_{k+1} + pi, phi_k + pi]``.

    Parameters
    ----------
    spot_angles_rad : ndarray of shape (N,)
        Floor polar angles ``phi_k`` in [-pi, 0], strictly decreasing.
    **kw
        ``patch_size_m``, ``irf``, ``rng``, ``visibility_samples``, ``relay_lobe``,
        ``occluded_ceiling``: see :func:`render_wedges`.

    Returns
    -------
    ndarray of shape (N, num_bins)
        Transient per spot (1/m^2 per bin); row 0 is zero when ``phi_0 = 0``.
    """
    phi = np.asarray(spot_angles_rad, dtype=float)
    if phi.ndim != 1 or phi.size < 1:
        raise ErtiError(f"spot_angles_rad must be 1-D and non-empty, got shape {phi.shape}")
    if np.any(phi > 1e-9) or np.any(phi < -np.pi - 1e-9) or np.any(np.diff(phi) >= 0):
        raise ErtiError("spot_angles_rad must lie in [-pi, 0] rad and strictly decrease")
    seen = np.clip(phi + np.pi, 0.0, np.pi)
    # first the light of [seen_0, pi] (empty when phi_0 = 0), then the wedges
    # [seen_{k+1}, seen_k]; a zero-width wedge renders as zero
    edges = np.concatenate([[[seen[0], np.pi]], np.stack([seen[1:], seen[:-1]], axis=1)])
    parts = render_wedges(scene, edges, first_bin_s, bin_width_s, num_bins, **kw)
    return np.cumsum(parts, axis=0)
