"""Geometry of a reconstruction as meshes and plan-view grids.

Meshes are in erti's frame (origin at the edge base, occluding wall along +x at y = 0,
hidden scene y > 0, z up), in metres:

* every facet is a vertical quadrilateral from the floor to its height between its floor
  end points ``p0`` and ``p1``, written as **two triangles** wound so that their normal
  faces the edge (the side the measurement saw); its 4 vertices are not shared with any
  other facet, so a per-vertex colour is also a per-facet colour;
* the ceiling (if any) is a polygon over the reconstructed extent (see
  :func:`ceiling_outline_xy`) at its height, fanned into triangles from the origin (one
  per wedge), its normal facing down.

Facet colours encode albedo (viridis, scaled to the facets' albedo range); the ceiling
is light grey. The occupancy grid (:func:`occupancy_grid`) marks the plan-view cells that
a facet's floor segment crosses. Plotting, the report and the exporters
(:mod:`erti.export`, file formats in :mod:`erti.io.mesh`) all take their geometry from
here.
"""

from __future__ import annotations

import math

import numpy as np

from erti.errors import ErtiError
from erti.io.mesh import OccupancyGrid, RoomMesh
from erti.reconstruction import FacetEstimate, Reconstruction

__all__ = ["ceiling_outline_xy", "facet_quads", "occupancy_grid", "room_mesh"]

_CEILING_RGB = (0.82, 0.82, 0.85)


def facet_quads(result: Reconstruction) -> np.ndarray:
    """Corner points of every facet's vertical quadrilateral.

    Returns
    -------
    ndarray of shape (num_facets, 4, 3)
        (x, y, z) in metres: ``p0`` on the floor, ``p1`` on the floor, ``p1`` at the
        facet's height, ``p0`` at its height.
    """
    quads = np.zeros((len(result.facets), 4, 3))
    for i, f in enumerate(result.facets):
        quads[i, 0, :2] = f.p0
        quads[i, 1, :2] = f.p1
        quads[i, 2, :2] = f.p1
        quads[i, 3, :2] = f.p0
        quads[i, 2:, 2] = f.height_m
    return quads


def ceiling_outline_xy(result: Reconstruction) -> np.ndarray:
    """Plan-view outline of the reconstructed extent, where the ceiling is drawn.

    The outline starts at the origin and follows, wedge by wedge in order of increasing
    azimuth, the farthest facet of each wedge (its end points ``p0`` then ``p1``). A
    wedge without facets takes the two points on its bounding rays at a radius
    interpolated from the other wedges' farthest reach. The outline is star-shaped about
    the origin, so a fan of triangles from the origin covers it exactly.

    Returns
    -------
    ndarray of shape (num_points, 2)
        (x, y) in metres, the origin first; empty (0, 2) if there are no wedges.
    """
    if not result.wedges:
        return np.zeros((0, 2))
    farthest: dict[int, FacetEstimate] = {}
    for f in result.facets:
        if f.wedge not in farthest or f.distance_m > farthest[f.wedge].distance_m:
            farthest[f.wedge] = f
    wedges = sorted(result.wedges, key=lambda w: w.theta_min_rad)
    reach = {k: max(math.hypot(*f.p0), math.hypot(*f.p1)) for k, f in farthest.items()}
    known = sorted(reach)
    points = [(0.0, 0.0)]
    for w in wedges:
        f = farthest.get(w.index)
        if f is not None:
            points.extend([f.p0, f.p1])
            continue
        radius = float(np.interp(w.index, known, [reach[k] for k in known])) if known else 1.0
        for theta in (w.theta_min_rad, w.theta_max_rad):
            points.append((radius * math.cos(theta), radius * math.sin(theta)))
    return np.asarray(points, dtype=float)


def _albedo_rgb(albedo: np.ndarray) -> np.ndarray:
    """Viridis colours (n, 3) in [0, 1] for albedos scaled to their own range."""
    from matplotlib import colormaps

    if albedo.size == 0:
        return np.zeros((0, 3))
    lo, hi = float(albedo.min()), float(albedo.max())
    scaled = np.zeros_like(albedo) if hi <= lo else (albedo - lo) / (hi - lo)
    return np.asarray(colormaps["viridis"](scaled))[:, :3]


def room_mesh(result: Reconstruction, *, include_ceiling: bool = True) -> RoomMesh:
    """Build the triangle mesh of the facets (two triangles each) and the ceiling."""
    quads = facet_quads(result)
    n = len(quads)
    vertices = [quads.reshape(-1, 3)]
    faces = []
    for i in range(n):
        b = 4 * i
        # Wind so the normal faces the origin: the cross product of (p1 - p0) and z.
        p0, p1 = quads[i, 0, :2], quads[i, 1, :2]
        normal = np.array([p1[1] - p0[1], -(p1[0] - p0[0])])
        if np.dot(normal, -0.5 * (p0 + p1)) >= 0:
            faces += [(b, b + 1, b + 2), (b, b + 2, b + 3)]
        else:
            faces += [(b, b + 2, b + 1), (b, b + 3, b + 2)]
    rgb = _albedo_rgb(np.array([f.albedo for f in result.facets]))
    vertex_rgb = [np.repeat(rgb, 4, axis=0)]
    face_rgb = [np.repeat(rgb, 2, axis=0)]
    if include_ceiling and result.detected_ceiling is not None:
        outline = ceiling_outline_xy(result)
        if len(outline) >= 3:
            base = 4 * n
            ring = np.column_stack([outline, np.full(len(outline), result.ceiling.height_m)])
            vertices.append(ring)
            # Fan from the origin (index 0); the outline runs counter-clockwise seen from
            # above, so (0, j+1, j) faces down, towards the floor. Consecutive points on
            # one shared wedge ray are collinear with the origin: those triangles have no
            # area and are dropped, leaving one triangle per wedge.
            tri = []
            for j in range(1, len(outline) - 1):
                a, b = outline[j], outline[j + 1]
                if abs(a[0] * b[1] - a[1] * b[0]) > 1e-12 * max(1.0, a @ a + b @ b):
                    tri.append((base, base + j + 1, base + j))
            faces += tri
            vertex_rgb.append(np.tile(_CEILING_RGB, (len(outline), 1)))
            face_rgb.append(np.tile(_CEILING_RGB, (len(tri), 1)))
    return RoomMesh(
        vertices=np.concatenate(vertices, axis=0),
        faces=np.asarray(faces, dtype=np.int64).reshape(-1, 3),
        vertex_rgb=np.concatenate(vertex_rgb, axis=0),
        face_rgb=np.concatenate(face_rgb, axis=0),
        num_facet_faces=2 * n,
    )


def _segment_cells(p0: np.ndarray, p1: np.ndarray, origin: np.ndarray, cell: float):
    """Indices (ix, iy) of every grid cell the segment p0-p1 passes through.

    The segment's parameter ``s`` in [0, 1] is cut at every crossing of a grid line;
    the midpoint of each piece lies inside exactly one crossed cell.
    """
    a = (np.asarray(p0, float) - origin) / cell
    b = (np.asarray(p1, float) - origin) / cell
    d = b - a
    cuts = [0.0, 1.0]
    for axis in range(2):
        if d[axis] != 0:
            lo, hi = sorted((a[axis], b[axis]))
            lines = np.arange(math.ceil(lo), math.floor(hi) + 1)
            cuts.extend(((lines - a[axis]) / d[axis]).tolist())
    s = np.unique(np.clip(cuts, 0.0, 1.0))
    mids = 0.5 * (s[:-1] + s[1:]) if len(s) > 1 else s
    pts = a + mids[:, None] * d
    return np.floor(pts).astype(int)


def occupancy_grid(
    result: Reconstruction, *, cell_size_m: float = 0.05, weighted: bool = False
) -> OccupancyGrid:
    """Rasterise the facets' floor segments onto a plan-view grid.

    Parameters
    ----------
    result : Reconstruction
    cell_size_m : float
        Cell edge length (m), > 0.
    weighted : bool
        If true a crossed cell holds the largest existence probability of the facets
        crossing it; otherwise 1.

    Returns
    -------
    OccupancyGrid
        The grid covers the facets and the origin with one free cell of margin, and
        starts at ``y = -cell_size_m`` so the occluding wall's line lies inside it.
    """
    if not (math.isfinite(cell_size_m) and cell_size_m > 0):
        raise ErtiError(f"cell size must be a positive number of metres, got {cell_size_m}")
    pts = [np.zeros(2)] + [np.asarray(p) for f in result.facets for p in (f.p0, f.p1)]
    pts = np.asarray(pts)
    lo = np.floor(pts.min(axis=0) / cell_size_m) * cell_size_m - cell_size_m
    hi = np.ceil(pts.max(axis=0) / cell_size_m) * cell_size_m + cell_size_m
    nx, ny = np.round((hi - lo) / cell_size_m).astype(int).tolist()
    if nx * ny > 50_000_000:
        raise ErtiError(f"occupancy grid of {nx} x {ny} cells is too large; use a larger cell")
    grid = np.zeros((ny, nx), dtype=np.float32)
    for f in result.facets:
        value = f.existence_probability if weighted else 1.0
        cells = _segment_cells(np.asarray(f.p0), np.asarray(f.p1), lo, cell_size_m)
        ix = np.clip(cells[:, 0], 0, nx - 1)
        iy = np.clip(cells[:, 1], 0, ny - 1)
        grid[iy, ix] = np.maximum(grid[iy, ix], value)
    return OccupancyGrid(occupancy=grid, origin_xy_m=lo, cell_size_m=float(cell_size_m))
