"""Meshes and occupancy grids, loaded back with independent readers (trimesh, numpy)."""

from __future__ import annotations

import json
import math
import struct
from dataclasses import replace

import matplotlib.image
import numpy as np
import pytest
import trimesh

from erti.cli import main
from erti.errors import ErtiError
from erti.export import export_result, occupancy_grid
from erti.io.reference2020 import read_reference_reconstruction


@pytest.fixture(scope="module")
def ref(data_dir):
    return read_reference_reconstruction(data_dir / "reference_out_staircase_30s.mat")


def expected_faces(result) -> int:
    # Two triangles per facet; the ceiling is one triangle per wedge (the origin and the
    # wedge's farthest reach on its two rays).
    return 2 * len(result.facets) + len(result.wedges)


def expected_bounds(result) -> np.ndarray:
    xy = np.array([p for f in result.facets for p in (f.p0, f.p1)] + [(0.0, 0.0)])
    top = max(result.ceiling.height_m, max(f.height_m for f in result.facets))
    return np.array([[xy[:, 0].min(), 0.0, 0.0], [xy[:, 0].max(), xy[:, 1].max(), top]])


@pytest.mark.parametrize("name", ["room.ply", "room_bin.ply", "room.obj"])
def test_mesh_formats_load_back(ref, tmp_path, name):
    path = tmp_path / name
    export_result(ref, path, binary_ply=name.endswith("_bin.ply"))
    mesh = trimesh.load(path, force="mesh", process=False)
    assert len(mesh.faces) == expected_faces(ref) == 158
    assert np.allclose(mesh.bounds, expected_bounds(ref), atol=1e-4)
    # The brightest facet is the top of viridis (yellow), the dimmest its bottom.
    albedo = np.array([f.albedo for f in ref.facets])
    colors = np.asarray(mesh.visual.vertex_colors)[:, :3].astype(int)
    assert np.abs(colors[4 * int(np.argmax(albedo))] - [253, 231, 37]).max() <= 2
    assert np.abs(colors[4 * int(np.argmin(albedo))] - [68, 1, 84]).max() <= 2


def test_ply_face_colours(ref, tmp_path):
    path = tmp_path / "room.ply"
    export_result(ref, path)
    mesh = trimesh.load(path, process=False)
    assert mesh.visual.face_colors.shape == (158, 4)


def test_facet_triangles_face_the_edge(ref, tmp_path):
    path = tmp_path / "room.ply"
    export_result(ref, path)
    mesh = trimesh.load(path, process=False)
    n = 2 * len(ref.facets)
    centres = mesh.triangles_center[:n]
    facing = np.einsum("ij,ij->i", mesh.face_normals[:n], -centres)
    assert np.all(facing > 0)
    assert np.allclose(mesh.face_normals[n:], [0, 0, -1])  # the ceiling faces down


def test_glb_structure_and_frame(ref, tmp_path):
    path = tmp_path / "room.glb"
    export_result(ref, path)
    raw = path.read_bytes()
    magic, version, length = struct.unpack("<4sII", raw[:12])
    assert (magic, version, length) == (b"glTF", 2, len(raw))
    jlen, jtype = struct.unpack("<I4s", raw[12:20])
    doc = json.loads(raw[20 : 20 + jlen])
    assert jtype == b"JSON" and doc["asset"]["version"] == "2.0"
    assert doc["materials"][0]["doubleSided"] is True

    scene = trimesh.load(path)
    (geom,) = scene.geometry.values()
    assert len(geom.faces) == 158
    # The stored vertices are in erti's frame (z up) ...
    assert np.allclose(geom.bounds, expected_bounds(ref), atol=1e-4)
    # ... and the node rotation maps erti's z onto glTF's y (up).
    flat = scene.to_mesh()
    b = expected_bounds(ref)
    assert flat.bounds[1, 1] == pytest.approx(b[1, 2], abs=1e-4)
    assert flat.bounds[0, 2] == pytest.approx(-b[1, 1], abs=1e-4)


def _segment_square_distance(centres, p0, p1):
    """Distance from points (n, 2) to the segment p0-p1."""
    p0, p1 = np.asarray(p0), np.asarray(p1)
    d = p1 - p0
    t = np.clip(((centres - p0) @ d) / (d @ d), 0, 1)
    return np.hypot(*(centres - (p0 + t[:, None] * d)).T)


def test_occupancy_npz_matches_facets(ref, tmp_path):
    path = tmp_path / "map.npz"
    export_result(ref, path, cell_size_m=0.05)
    z = np.load(path)
    occ, origin, cell = z["occupancy"], z["origin_xy_m"], float(z["cell_size_m"])
    assert "y=0" in str(z["frame"]) and cell == 0.05
    ny, nx = occ.shape
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny))
    centres = np.column_stack([ix.ravel(), iy.ravel()]) * cell + origin + cell / 2
    dist = np.min([_segment_square_distance(centres, f.p0, f.p1) for f in ref.facets], axis=0)
    dist = dist.reshape(ny, nx)
    occupied = occ > 0
    # A crossed cell's centre is within half a diagonal of the segment; a cell whose
    # centre is within half a cell of a segment is certainly crossed.
    assert np.all(dist[occupied] <= cell * math.sqrt(2) / 2 + 1e-9)
    assert np.all(occupied[dist < cell / 2 - 1e-9])
    assert np.all(np.isin(occ, [0.0, 1.0]))


def test_occupancy_weighted_and_png(ref, tmp_path):
    facets = tuple(replace(f, existence_probability=0.4) for f in ref.facets)
    grid = occupancy_grid(replace(ref, facets=facets), weighted=True)
    assert set(np.unique(grid.occupancy)) == {0.0, np.float32(0.4)}
    path = tmp_path / "map.png"
    export_result(ref, path)
    img = matplotlib.image.imread(path)
    npz = occupancy_grid(ref).occupancy
    assert img.shape[:2] == npz.shape
    assert np.array_equal(img[::-1, :, 0] < 0.5, npz > 0)  # north up, occupied dark
    with pytest.raises(ErtiError, match="cell size"):
        occupancy_grid(ref, cell_size_m=0.0)


def test_cli_export(ref, tmp_path, capsys):
    result = tmp_path / "result.json"
    ref.save_json(result)
    out = tmp_path / "room.glb"
    assert main(["export", str(result), "-o", str(out)]) == 0
    assert "158 triangles" in capsys.readouterr().out
    before = out.read_bytes()
    bad_json = tmp_path / "bad.json"
    bad_json.write_text("{not json")
    wrong_format = tmp_path / "wrong.json"
    wrong_format.write_text(json.dumps({**ref.to_dict(), "format": "something-else"}))
    cases = [
        [str(tmp_path / "missing.json"), "-o", str(out)],
        [str(bad_json), "-o", str(out)],
        [str(wrong_format), "-o", str(out)],
        [str(result), "-o", str(tmp_path / "room.stl")],
    ]
    for argv in cases:
        assert main(["export", *argv]) == 2
        err = capsys.readouterr().err
        assert err.startswith("erti: error: ") and err.count("\n") == 1, err
        assert out.read_bytes() == before
    assert not (tmp_path / "room.stl").exists()


@pytest.mark.parametrize(
    ("name", "option", "words"),
    [
        ("room.ply", ["--cell-size-m", "0.1"], "--cell-size-m applies only to an occupancy grid"),
        ("room.glb", ["--cell-size-m", "nan"], "--cell-size-m applies only to an occupancy grid"),
        ("room.obj", ["--weighted"], "--weighted applies only to an occupancy grid"),
        ("room.obj", ["--binary"], "--binary applies only to .ply, not .obj"),
        ("grid.npz", ["--binary"], "--binary applies only to .ply, not .npz"),
    ],
)
def test_cli_export_refuses_options_of_the_other_format(ref, tmp_path, capsys, name, option, words):
    """Each was ignored without a word (exit 0: an ASCII .obj for --binary, a mesh for a
    cell size, even a NaN one)."""
    result = tmp_path / "result.json"
    ref.save_json(result)
    out = tmp_path / name
    assert main(["export", str(result), "-o", str(out), *option]) == 2
    err = capsys.readouterr().err
    assert err.startswith("erti: error: ") and err.count("\n") == 1 and words in err, err
    assert not out.exists()


def test_cli_export_grid_options_still_apply(ref, tmp_path, capsys):
    facets = tuple(replace(f, existence_probability=0.4) for f in ref.facets)
    result = tmp_path / "result.json"
    replace(ref, facets=facets).save_json(result)
    out = tmp_path / "grid.npz"
    assert main(["export", str(result), "-o", str(out), "--cell-size-m", "0.1", "--weighted"]) == 0
    with np.load(out) as z:
        assert float(z["cell_size_m"]) == 0.1
        assert z["occupancy"].shape == occupancy_grid(ref, cell_size_m=0.1).occupancy.shape
        assert set(np.unique(z["occupancy"])) == {0.0, np.float32(0.4)}
    assert main(["export", str(result), "-o", str(tmp_path / "room.ply"), "--binary"]) == 0
    assert (tmp_path / "room.ply").read_bytes().startswith(b"ply\nformat binary_little_endian")
