"""Mesh and grid file formats: PLY, OBJ, binary glTF (``.glb``), occupancy ``.npz``/``.png``.

Written here without a mesh library, from plain arrays (:class:`RoomMesh`,
:class:`OccupancyGrid`); building them from a reconstruction is :mod:`erti.mesh`.

* PLY: ASCII or binary little-endian; per-vertex and per-face ``red green blue``.
* OBJ: per-vertex colours as the common ``v x y z r g b`` extension.
* glTF 2.0 binary: a JSON chunk and a BIN chunk, vertex ``COLOR_0``, a double-sided
  material, and a root-node rotation that maps erti's z-up frame onto glTF's y-up
  convention; the vertex data stay in erti's frame.
* Occupancy: ``.npz`` (arrays and the frame in words) or ``.png`` (north up).

Every file is written atomically (:mod:`erti.io.atomic`).
"""

from __future__ import annotations

import json
import math
import os
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from erti.constants import FRAME_DESCRIPTION
from erti.errors import ErtiError
from erti.io.atomic import atomic_path

__all__ = ["OccupancyGrid", "RoomMesh", "write_glb", "write_obj", "write_occupancy", "write_ply"]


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
