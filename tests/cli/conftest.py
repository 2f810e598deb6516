"""Fixtures of the command-line tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from erti.io.hdf5 import write_measurement
from erti.measurement import Measurement, default_spot_angles_rad


@pytest.fixture
def meas_file(tmp_path) -> Path:
    """A small erti HDF5 measurement: 4 spots x 300 bins of 16 ps, 1 s dwell (shorter
    than ``erti live``'s default dwell step of 5 s), Poisson counts of mean 30."""
    rng = np.random.default_rng(1)
    meas = Measurement(
        counts=rng.poisson(30.0, size=(4, 300)),
        bin_width_s=16e-12,
        spot_angles_rad=default_spot_angles_rad(4),
        dwell_s=1.0,
    )
    path = tmp_path / "m.h5"
    write_measurement(meas, path)
    return path
