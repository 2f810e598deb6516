"""The authors' 2020 reconstruction read as an erti Reconstruction."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.io

from erti.errors import ErtiError
from erti.io.reference2020 import read_reference_reconstruction

C = 299_792_458.0


@pytest.fixture(scope="module")
def ref_path(data_dir):
    return data_dir / "reference_out_staircase_30s.mat"


@pytest.fixture(scope="module")
def ref(ref_path):
    return read_reference_reconstruction(ref_path)


def test_counts_and_ceiling(ref, ref_path):
    raw = scipy.io.loadmat(ref_path)["point_cloud"][0, 0]
    rows = sum(np.atleast_2d(p).shape[0] for p in raw["params"].ravel() if p.size)
    assert rows == 57  # the rows stored in point_cloud.params
    assert len(ref.facets) == rows
    # The file's own counter says 59; we keep it, but the stored rows are what we read.
    assert ref.diagnostics["authors_total_points"] == 59
    assert len(ref.wedges) == 44
    assert ref.ceiling.height_m == pytest.approx(3.8949, abs=1e-3)
    assert ref.runtime_s == pytest.approx(259.36, abs=0.01)
    assert ref.model["bin_width_s"] == 64e-12 and ref.model["width_factor"] == 2.0


def test_wedges_span_095_pi_from_pi(ref):
    assert ref.wedges[0].theta_max_rad == pytest.approx(math.pi)
    assert ref.wedges[-1].theta_min_rad == pytest.approx(math.pi / 20)
    widths = [w.theta_max_rad - w.theta_min_rad for w in ref.wedges]
    assert np.allclose(widths, 0.95 * math.pi / 44)


def test_first_row_converted_by_hand(ref):
    # Wedge 0 holds one row [166, 0.311569116, 0.859668933, 0.0972215163].
    f = [f for f in ref.facets if f.wedge == 0]
    assert len(f) == 1
    f = f[0]
    assert f.distance_m == pytest.approx(166 * C * 64e-12 / 2, rel=1e-9)
    assert f.albedo == pytest.approx(math.exp(1.311569116), rel=1e-6)
    assert f.height_m == pytest.approx(math.exp(1.359668933), rel=1e-6)
    assert f.orientation_rad == pytest.approx((math.pi / 3) / (1 + math.exp(0.9027784837)))
    # End points lie on the wedge's bounding rays.
    w = ref.wedges[0]
    assert math.atan2(f.p0[1], f.p0[0]) == pytest.approx(w.theta_min_rad, abs=1e-9)
    assert math.atan2(f.p1[1], f.p1[0]) == pytest.approx(w.theta_max_rad, abs=1e-9)


def test_staircase_near_1_1_m(ref):
    # The three steps (30-90 cm tall) stand about 1.1 m from the edge, mid-scan.
    low = [f for f in ref.facets if f.height_m < 1.0]
    assert len(low) >= 10
    d = np.array([f.distance_m for f in low])
    assert np.all((d > 0.95) & (d < 1.5))
    assert np.median(d) == pytest.approx(1.15, abs=0.1)
    assert all(9 <= f.wedge <= 21 for f in low)
    assert all(f.std["distance_m"] == 0 and f.existence_probability == 1 for f in ref.facets)


def test_input_names_the_measurement(ref, data_dir):
    assert ref.input == str(data_dir / "staircase_30s.mat")


def test_bad_files(tmp_path, data_dir):
    with pytest.raises(ErtiError, match="no such file"):
        read_reference_reconstruction(tmp_path / "missing.mat")
    with pytest.raises(ErtiError, match="point_cloud"):
        read_reference_reconstruction(data_dir / "staircase_30s.mat")
    bad = tmp_path / "bad.mat"
    bad.write_bytes(b"not a mat file at all")
    with pytest.raises(ErtiError):
        read_reference_reconstruction(bad)
