"""Export a reconstruction: a 3D mesh of the room, or a 2D occupancy grid of its plan.

Meshes are in erti's frame (origin at the edge base, occluding wall along +x at y = 0,
hidden scene y > 0, z up), in metres:

* every facet is a vertical quadrilateral from the floor to its height between its floor
  end points ``p0`` and ``p1``, written as **two triangles** wound so that their normal
  faces the edge (the side the measurement saw); its 4 vertices are not shared with any
  other facet, so a per-vertex colour is also a per-facet colour;
* the ceiling (if any) is a polygon over the reconstructed extent (see
  :func:`ceiling_outline_xy`) at its height, fanned into triangles from the origin (one
  per wedge), its normal facing down.

Formats, all written here without a mesh library: PLY (ASCII or binary little-endian;
per-vertex and per-face ``red green blue`` colours), OBJ (per-vertex colours as the
common ``v x y z r g b`` extension), binary glTF 2.0 (``.glb``: a JSON chunk and a BIN
chunk, vertex ``COLOR_0``, a double-sided material, and a root-node rotation that maps
erti's z-up frame onto glTF's y-up convention; the vertex data stay in erti's frame).
Facet colours encode albedo (viridis, scaled to the facets' albedo range); the ceiling
is light grey.

The occupancy grid (:func:`occupancy_grid`) marks the plan-view cells that a facet's
floor segment crosses.
"""

from __future__ import annotations

import json
import math
import os
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from erti.errors import ErtiError
from erti.io.atomic import atomic_path
from erti.reconstruction import FRAME_DESCRIPTION, FacetEstimate, Reconstruction

__all__ = [
    "GRID_FORMATS",
    "MESH_FORMATS",
    "OccupancyGrid",
    "RoomMesh",
    "ceiling_outline_xy",
    "export_result",
    "facet_quads",
    "occupancy_grid",
    "room_mesh",
    "write_glb",
    "write_obj",
    "write_occupancy",
    "write_ply",
]

MESH_FORMATS = (".ply", ".obj", ".glb")
GRID_FORMATS = (".npz", ".png")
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


@dataclass(frozen=True)
class RoomMesh:
    """A triangle mesh of the reconstructed room.

    Attributes
    ----------
    vertices : ndarray of shape (num_vertices, 3)
        Positions (m) in erti's frame.
    faces : ndarray of shape (num_faces, 3), int
        Vertex indices of each triangle, counter-clockwise seen from the side the
        normal points to.
    vertex_rgb, face_rgb : ndarray of shape (num_vertices, 3) / (num_faces, 3)
        Colours in [0, 1].
    num_facet_faces : int
        The first ``2 * num_facets`` faces are the facets, the rest the ceiling.
    """

    vertices: np.ndarray
    faces: np.ndarray
    vertex_rgb: np.ndarray
    face_rgb: np.ndarray
    num_facet_faces: int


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
    if include_ceiling and result.ceiling is not None:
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


def _u8(rgb: np.ndarray) -> np.ndarray:
    return np.clip(np.round(255 * rgb), 0, 255).astype(np.uint8)


def write_ply(mesh: RoomMesh, path: str | os.PathLike, *, binary: bool = False) -> None:
    """Write a PLY file (ASCII or binary little-endian) with vertex and face colours."""
    nv, nf = len(mesh.vertices), len(mesh.faces)
    header = (
        f"ply\nformat {'binary_little_endian' if binary else 'ascii'} 1.0\n"
        f"comment erti reconstruction; frame: {FRAME_DESCRIPTION}\n"
        f"element vertex {nv}\nproperty float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\n"
        f"element face {nf}\nproperty list uchar int vertex_indices\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    )
    vc, fc = _u8(mesh.vertex_rgb), _u8(mesh.face_rgb)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(header.encode("ascii"))
        if binary:
            vdt = np.dtype([("p", "<f4", 3), ("c", "u1", 3)])
            v = np.empty(nv, dtype=vdt)
            v["p"], v["c"] = mesh.vertices, vc
            fdt = np.dtype([("n", "u1"), ("i", "<i4", 3), ("c", "u1", 3)])
            f = np.empty(nf, dtype=fdt)
            f["n"], f["i"], f["c"] = 3, mesh.faces, fc
            fh.write(v.tobytes())
            fh.write(f.tobytes())
        else:
            lines = [
                f"{x:.6f} {y:.6f} {z:.6f} {r} {g} {b}"
                for (x, y, z), (r, g, b) in zip(mesh.vertices, vc, strict=True)
            ]
            lines += [
                f"3 {i} {j} {k} {r} {g} {b}"
                for (i, j, k), (r, g, b) in zip(mesh.faces, fc, strict=True)
            ]
            fh.write(("\n".join(lines) + "\n").encode("ascii"))


def write_obj(mesh: RoomMesh, path: str | os.PathLike) -> None:
    """Write a Wavefront OBJ file; colours as the ``v x y z r g b`` vertex extension."""
    lines = ["# erti reconstruction", f"# frame: {FRAME_DESCRIPTION}", "o erti_room"]
    lines += [
        f"v {x:.6f} {y:.6f} {z:.6f} {r:.4f} {g:.4f} {b:.4f}"
        for (x, y, z), (r, g, b) in zip(mesh.vertices, mesh.vertex_rgb, strict=True)
    ]
    lines += [f"f {i + 1} {j + 1} {k + 1}" for i, j, k in mesh.faces]
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="ascii")


def _pad4(data: bytes, fill: bytes) -> bytes:
    return data + fill * (-len(data) % 4)


def write_glb(mesh: RoomMesh, path: str | os.PathLike) -> None:
    """Write a binary glTF 2.0 file: one mesh, one primitive, one double-sided material.

    The vertex positions are in erti's frame (z up); the root node carries the rotation
    of -90 degrees about x that maps it onto glTF's y-up convention, so viewers show the
    floor as the floor.
    """
    positions = np.ascontiguousarray(mesh.vertices, dtype="<f4")
    colors = np.ascontiguousarray(
        np.column_stack([mesh.vertex_rgb, np.ones(len(mesh.vertex_rgb))]), dtype="<f4"
    )
    indices = np.ascontiguousarray(mesh.faces.ravel(), dtype="<u4")
    blobs = [positions.tobytes(), colors.tobytes(), indices.tobytes()]
    offsets, binary = [], b""
    for blob in blobs:
        offsets.append(len(binary))
        binary = _pad4(binary + blob, b"\x00")
    s = math.sqrt(0.5)
    gltf = {
        "asset": {"version": "2.0", "generator": "erti"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": "erti_room", "mesh": 0, "rotation": [-s, 0.0, 0.0, s]}],
        "meshes": [
            {
                "name": "erti_room",
                "primitives": [
                    {"attributes": {"POSITION": 0, "COLOR_0": 1}, "indices": 2, "material": 0}
                ],
            }
        ],
        "materials": [
            {
                "name": "erti_albedo",
                "doubleSided": True,
                "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 1.0},
            }
        ],
        "buffers": [{"byteLength": len(binary)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": offsets[0], "byteLength": len(blobs[0]), "target": 34962},
            {"buffer": 0, "byteOffset": offsets[1], "byteLength": len(blobs[1]), "target": 34962},
            {"buffer": 0, "byteOffset": offsets[2], "byteLength": len(blobs[2]), "target": 34963},
        ],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": len(positions),
                "type": "VEC3",
                "min": positions.min(axis=0).tolist() if len(positions) else [0.0] * 3,
                "max": positions.max(axis=0).tolist() if len(positions) else [0.0] * 3,
            },
            {"bufferView": 1, "componentType": 5126, "count": len(colors), "type": "VEC4"},
            {"bufferView": 2, "componentType": 5125, "count": len(indices), "type": "SCALAR"},
        ],
        "extras": {"frame": FRAME_DESCRIPTION},
    }
    json_chunk = _pad4(json.dumps(gltf, separators=(",", ":")).encode("utf-8"), b" ")
    total = 12 + 8 + len(json_chunk) + 8 + len(binary)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(struct.pack("<4sII", b"glTF", 2, total))
        fh.write(struct.pack("<I4s", len(json_chunk), b"JSON") + json_chunk)
        fh.write(struct.pack("<I4s", len(binary), b"BIN\x00") + binary)


# --- occupancy grid ---------------------------------------------------------------------


@dataclass(frozen=True)
class OccupancyGrid:
    """A plan-view occupancy grid.

    Attributes
    ----------
    occupancy : ndarray of shape (ny, nx), float32
        In [0, 1]; cell ``[iy, ix]`` covers ``x`` in ``origin_x + [ix, ix+1] * cell`` and
        ``y`` in ``origin_y + [iy, iy+1] * cell``.
    origin_xy_m : ndarray of shape (2,)
        (x, y) of the lower-left corner of cell ``[0, 0]`` (m).
    cell_size_m : float
    """

    occupancy: np.ndarray
    origin_xy_m: np.ndarray
    cell_size_m: float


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


def write_occupancy(grid: OccupancyGrid, path: str | os.PathLike) -> None:
    """Write an occupancy grid as ``.npz`` (arrays + frame) or ``.png`` (north up)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez(
                fh,
                occupancy=grid.occupancy,
                origin_xy_m=grid.origin_xy_m,
                cell_size_m=np.float64(grid.cell_size_m),
                frame=np.str_(
                    f"{FRAME_DESCRIPTION}; occupancy[iy, ix] covers x = origin_x + "
                    "(ix..ix+1)*cell_size_m, y = origin_y + (iy..iy+1)*cell_size_m"
                ),
            )
    elif suffix == ".png":
        from matplotlib.image import imsave

        # Row 0 of a PNG is its top: flip so +y points up in the picture.
        with atomic_path(path) as tmp:
            imsave(tmp, grid.occupancy[::-1], cmap="gray_r", vmin=0, vmax=1, format="png")
    else:
        raise ErtiError(f"{path}: unknown occupancy format {suffix!r} (use .npz or .png)")


def export_result(
    result: Reconstruction,
    path: str | os.PathLike,
    *,
    cell_size_m: float = 0.05,
    weighted: bool = False,
    binary_ply: bool = False,
) -> str:
    """Export ``result`` to ``path``, the format chosen by its extension.

    ``.ply``, ``.obj``, ``.glb``: the room mesh; ``.npz``, ``.png``: the occupancy grid.

    Returns
    -------
    str
        A one-line summary of what was written.

    Raises
    ------
    ErtiError
        Unknown extension, bad cell size, or an unwritable destination.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in MESH_FORMATS:
        mesh = room_mesh(result)
        if suffix == ".ply":
            write_ply(mesh, path, binary=binary_ply)
        elif suffix == ".obj":
            write_obj(mesh, path)
        else:
            write_glb(mesh, path)
        return (
            f"{path}: {len(mesh.faces)} triangles ({mesh.num_facet_faces} for "
            f"{len(result.facets)} facets, {len(mesh.faces) - mesh.num_facet_faces} ceiling)"
        )
    if suffix in GRID_FORMATS:
        grid = occupancy_grid(result, cell_size_m=cell_size_m, weighted=weighted)
        write_occupancy(grid, path)
        ny, nx = grid.occupancy.shape
        return (
            f"{path}: {nx} x {ny} cells of {grid.cell_size_m} m, "
            f"{int(np.count_nonzero(grid.occupancy))} occupied"
        )
    known = ", ".join(MESH_FORMATS + GRID_FORMATS)
    raise ErtiError(f"{path}: unknown export format {suffix or '(none)'!r} (use one of {known})")
