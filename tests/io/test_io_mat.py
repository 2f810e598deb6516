"""The 2020 .mat reader: every real file, and every way a file can be bad."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from erti.errors import ErtiError
from erti.io.mat import read_mat

# (file stem, spots, bins, dwell s) from the data README, not from the reader.
EXPERIMENTAL = [
    (f"{scene}_{dwell}s", spots, 3124, float(dwell))
    for scene, spots in [
        ("empty_room", 45),
        ("big_empty_room", 73),
        ("board", 45),
        ("mannequin", 37),
        ("mannequins", 45),
        ("staircase", 45),
    ]
    for dwell in (10, 20, 30, 60)
]
SYNTHETIC = [
    f"synthetic_{name}" for name in ("empty_room", "cylinder", "farT", "farT_cylinder", "verticalT")
]


@pytest.mark.parametrize(("stem", "spots", "bins", "dwell"), EXPERIMENTAL)
def test_experimental_file_loads(data_dir, stem, spots, bins, dwell):
    meas = read_mat(data_dir / f"{stem}.mat")
    assert meas.counts.shape == (spots, bins)
    assert meas.dwell_s == dwell
    assert meas.bin_width_s == 16e-12
    assert meas.first_bin_s == 0.0
    assert meas.irf is None
    # Default convention: L wedges evenly over 0.95 pi, spot k at -k * 0.95 pi / L.
    expected = -np.arange(spots) * 0.95 * math.pi / (spots - 1)
    np.testing.assert_allclose(meas.spot_angles_rad, expected, rtol=0, atol=1e-12)
    assert meas.provenance.source.endswith(f"{stem}.mat")
    assert "spot angles not stored" in meas.provenance.notes


def test_experimental_counts_are_the_raw_histograms(data_dir):
    raw = scipy.io.loadmat(data_dir / "staircase_30s.mat")["Y"]
    np.testing.assert_array_equal(read_mat(data_dir / "staircase_30s.mat").counts, raw)
    # mannequins: bins x spots on disk, so the reader transposes.
    raw = scipy.io.loadmat(data_dir / "mannequins_30s.mat")["histData"]
    np.testing.assert_array_equal(read_mat(data_dir / "mannequins_30s.mat").counts, raw.T)


def test_spot_span_override(data_dir):
    meas = read_mat(data_dir / "board_10s.mat", spot_span_rad=math.pi / 2)
    assert meas.spot_angles_rad[-1] == pytest.approx(-math.pi / 2)
    assert meas.wedge_edges_rad[0, 1] == pytest.approx(math.pi)


@pytest.mark.parametrize("stem", SYNTHETIC)
def test_synthetic_file_loads(data_dir, stem):
    path = data_dir / f"{stem}.mat"
    meas = read_mat(path)
    assert meas.counts.shape == (49, 2000)
    raw = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    np.testing.assert_array_equal(meas.counts, raw["histData"].T)
    pos = raw["params"].laser_pos
    np.testing.assert_allclose(meas.spot_angles_rad, np.arctan2(pos[:, 1], pos[:, 0]))
    # README: polar angles from about -5.7 deg to -174.3 deg.
    assert math.degrees(meas.spot_angles_rad[0]) == pytest.approx(-5.73, abs=0.01)
    assert math.degrees(meas.spot_angles_rad[-1]) == pytest.approx(-174.27, abs=0.01)
    assert meas.dwell_s == 1.0
    assert "dwell" in meas.provenance.notes
    assert meas.first_bin_s == 0.0
    # IRF: odd, centred, sum 1, Gaussian sigma 0.7 ns / 5 = 140 ps -> variance check.
    irf = meas.irf
    assert irf is not None and irf.size % 2 == 1
    assert irf.sum() == pytest.approx(1.0)
    t = (np.arange(irf.size) - irf.size // 2) * meas.bin_width_s
    assert np.sum(t * irf) == pytest.approx(0.0, abs=1e-15)
    sigma = math.sqrt(np.sum(t**2 * irf) - (meas.bin_width_s**2) / 12)
    assert sigma == pytest.approx(140e-12, rel=0.01)


def test_synthetic_spot_order_matches_visibility(data_dir):
    """Spot 0 (-5.7 deg) sees a sliver of the hidden scene, the last spot nearly all of it."""
    totals = read_mat(data_dir / "synthetic_cylinder.mat").counts.sum(axis=1)
    assert np.all(np.diff(totals) > 0)


def test_reference_reconstruction_is_refused(data_dir):
    with pytest.raises(
        ErtiError, match=r"reconstruction result \(point_cloud\), not a measurement"
    ):
        read_mat(data_dir / "reference_out_staircase_30s.mat")


# --- bad files ------------------------------------------------------------------------
def _good(**over) -> dict:
    d = {
        "Y": np.arange(3 * 80, dtype=np.uint16).reshape(3, 80),
        "binRes": 16e-12,
        "dwellSeconds": 10,
    }
    d.update(over)
    return {k: v for k, v in d.items() if v is not None}


def _write(tmp_path: Path, d: dict, name: str = "m.mat") -> Path:
    path = tmp_path / name
    scipy.io.savemat(path, d)
    return path


def test_small_good_file(tmp_path):
    meas = read_mat(_write(tmp_path, _good()))
    assert meas.counts.shape == (3, 80)
    assert meas.counts[2, 4] == 2 * 80 + 4


def test_missing_file(tmp_path):
    with pytest.raises(ErtiError, match="nope.mat"):
        read_mat(tmp_path / "nope.mat")


def test_truncated_file(tmp_path, data_dir):
    data = (data_dir / "staircase_10s.mat").read_bytes()
    for cut in (200, len(data) // 2, len(data) - 10):
        path = tmp_path / f"cut{cut}.mat"
        path.write_bytes(data[:cut])
        with pytest.raises(ErtiError, match=rf"cut{cut}\.mat: cannot read MATLAB file") as exc:
            read_mat(path)
        assert "\n" not in str(exc.value)


def test_missing_counts_variable(tmp_path):
    with pytest.raises(ErtiError, match=r"m\.mat: missing variable 'Y' or 'histData'"):
        read_mat(_write(tmp_path, _good(Y=None, other=np.ones(3))))


@pytest.mark.parametrize("key", ["binRes", "dwellSeconds"])
def test_missing_scalar(tmp_path, key):
    with pytest.raises(ErtiError, match=rf"m\.mat: missing variable '{key}'"):
        read_mat(_write(tmp_path, _good(**{key: None})))


def test_wrongly_shaped_counts(tmp_path):
    with pytest.raises(ErtiError, match=r"m\.mat: variable 'Y' must be a 2-D numeric array"):
        read_mat(_write(tmp_path, _good(Y=np.ones((2, 3, 4)))))


def test_wrongly_shaped_bin_width(tmp_path):
    with pytest.raises(ErtiError, match=r"m\.mat: variable 'binRes' must be a single number"):
        read_mat(_write(tmp_path, _good(binRes=np.array([16e-12, 16e-12]))))


def test_text_counts(tmp_path):
    with pytest.raises(ErtiError, match=r"variable 'Y' must be a 2-D numeric array"):
        read_mat(_write(tmp_path, _good(Y="hello")))


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (np.nan, "NaN"),
        (-3.0, "non-negative"),
        (2.5, "whole numbers"),
    ],
)
def test_bad_count_values(tmp_path, value, message):
    y = np.ones((3, 80))
    y[1, 2] = value
    with pytest.raises(ErtiError, match=rf"m\.mat: .*{message}"):
        read_mat(_write(tmp_path, _good(Y=y)))


def test_negative_integer_counts(tmp_path):
    y = np.ones((3, 80), dtype=np.int16)
    y[0, 0] = -1
    with pytest.raises(ErtiError, match=r"m\.mat: counts must be non-negative"):
        read_mat(_write(tmp_path, _good(Y=y)))


def test_one_spot(tmp_path):
    with pytest.raises(ErtiError, match=r"m\.mat: need at least 2 spots, got 1"):
        read_mat(_write(tmp_path, _good(Y=np.ones((1, 5), dtype=np.uint16))))


@pytest.mark.parametrize("width", [0.0, -16e-12])
def test_bad_bin_width(tmp_path, width):
    with pytest.raises(ErtiError, match=r"m\.mat: binRes \(bin width\) must be a positive"):
        read_mat(_write(tmp_path, _good(binRes=width)))


def test_bad_dwell(tmp_path):
    with pytest.raises(ErtiError, match=r"m\.mat: dwellSeconds \(dwell\) must be a positive"):
        read_mat(_write(tmp_path, _good(dwellSeconds=0)))


def test_bad_span(tmp_path):
    with pytest.raises(ErtiError, match=r"m\.mat: spot span must lie in \["):
        read_mat(_write(tmp_path, _good()), spot_span_rad=4.0)


def _synthetic(num_spots=4, laser_pos=None) -> dict:
    angles = np.linspace(-0.1, -3.0, num_spots)
    pos = np.stack([np.cos(angles), np.sin(angles), np.zeros(num_spots)], 1) * 0.01
    return {
        "histData": np.ones((80, num_spots), dtype=np.uint16),
        "binRes": 16e-12,
        "params": {
            "laser_pos": pos if laser_pos is None else laser_pos,
            "laser_pulse_width": 7e-10,
        },
    }


def test_synthetic_like_small_file(tmp_path):
    meas = read_mat(_write(tmp_path, _synthetic()))
    assert meas.counts.shape == (4, 80)
    np.testing.assert_allclose(meas.spot_angles_rad, np.linspace(-0.1, -3.0, 4))


def test_synthetic_laser_pos_wrong_shape(tmp_path):
    with pytest.raises(ErtiError, match=r"params\.laser_pos must be a \(4, 3\) array"):
        read_mat(_write(tmp_path, _synthetic(laser_pos=np.zeros((3, 3)))))


def test_synthetic_laser_pos_not_decreasing(tmp_path):
    d = _synthetic()
    d["params"]["laser_pos"] = d["params"]["laser_pos"][::-1].copy()
    with pytest.raises(ErtiError, match="strictly decreasing"):
        read_mat(_write(tmp_path, d))


def test_synthetic_refuses_span(tmp_path):
    with pytest.raises(ErtiError, match="stores its spot positions"):
        read_mat(_write(tmp_path, _synthetic()), spot_span_rad=2.0)


def test_struct_field_that_inflates_beyond_the_budget_is_refused(tmp_path, monkeypatch):
    # the headers give a struct's shape (1 x 1), not its fields' sizes: a 64 MiB field of
    # zeros compresses to ~64 kB; with a 16 MiB budget the file is refused before loading
    from erti.io.read import read_measurement

    path = tmp_path / "bomb.mat"
    y = np.full((5, 400), 7, dtype=np.uint16)
    params = {"laser_pos": np.zeros((2**23, 1))}  # 64 MiB of float64
    scipy.io.savemat(path, {"Y": y, "binRes": 1.6e-11, "params": params}, do_compression=True)
    assert path.stat().st_size < 2**20
    monkeypatch.setenv("ERTI_MEMORY_BUDGET_GIB", str(16 / 1024))
    with pytest.raises(ErtiError, match="decompressed.*memory budget"):
        read_measurement(path)
    # the same file is read (and then judged on its contents) with the default budget
    monkeypatch.delenv("ERTI_MEMORY_BUDGET_GIB")
    with pytest.raises(ErtiError) as exc:
        read_measurement(path)
    assert "memory budget" not in str(exc.value)
