"""``erti convert``: options are taken as given, impossible ones refused in one line."""

from __future__ import annotations

import numpy as np
import pytest

from erti.cli import main


@pytest.mark.parametrize("radius", ["0", "-0.01", "nan", "inf"])
def test_impossible_spot_arc_radius_is_refused(meas_file, tmp_path, capsys, radius):
    """--spot-arc-radius-m 0 was taken as 'not given' (the 1.5 cm default written without
    a word); every radius that is not a positive number of metres is refused."""
    out = tmp_path / "t.hdf5"
    argv = ["convert", str(meas_file), "-o", str(out), "--to", "tal"]
    assert main([*argv, "--spot-arc-radius-m", radius]) == 2
    err = capsys.readouterr().err
    assert err.startswith("erti: error: ") and err.count("\n") == 1
    assert "spot arc radius must be a positive number of metres" in err
    assert not out.exists()


def test_given_spot_arc_radius_is_written(meas_file, tmp_path):
    import h5py

    out = tmp_path / "t.hdf5"
    argv = ["convert", str(meas_file), "-o", str(out), "--to", "tal"]
    assert main([*argv, "--spot-arc-radius-m", "0.02"]) == 0
    with h5py.File(out, "r") as f:
        lasers = f["laser_grid_xyz"][()]
    np.testing.assert_allclose(np.hypot(lasers[:, 0], lasers[:, 1]), 0.02, rtol=1e-12)
