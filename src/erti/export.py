"""Export a reconstruction: a 3D mesh of the room, or a 2D occupancy grid of its plan.

The format follows the output's extension: ``.ply``, ``.obj``, ``.glb`` (the room mesh of
:func:`erti.mesh.room_mesh`) or ``.npz``, ``.png`` (the occupancy grid of
:func:`erti.mesh.occupancy_grid`). The geometry lives in :mod:`erti.mesh`, the file
formats in :mod:`erti.io.mesh`; their names are re-exported here for existing code.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from erti.errors import ErtiError
from erti.io.mesh import (
    OccupancyGrid,
    RoomMesh,
    write_glb,
    write_obj,
    write_occupancy,
    write_ply,
)
from erti.mesh import ceiling_outline_xy, facet_quads, occupancy_grid, room_mesh
from erti.reconstruction import Reconstruction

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
