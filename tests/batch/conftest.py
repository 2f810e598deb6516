"""Small simulated inputs for the batch tests (9 spots, 1100 bins: about a second a run)."""

from __future__ import annotations

from pathlib import Path

import pytest
from batch_helpers import box_scene

from erti.io.hdf5 import write_measurement
from erti.simulate import Acquisition, simulate


@pytest.fixture(scope="session")
def inputs(tmp_path_factory) -> Path:
    """A folder with box_a.h5, box_b.h5 (two noise draws) and broken.h5 (corrupt HDF5)."""
    folder = tmp_path_factory.mktemp("batch-inputs")
    for name, seed in (("box_a", 1), ("box_b", 2)):
        meas = simulate(box_scene(), Acquisition(num_spots=9, num_bins=1100), rng=seed)
        write_measurement(meas, folder / f"{name}.h5")
    good = (folder / "box_a.h5").read_bytes()
    (folder / "broken.h5").write_bytes(good[: len(good) // 3])  # a truncated copy
    return folder
