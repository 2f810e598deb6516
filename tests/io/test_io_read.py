"""read_measurement: dispatch on content, and one-line errors for everything else."""

from __future__ import annotations

import numpy as np
import pytest

from erti.errors import ErtiError
from erti.io.hdf5 import write_measurement
from erti.io.read import detect_format, read_measurement
from erti.measurement import Measurement


def _small() -> Measurement:
    return Measurement(
        counts=np.arange(12).reshape(3, 4),
        bin_width_s=32e-12,
        spot_angles_rad=np.array([0.0, -1.0, -2.0]),
        dwell_s=1.0,
    )


def test_dispatch_on_content_not_extension(tmp_path, data_dir):
    h5_named_mat = tmp_path / "really_hdf5.mat"
    write_measurement(_small(), h5_named_mat)
    assert detect_format(h5_named_mat) == "hdf5"
    np.testing.assert_array_equal(read_measurement(h5_named_mat).counts, _small().counts)

    mat_named_h5 = tmp_path / "really_mat.h5"
    mat_named_h5.write_bytes((data_dir / "board_10s.mat").read_bytes())
    assert detect_format(mat_named_h5) == "mat"
    assert read_measurement(mat_named_h5).num_spots == 45


def test_spot_span_passed_to_mat_reader(data_dir):
    meas = read_measurement(data_dir / "board_10s.mat", spot_span_rad=np.pi)
    assert meas.spot_angles_rad[-1] == pytest.approx(-np.pi)


def test_spot_span_refused_for_hdf5(tmp_path):
    write_measurement(_small(), tmp_path / "m.h5")
    with pytest.raises(ErtiError, match="store their spot angles"):
        read_measurement(tmp_path / "m.h5", spot_span_rad=2.0)


def test_missing_file(tmp_path):
    with pytest.raises(ErtiError, match=r"absent\.h5: no such file"):
        read_measurement(tmp_path / "absent.h5")


def test_directory(tmp_path):
    with pytest.raises(ErtiError, match="is a directory"):
        read_measurement(tmp_path)


def test_text_file(tmp_path):
    path = tmp_path / "notes.mat"
    path.write_text("just some text\n")
    with pytest.raises(ErtiError, match=r"notes\.mat: not a \.mat or HDF5 file"):
        read_measurement(path)


def test_empty_file(tmp_path):
    path = tmp_path / "empty.h5"
    path.write_bytes(b"")
    with pytest.raises(ErtiError, match="not a .mat or HDF5 file"):
        read_measurement(path)


def test_matlab_v73(tmp_path):
    path = tmp_path / "v73.mat"
    path.write_bytes(b"MATLAB 7.3 MAT-file, Platform: GLNXA64".ljust(512, b" "))
    with pytest.raises(ErtiError, match="v7.3 files are not supported"):
        read_measurement(path)


def test_reference_reconstruction(data_dir):
    with pytest.raises(ErtiError, match="reconstruction result"):
        read_measurement(data_dir / "reference_out_staircase_30s.mat")
