"""tal's HDF5 capture format: erti writes it, tal reads and rewrites it, erti reads it back.

The round trip through tal itself needs ``y-tal`` (the optional ``[tal]`` extra). y-tal
pins numpy < 2 through nptyping, so it is not in the main test environment: there the
round trip is skipped, and ``make test-tal`` (run by CI) runs this file in an
environment of its own with ``ERTI_REQUIRE_TAL=1``, where a missing tal fails. The
layout checks below need only h5py and compare against tal's field list as
tal/io/capture_data.py defines it.
"""

from __future__ import annotations

import os

import h5py
import numpy as np
import pytest

from erti.cli import main
from erti.errors import ErtiError
from erti.io.tal import DEFAULT_SPOT_ARC_RADIUS_M, is_tal_capture, read_tal, write_tal
from erti.measurement import Measurement, Provenance
from erti.scene import Scene

C = 299_792_458.0
# NLOSCaptureData's fields between _start and _end, copied from tal 0.20's source
TAL_FIELDS = {
    "H", "H_format", "sensor_xyz", "sensor_grid_xyz", "sensor_grid_normals",
    "sensor_grid_format", "laser_xyz", "laser_grid_xyz", "laser_grid_normals",
    "laser_grid_format", "volume_format", "delta_t", "t_start",
    "t_accounts_first_and_last_bounces", "scene_info",
}  # fmt: skip


def _measurement(first_bin_s=1.5e-9, with_extras=True) -> Measurement:
    rng = np.random.default_rng(7)
    counts = rng.poisson(300.0, size=(6, 200))
    counts[2, 5] = 70_000  # beyond uint16, still exact in float32
    angles = np.array([0.0, -0.5, -1.1, -1.7, -2.4, -3.0])
    irf = np.array([0.1, 0.8, 0.1]) if with_extras else None
    truth = (
        Scene.from_dict({"name": "wall", "walls": [{"p0": [-1, 1], "p1": [1, 1], "height_m": 2.0}]})
        if with_extras
        else None
    )
    return Measurement(
        counts=counts,
        bin_width_s=16e-12,
        spot_angles_rad=angles,
        dwell_s=20.0,
        first_bin_s=first_bin_s,
        irf=irf,
        truth=truth,
        provenance=Provenance(source="made.h5", format="erti-hdf5", notes="made in a test"),
    )


def _same(a: Measurement, b: Measurement) -> None:
    np.testing.assert_array_equal(a.counts, b.counts)
    assert a.bin_width_s == b.bin_width_s
    assert a.first_bin_s == b.first_bin_s
    assert a.dwell_s == b.dwell_s
    np.testing.assert_array_equal(a.spot_angles_rad, b.spot_angles_rad)
    if a.irf is None:
        assert b.irf is None
    else:
        np.testing.assert_array_equal(a.irf, b.irf)
    assert (a.truth is None) == (b.truth is None)
    if a.truth is not None:
        assert a.truth.to_dict() == b.truth.to_dict()


def test_layout_is_tals(tmp_path):
    meas = _measurement()
    path = tmp_path / "m.hdf5"
    write_tal(meas, path, spot_arc_radius_m=0.02)
    with h5py.File(path, "r") as f:
        assert set(f) == TAL_FIELDS
        assert f["H"].shape == (200, 6, 1)  # (T, Li, Si)
        np.testing.assert_array_equal(f["H"][:, :, 0].T, meas.counts)
        assert h5py.check_enum_dtype(f["H_format"].dtype)["T_Li_Si"] == 4
        assert f["H_format"][0] == 4
        assert f["delta_t"][()] == pytest.approx(C * 16e-12, rel=1e-15)
        assert f["t_start"][()] == pytest.approx(C * 1.5e-9, rel=1e-15)
        lasers = f["laser_grid_xyz"][()]
        expected = 0.02 * np.stack([np.cos(meas.spot_angles_rad), np.sin(meas.spot_angles_rad)], 1)
        np.testing.assert_allclose(lasers[:, :2], expected, atol=1e-15)
        np.testing.assert_array_equal(lasers[:, 2], 0.0)
        assert isinstance(f["laser_xyz"][()], h5py.Empty)
        assert not f["t_accounts_first_and_last_bounces"][()]
    assert is_tal_capture(path)


@pytest.mark.parametrize("first_bin_s", [1.5e-9, None])
def test_erti_round_trip_is_exact(tmp_path, first_bin_s):
    meas = _measurement(first_bin_s)
    write_tal(meas, tmp_path / "m.hdf5")
    _same(meas, read_tal(tmp_path / "m.hdf5"))


def test_cli_converts_a_2020_file_both_ways(tmp_path, data_dir, capsys):
    from erti.io.read import read_measurement

    src = data_dir / "board_10s.mat"
    assert main(["convert", str(src), "-o", str(tmp_path / "b.hdf5"), "--to", "tal"]) == 0
    assert (
        main(["convert", str(tmp_path / "b.hdf5"), "-o", str(tmp_path / "b.h5"), "--to", "erti"])
        == 0
    )
    original, back = read_measurement(src), read_measurement(tmp_path / "b.h5")
    np.testing.assert_array_equal(original.counts, back.counts)
    np.testing.assert_array_equal(original.spot_angles_rad, back.spot_angles_rad)
    assert (original.bin_width_s, original.dwell_s) == (back.bin_width_s, back.dwell_s)


def _edit(path, key, value):
    with h5py.File(path, "r+") as f:
        del f[key]
        if isinstance(value, tuple):  # an enum
            members, chosen = value
            ds = f.create_dataset(key, (1,), dtype=h5py.enum_dtype(members, basetype="i"))
            ds[0] = members[chosen]
        else:
            f[key] = value


def test_non_erti_geometries_are_refused(tmp_path):
    path = tmp_path / "m.hdf5"
    write_tal(_measurement(), path)
    _edit(path, "t_accounts_first_and_last_bounces", True)
    with pytest.raises(ErtiError, match="first and last bounces"):
        read_tal(path)
    write_tal(_measurement(), path)
    _edit(path, "H_format", ({"T_Sx_Sy": 1, "T_Li_Si": 4}, "T_Sx_Sy"))
    with pytest.raises(ErtiError, match="not an ERTI geometry"):
        read_tal(path)
    write_tal(_measurement(), path)
    _edit(path, "scene_info", "original_format: other\n")  # angles from the laser points
    _edit(path, "laser_grid_xyz", np.random.default_rng(0).normal(size=(6, 3)))
    with pytest.raises(ErtiError, match="arc"):
        read_tal(path)


def test_tal_native_capture_without_erti_info(tmp_path):
    meas = _measurement(with_extras=False)
    path = tmp_path / "m.hdf5"
    write_tal(meas, path, spot_arc_radius_m=0.01)
    _edit(path, "scene_info", "original_format: other\n")
    back = read_tal(path)
    np.testing.assert_allclose(back.spot_angles_rad, meas.spot_angles_rad, atol=1e-12)
    assert back.bin_width_s == pytest.approx(16e-12, rel=1e-15)
    assert back.first_bin_s == pytest.approx(1.5e-9, rel=1e-12)
    assert back.dwell_s == 1.0 and "dwell unknown" in back.provenance.notes


@pytest.mark.parametrize(
    "info",
    [
        "a: &a [x, x, x, x, x, x, x, x, x]\n"
        + "".join(
            f"{c}: &{c} [{', '.join(['*' + p] * 9)}]\n"
            for p, c in zip("abcdefgh", "bcdefghi", strict=True)
        ),
        b"original_format: \xff\xfe\n",  # not UTF-8
        "erti: [unclosed\n",
    ],
    ids=["alias bomb", "not utf-8", "malformed"],
)
def test_unreadable_scene_info_is_ignored_quickly(tmp_path, info):
    """scene_info is a free note: one that is an alias bomb (9^9 values), not UTF-8 or
    not YAML is read as no note (the geometry then comes from the laser points)."""
    meas = _measurement(with_extras=False)
    path = tmp_path / "m.hdf5"
    write_tal(meas, path, spot_arc_radius_m=0.01)
    _edit(path, "scene_info", info)
    back = read_tal(path)
    np.testing.assert_allclose(back.spot_angles_rad, meas.spot_angles_rad, atol=1e-12)
    assert "spot angles from laser_grid_xyz" in back.provenance.notes


def test_round_trip_through_tal(tmp_path):
    if os.environ.get("ERTI_REQUIRE_TAL") == "1":
        import tal.io as tal_io  # make test-tal: tal must be there
    else:
        tal_io = pytest.importorskip("tal.io", reason="needs erti[tal]: run make test-tal")
    from tal.enums import HFormat

    meas = _measurement()
    first = tmp_path / "erti.hdf5"
    write_tal(meas, first)
    capture = tal_io.read_capture(str(first))
    assert capture.H_format == HFormat.T_Li_Si
    assert capture.H.shape == (200, 6, 1)
    np.testing.assert_array_equal(capture.H[:, :, 0].T, meas.counts)
    assert capture.delta_t == pytest.approx(C * 16e-12, rel=1e-15)
    radius = np.hypot(capture.laser_grid_xyz[:, 0], capture.laser_grid_xyz[:, 1])
    np.testing.assert_allclose(radius, DEFAULT_SPOT_ARC_RADIUS_M, rtol=1e-12)
    second = tmp_path / "tal.hdf5"
    tal_io.write_capture(str(second), capture)
    _same(meas, read_tal(second))
    # and tal's own rewrite without erti's scene_info still gives the geometry back
    capture.scene_info = {"original_format": "tal"}
    tal_io.write_capture(str(second), capture)
    back = read_tal(second)
    np.testing.assert_array_equal(back.counts, meas.counts)
    np.testing.assert_allclose(back.spot_angles_rad, meas.spot_angles_rad, atol=1e-12)
    assert back.bin_width_s == pytest.approx(meas.bin_width_s, rel=1e-15)


def _edit_info(path, **changes):
    """Change keys of erti's block in scene_info (``None`` deletes one)."""
    import yaml

    with h5py.File(path, "r+") as f:
        info = yaml.safe_load(f["scene_info"][()].decode())
        for key, value in changes.items():
            if value is None:
                info["erti"].pop(key, None)
            else:
                info["erti"][key] = value
        del f["scene_info"]
        f["scene_info"] = yaml.safe_dump(info)


def _group(path, key):
    with h5py.File(path, "r+") as f:
        del f[key]
        f.create_group(key)


def _huge_h(path, key="H"):
    with h5py.File(path, "r+") as f:  # declares 149 GiB in a file of a few kB
        del f[key]
        f.create_dataset(key, (10**6, 10**4, 1), "f8", chunks=(1000, 10, 1), compression="gzip")


def _corrupt_h(path):
    with h5py.File(path, "r+") as f:
        data = f["H"][()]
        del f["H"]
        ds = f.create_dataset("H", data=data, chunks=(50, 6, 1), compression="gzip")
        chunk = ds.id.get_chunk_info(1)
    raw = bytearray(path.read_bytes())
    raw[chunk.byte_offset + 4 : chunk.byte_offset + chunk.size - 4] = b"U" * (chunk.size - 8)
    path.write_bytes(bytes(raw))


@pytest.mark.parametrize(
    ("damage", "words"),
    [
        (lambda p: _edit_info(p, spot_angles_rad="abc"), "erti.spot_angles_rad must be a list"),
        (lambda p: _edit_info(p, spot_angles_rad=[[1], [2, 3]]), "erti.spot_angles_rad"),
        (lambda p: _edit_info(p, bin_width_s="16 ps"), "erti.bin_width_s must be a number"),
        (lambda p: _edit_info(p, bin_width_s=[1, 2]), "erti.bin_width_s must be a number"),
        (lambda p: _edit_info(p, bin_width_s=10**400), "erti.bin_width_s must be finite"),
        (lambda p: _edit_info(p, dwell_s={"a": 1}), "erti.dwell_s must be a number"),
        (lambda p: _edit_info(p, first_bin_s="x"), "erti.first_bin_s must be a number"),
        (lambda p: _edit_info(p, irf="abc"), "erti.irf must be a list of numbers"),
        (lambda p: _edit_info(p, truth={"walls": 5}), "erti.truth: walls must be a list"),
        (lambda p: _edit_info(p, provenance=[1]), "erti.provenance must be a mapping"),
        (
            lambda p: _edit_info(p, spot_angles_rad=None, edge_xyz="abc"),
            "erti.edge_xyz must be a list",
        ),
        (
            lambda p: _edit_info(p, spot_angles_rad=None, edge_xyz=[0, 0]),
            "erti.edge_xyz must be 3 numbers",
        ),
        (lambda p: _edit(p, "H_format", np.array([4, 4])), "H_format must be a single number"),
        (lambda p: _edit(p, "delta_t", np.array([1.0, 2.0])), "delta_t must be a single number"),
        (
            lambda p: (_edit_info(p, bin_width_s=None), _edit(p, "delta_t", "abc")),
            "delta_t must be a single number",
        ),
        (
            lambda p: _edit(p, "t_accounts_first_and_last_bounces", np.array([0, 1])),
            "t_accounts_first_and_last_bounces must be a single number",
        ),
        (
            lambda p: (_edit_info(p, first_bin_s=None), _edit(p, "t_start", "x")),
            "t_start must be a single number",
        ),
        (lambda p: _group(p, "H"), "'H' must be a dataset, got a group"),
        (
            lambda p: (_edit_info(p, spot_angles_rad=None), _group(p, "laser_grid_xyz")),
            "'laser_grid_xyz' must be a dataset",
        ),
        (
            lambda p: (_edit_info(p, spot_angles_rad=None), _edit(p, "laser_grid_xyz", "abc")),
            "laser_grid_xyz must be numeric",
        ),
        (_huge_h, "more than the memory budget"),
        (_corrupt_h, "truncated or corrupt"),
    ],
)
def test_malformed_captures_are_one_line_and_leave_the_output(tmp_path, capsys, damage, words):
    """A tal capture made by another tool, damaged or with erti's scene_info edited: a
    field of the wrong type is named in one line (exit 2), never a traceback, a
    MemoryError or a silent default; the output file is left as it was."""
    path = tmp_path / "m.hdf5"
    write_tal(_measurement(), path)
    damage(path)
    out = tmp_path / "out.h5"
    out.write_bytes(b"keep me")
    assert main(["convert", str(path), "-o", str(out), "--to", "erti"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("erti: error: ") and err.count("\n") == 1, err
    assert str(path) in err and words in err, err
    assert out.read_bytes() == b"keep me"
