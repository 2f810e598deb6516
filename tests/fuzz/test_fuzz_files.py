"""Property-based fuzzing of every input file erti reads, through the real commands.

Each strategy draws a *defect* (and its details) to apply to a valid file — a ``.mat``
measurement, an erti HDF5 measurement, a scene, a config or a result JSON — so that
every generated file is invalid for a stated reason; the command must refuse it as
:func:`harness.check_refused` says (exit 2, one line, no traceback, no hang, nothing
written or changed). A pre-existing output file sits in the folder of every case.
"""

from __future__ import annotations

import contextlib
import json
import math
import struct
import tempfile
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.io
from harness import check_refused
from hypothesis import given
from hypothesis import strategies as st
from profiles import fast, slow

from erti.io.hdf5 import write_measurement
from erti.measurement import Measurement, default_spot_angles_rad

NUM_SPOTS, NUM_BINS = 5, 300

# --- shared valid inputs -------------------------------------------------------------


def _measurement() -> Measurement:
    rng = np.random.default_rng(0)
    return Measurement(
        counts=rng.poisson(40.0, size=(NUM_SPOTS, NUM_BINS)),
        bin_width_s=16e-12,
        spot_angles_rad=default_spot_angles_rad(NUM_SPOTS),
        dwell_s=10.0,
        first_bin_s=0.0,
        irf=np.array([0.25, 0.5, 0.25]),
    )


@contextlib.contextmanager
def case_folder():
    """A fresh folder with a pre-existing output file that must survive the case;
    removed afterwards."""
    with tempfile.TemporaryDirectory(prefix="erti-fuzz-") as tmp:
        folder = Path(tmp)
        (folder / "out.json").write_bytes(b'{"precious": true}\n')
        yield folder


def _valid_result() -> dict:
    std = {"distance_m": 0.01, "height_m": 0.02, "albedo": 0.1, "orientation_rad": 0.05}
    return {
        "format": "erti-reconstruction",
        "version": 1,
        "input": "m.h5",
        "input_sha256": "",
        "frame": "erti",
        "wedges": [
            {"index": 0, "theta_min_rad": 3.0, "theta_max_rad": 3.1},
            {"index": 1, "theta_min_rad": 2.9, "theta_max_rad": 3.0},
        ],
        "ceiling": {"height_m": 2.5, "albedo": 1.0, "height_std_m": 0.01, "albedo_std": 0.1},
        "facets": [
            {
                "wedge": 0,
                "distance_m": 1.5,
                "height_m": 2.0,
                "albedo": 0.9,
                "orientation_rad": 0.1,
                "p0": [-1.48, 0.21],
                "p1": [-1.5, 0.06],
                "existence_probability": 0.97,
                "std": dict(std),
                "map": dict(std),
            }
        ],
        "runtime_s": 1.0,
        "settings": {"chains": 2},
        "model": {"gain": 1e5, "bin_width_s": 6.4e-11, "time_rebin": 4},
        "diagnostics": {"rhat": {"num_facets": 1.01}},
    }


@pytest.fixture(scope="module")
def measurement_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("valid") / "m.h5"
    write_measurement(_measurement(), path)
    return path


# --- .mat files ----------------------------------------------------------------------
_BAD_BIN_RES = [0.0, -16e-12, 1.0, 1e-30, math.nan, math.inf, 1e-7, 1e-14]
_BAD_DWELL = [0.0, -5.0, math.nan, math.inf, 1e30]


def _y(rng, shape=(NUM_SPOTS, NUM_BINS), dtype=np.uint16):
    return rng.integers(0, 50, size=shape).astype(dtype)


@st.composite
def mat_cases(draw):
    """(defect, variables or raw bytes, extra argv)."""
    defect = draw(
        st.sampled_from(
            [
                "bin_res", "dwell", "square", "logical", "nan", "negative", "fractional",
                "overflow", "both", "no_counts", "ndim", "one_spot", "declared_huge",
                "truncated", "reference", "garbage", "v73", "span", "missing_scalar",
                "text_counts", "empty",
            ]
        )
    )  # fmt: skip
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    d = {"Y": _y(rng), "binRes": 16e-12, "dwellSeconds": 10.0}
    argv: list[str] = []
    if defect == "bin_res":
        d["binRes"] = draw(st.sampled_from(_BAD_BIN_RES))
    elif defect == "dwell":
        d["dwellSeconds"] = draw(st.sampled_from(_BAD_DWELL))
    elif defect == "square":  # neither axis has >= 4x the other: ambiguous
        n = draw(st.integers(2, 60))
        m = draw(st.integers(max(2, n // 3), 3 * n))
        d["Y"] = _y(rng, (n, m))
    elif defect == "logical":
        d["Y"] = rng.integers(0, 2, size=(NUM_SPOTS, NUM_BINS)).astype(bool)
    elif defect in ("nan", "negative", "fractional", "overflow"):
        y = d["Y"].astype(np.float64 if defect != "overflow" else np.int64)
        i, j = draw(st.integers(0, NUM_SPOTS - 1)), draw(st.integers(0, NUM_BINS - 1))
        y[i, j] = {"nan": math.nan, "negative": -3, "fractional": 2.5}.get(defect, 2**62)
        if defect == "overflow":
            y[:] = 2**62 - draw(st.integers(0, 1000))
        d["Y"] = y
    elif defect == "both":
        d["histData"] = d["Y"].T.copy()
    elif defect == "no_counts":
        d.pop("Y")
        d["other"] = np.ones(3)
    elif defect == "ndim":
        d["Y"] = rng.integers(0, 5, size=draw(st.sampled_from([(NUM_BINS,), (2, 3, 100)])))
    elif defect == "one_spot":
        d["Y"] = _y(rng, (1, NUM_BINS))
    elif defect == "missing_scalar":
        d.pop(draw(st.sampled_from(["binRes", "dwellSeconds"])))
    elif defect == "text_counts":
        d["Y"] = draw(st.text(min_size=1, max_size=20))
    elif defect == "empty":
        d["Y"] = np.zeros((0, 0), dtype=np.uint16)
    elif defect == "reference":
        d = {"point_cloud": {"params": np.zeros((1, 4))}}
    elif defect == "span":
        argv = ["--spot-span-rad", draw(st.sampled_from(["1e-6", "0", "-1", "4", "nan", "inf"]))]
    raw = None
    if defect in ("declared_huge", "truncated", "garbage", "v73"):
        buf = _mat_bytes(d)
        if defect == "declared_huge":  # patch the first variable's dimensions
            dims = (draw(st.integers(10**5, 2**31 - 1)), draw(st.integers(10**4, 2**31 - 1)))
            buf[160:168] = struct.pack("<ii", *dims)
        elif defect == "truncated":
            buf = buf[: draw(st.integers(0, len(buf) - 1))]
        elif defect == "garbage":
            buf = bytearray(b"MATLAB 5.0 MAT-file".ljust(128)) + draw(st.binary(max_size=300))
        else:
            buf = bytearray(b"MATLAB 7.3 MAT-file".ljust(128)) + draw(st.binary(max_size=50))
        raw = bytes(buf)
    return defect, d, raw, argv


def _mat_bytes(d: dict) -> bytearray:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "x.mat"
        scipy.io.savemat(path, d)
        return bytearray(path.read_bytes())


def _check_mat(case) -> None:
    defect, d, raw, argv = case
    with case_folder() as folder:
        path = folder / "m.mat"
        if raw is not None:
            path.write_bytes(raw)
        else:
            scipy.io.savemat(path, d)
        out = str(folder / "out.json")
        for cmd in (["info", str(path)], ["reconstruct", str(path), "-o", out]):
            check_refused([*cmd, *argv], folder, "mat")


@fast(60)
@given(mat_cases())
def test_mat_files_fast(case):
    _check_mat(case)


@slow(200, 101)
@given(mat_cases())
def test_mat_files_slow(case):
    _check_mat(case)


# --- HDF5 files ----------------------------------------------------------------------
@st.composite
def hdf5_cases(draw):
    """(defect, mutation details)."""
    defect = draw(
        st.sampled_from(
            [
                "format_version", "format", "first_bin_known", "delete", "counts",
                "scalar_attr", "angles", "irf", "external_link", "soft_link",
                "declared_huge", "truth", "provenance", "truncated",
            ]
        )
    )  # fmt: skip
    detail = None
    if defect == "format_version":
        detail = draw(st.sampled_from([1.7, 2, 0, "1", True, np.array([1, 1]), -1, 1.0000001]))
    elif defect == "format":
        detail = draw(st.sampled_from(["erti-samples", "", "x" * 200, 7]))
    elif defect == "first_bin_known":
        detail = draw(st.sampled_from(["false", "true", 1, 0, np.array([True, False]), 2.5]))
    elif defect == "delete":
        detail = draw(st.sampled_from(["counts", "spot_angles_rad", "provenance"]))
    elif defect == "counts":
        detail = draw(
            st.sampled_from(["negative", "nan", "ndim", "fraction", "huge", "one", "text"])
        )
    elif defect == "scalar_attr":
        key = draw(st.sampled_from(["bin_width_s", "dwell_s", "first_bin_s"]))
        bad = {
            "bin_width_s": [1.0, 1e-30, math.nan, -1.0, math.inf, 1e-7, "x"],
            "dwell_s": [1e30, 1e-30, math.nan, -1.0, math.inf, 0.0, "x"],
            "first_bin_s": [1.0, -1.0, math.nan, math.inf, 1e10, "x"],
        }[key]
        detail = (key, draw(st.sampled_from(bad)))
    elif defect == "angles":
        detail = draw(st.sampled_from(["increasing", "positive", "short", "nan"]))
    elif defect == "irf":
        detail = draw(st.sampled_from(["even", "negative", "long", "zero"]))
    elif defect == "truth":
        detail = draw(
            st.sampled_from(
                ["{not json", "[" * 5000, json.dumps({"walls": 5}), _bad_wall_json(), "7"]
            )
        )
    elif defect == "provenance":
        detail = draw(st.sampled_from(["array", "number"]))
    elif defect == "declared_huge":
        detail = (draw(st.integers(10**5, 10**7)), draw(st.integers(10**5, 10**7)))
    elif defect == "truncated":
        detail = draw(st.floats(0.0, 0.98))
    return defect, detail


def _bad_wall_json() -> str:
    wall = {"p0": [0.0, 1.0], "p1": [1.0, 1.0], "height_m": 1e300, "albedo": 1.0}
    return json.dumps({"walls": [wall]})


def _mutate_hdf5(path: Path, defect: str, detail) -> None:
    if defect == "truncated":
        data = path.read_bytes()
        path.write_bytes(data[: int(detail * len(data))])
        return
    with h5py.File(path, "a") as f:
        if defect == "format_version":
            f.attrs["format_version"] = detail
        elif defect == "format":
            f.attrs["format"] = detail
        elif defect == "first_bin_known":
            f.attrs["first_bin_known"] = detail
        elif defect == "delete":
            del f[detail]
        elif defect == "counts":
            counts = f["counts"][()].astype(np.float64)
            del f["counts"]
            if detail == "negative":
                counts[1, 2] = -1
            elif detail == "nan":
                counts[0, 0] = np.nan
            elif detail == "ndim":
                counts = counts.reshape(1, *counts.shape)
            elif detail == "fraction":
                counts[2, 2] = 0.5
            elif detail == "huge":
                counts = np.full(counts.shape, 2**62, dtype=np.int64)
            elif detail == "one":
                counts = counts[:1]
            if detail == "text":
                f.create_dataset("counts", data=np.array([b"a", b"b"]))
            else:
                f.create_dataset("counts", data=counts)
        elif defect == "scalar_attr":
            key, value = detail
            f.attrs[key] = value
            if key == "first_bin_s":
                f.attrs["first_bin_known"] = True
        elif defect == "angles":
            a = f["spot_angles_rad"][()]
            del f["spot_angles_rad"]
            a = {"increasing": a[::-1], "positive": -a + 0.1, "short": a[:-1]}.get(detail, a)
            if detail == "nan":
                a = a.copy()
                a[1] = np.nan
            f.create_dataset("spot_angles_rad", data=a)
        elif defect == "irf":
            del f["irf"]
            irf = {
                "even": np.ones(4),
                "negative": np.array([0.5, -1.0, 0.5]),
                "long": np.ones(5001),
                "zero": np.zeros(3),
            }[detail]
            f.create_dataset("irf", data=irf)
        elif defect in ("external_link", "soft_link"):
            other = path.parent / "other.h5"
            with h5py.File(other, "w") as g:
                g.create_dataset("counts", data=f["counts"][()])
            del f["counts"]
            if defect == "external_link":
                f["counts"] = h5py.ExternalLink(str(other), "/counts")
            else:
                f.create_dataset("real_counts", data=np.ones((NUM_SPOTS, NUM_BINS)))
                f["counts"] = h5py.SoftLink("/real_counts")
        elif defect == "declared_huge":
            del f["counts"]
            f.create_dataset("counts", shape=detail, dtype=np.uint16, chunks=(1, 1000))
        elif defect == "truth":
            g = f.create_group("truth")
            g.attrs["scene_json"] = detail
        elif defect == "provenance":
            value = np.arange(10.0) if detail == "array" else 3.5
            f["provenance"].attrs["notes"] = value


def _check_hdf5(case, measurement_file: Path) -> None:
    defect, detail = case
    with case_folder() as folder:
        path = folder / "m.h5"
        path.write_bytes(measurement_file.read_bytes())
        _mutate_hdf5(path, defect, detail)
        check_refused(["info", str(path)], folder, "hdf5")
        check_refused(["reconstruct", str(path), "-o", str(folder / "out.json")], folder, "hdf5")


@fast(60)
@given(hdf5_cases())
def test_hdf5_files_fast(measurement_file, case):
    _check_hdf5(case, measurement_file)


@slow(200, 202)
@given(hdf5_cases())
def test_hdf5_files_slow(measurement_file, case):
    _check_hdf5(case, measurement_file)
