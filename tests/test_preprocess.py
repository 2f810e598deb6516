"""Preprocessing: rebinning conserves counts, differencing matches hand computation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from erti.errors import ErtiError
from erti.measurement import Measurement
from erti.preprocess import (
    crop_time,
    detect_corrupted_first_wedge,
    difference,
    drop_first_wedge,
    rebin_irf,
    rebin_spots,
    rebin_time,
    select_wedges,
    wedge_snr,
)


def _meas(counts, *, angles=None, irf=None, first_bin_s=0.0, bin_width_s=16e-12):
    counts = np.asarray(counts)
    if angles is None:
        angles = -np.linspace(0.0, 0.95 * math.pi, counts.shape[0])
    return Measurement(
        counts=counts,
        bin_width_s=bin_width_s,
        spot_angles_rad=angles,
        dwell_s=2.0,
        first_bin_s=first_bin_s,
        irf=irf,
    )


# --- rebinning -------------------------------------------------------------------------
def test_rebin_time_sums_groups_and_drops_tail():
    counts = np.arange(2 * 7).reshape(2, 7)  # [[0..6], [7..13]]
    out = rebin_time(_meas(counts, first_bin_s=1e-9), 3)
    np.testing.assert_array_equal(out.counts, [[0 + 1 + 2, 3 + 4 + 5], [7 + 8 + 9, 10 + 11 + 12]])
    assert out.bin_width_s == pytest.approx(48e-12)
    assert out.first_bin_s == 1e-9


def test_rebin_time_conserves_counts_on_real_data(data_dir):
    from erti.io.mat import read_mat

    meas = read_mat(data_dir / "synthetic_farT.mat")  # 2000 bins: divisible by 4
    out = rebin_time(meas, 4)
    assert out.counts.sum() == meas.counts.sum()
    np.testing.assert_array_equal(out.counts.sum(axis=1), meas.counts.sum(axis=1))
    assert out.irf.size % 2 == 1 and out.irf.sum() == pytest.approx(1.0)
    # Rebinning the IRF keeps its variance (plus the bin-width term: Sheppard).
    t_old = (np.arange(meas.irf.size) - meas.irf.size // 2) * meas.bin_width_s
    t_new = (np.arange(out.irf.size) - out.irf.size // 2) * out.bin_width_s
    var_old = np.sum(t_old**2 * meas.irf) - meas.bin_width_s**2 / 12
    var_new = np.sum(t_new**2 * out.irf) - out.bin_width_s**2 / 12
    assert var_new == pytest.approx(var_old, rel=0.02)
    assert np.sum(t_new * out.irf) == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize(
    ("irf", "factor", "expected"),
    [
        ([0.25, 0.5, 0.25], 3, [1.0]),
        ([0.0, 1.0, 0.0], 2, [0.0, 1.0, 0.0]),
        # 5 samples, factor 2: new bins [-3,-1], [-1,1], [1,3] old bins from centre;
        # half of each +-1 sample falls in the centre bin.
        ([0.1, 0.2, 0.4, 0.2, 0.1], 2, [0.1 + 0.1, 0.1 + 0.4 + 0.1, 0.1 + 0.1]),
    ],
)
def test_rebin_irf_by_hand(irf, factor, expected):
    np.testing.assert_allclose(rebin_irf(np.array(irf), factor), expected, atol=1e-15)


def test_rebin_spots_sums_and_averages_angles():
    counts = np.arange(5 * 3).reshape(5, 3)
    angles = np.array([0.0, -0.5, -1.0, -2.0, -3.0])
    out = rebin_spots(_meas(counts, angles=angles), 2)
    np.testing.assert_array_equal(out.counts, [counts[0] + counts[1], counts[2] + counts[3]])
    np.testing.assert_allclose(out.spot_angles_rad, [-0.25, -1.5])
    assert out.counts.sum() == counts[:4].sum()


def test_rebin_spots_conserves_counts_on_real_data(data_dir):
    from erti.io.mat import read_mat

    meas = read_mat(data_dir / "staircase_10s.mat")  # 45 spots -> 22 (last dropped)
    out = rebin_spots(meas, 2)
    assert out.num_spots == 22
    assert out.counts.sum() == meas.counts[:44].sum()


@pytest.mark.parametrize("factor", [0, -2, 1.5, True])
def test_bad_factors(factor):
    meas = _meas(np.ones((3, 4), dtype=int))
    with pytest.raises(ErtiError, match="positive integer"):
        rebin_time(meas, factor)
    with pytest.raises(ErtiError, match="positive integer"):
        rebin_spots(meas, factor)


def test_rebin_too_far():
    meas = _meas(np.ones((3, 4), dtype=int))
    with pytest.raises(ErtiError, match="fewer than 2 spots"):
        rebin_spots(meas, 2)
    with pytest.raises(ErtiError, match="cannot rebin 4 bins by 5"):
        rebin_time(meas, 5)


# --- cropping --------------------------------------------------------------------------
def test_crop_time_keeps_whole_bins():
    counts = np.arange(2 * 10).reshape(2, 10)
    meas = _meas(counts, first_bin_s=1e-9, bin_width_s=1e-10)
    # Bins cover [1.0 + 0.1 i, 1.1 + 0.1 i] ns; window [1.25, 1.6] ns keeps bins 3, 4, 5.
    out = crop_time(meas, 1.25e-9, 1.6e-9)
    np.testing.assert_array_equal(out.counts, counts[:, 3:6])
    assert out.first_bin_s == pytest.approx(1.3e-9)
    # Exact edges are inclusive.
    np.testing.assert_array_equal(crop_time(meas, 1.0e-9, 1.2e-9).counts, counts[:, 0:2])


def test_crop_time_errors():
    meas = _meas(np.ones((2, 10), dtype=int), first_bin_s=0.0, bin_width_s=1e-10)
    with pytest.raises(ErtiError, match="no whole bin"):
        crop_time(meas, 0.05e-9, 0.15e-9)
    with pytest.raises(ErtiError, match="start < stop"):
        crop_time(meas, 1e-9, 0.5e-9)
    with pytest.raises(ErtiError, match="unknown"):
        crop_time(meas.replace(first_bin_s=None), 0.0, 1e-9)


# --- differencing ----------------------------------------------------------------------
def test_difference_by_hand():
    counts = np.array([[5, 0, 2, 9], [7, 0, 1, 9], [10, 3, 1, 20]])
    angles = np.array([0.0, -1.0, -2.5])
    sig = difference(_meas(counts, angles=angles, first_bin_s=None))
    np.testing.assert_array_equal(sig.y, [[2, 0, -1, 0], [3, 3, 0, 11]])
    np.testing.assert_array_equal(sig.variance, [[12, 1, 3, 18], [17, 3, 2, 29]])
    np.testing.assert_array_equal(sig.lower, counts[:2])
    np.testing.assert_array_equal(sig.upper, counts[1:])
    assert sig.y.dtype == np.float64 and sig.lower.dtype == np.int64
    np.testing.assert_allclose(
        sig.wedge_edges_rad, [[math.pi - 1.0, math.pi], [math.pi - 2.5, math.pi - 1.0]]
    )
    np.testing.assert_array_equal(sig.wedge_index, [0, 1])
    assert (sig.num_wedges, sig.num_bins) == (2, 4)
    assert sig.first_bin_s == 0.0
    np.testing.assert_allclose(sig.bin_edges_s(), 16e-12 * np.arange(5))
    c = 299_792_458.0
    np.testing.assert_allclose(sig.bin_centers_range_m(), c * 16e-12 * (np.arange(4) + 0.5) / 2)
    # SNR = sum y / sqrt(sum var): wedge 0: 1 / sqrt(34), wedge 1: 17 / sqrt(51).
    np.testing.assert_allclose(wedge_snr(sig), [1 / math.sqrt(34), 17 / math.sqrt(51)])


def test_select_and_drop_keep_original_indices():
    counts = np.arange(5 * 3).reshape(5, 3) ** 2
    sig = difference(_meas(counts))
    dropped = drop_first_wedge(sig)
    np.testing.assert_array_equal(dropped.wedge_index, [1, 2, 3])
    np.testing.assert_array_equal(dropped.y, sig.y[1:])
    picked = select_wedges(sig, np.array([True, False, True, False]))
    np.testing.assert_array_equal(picked.wedge_index, [0, 2])
    np.testing.assert_array_equal(picked.upper, counts[[1, 3]])
    with pytest.raises(ErtiError, match="empty"):
        select_wedges(sig, slice(0, 0))
    with pytest.raises(ErtiError, match="only one"):
        drop_first_wedge(select_wedges(sig, [2]))


# --- corrupted first wedge -------------------------------------------------------------
def _room(first_boost: float, rng) -> Measurement:
    """Spots that each uncover the same wedge signal, plus background."""
    num_spots, num_bins = 12, 200
    t = np.arange(num_bins)
    wedge = 40.0 * np.exp(-0.5 * ((t - 80) / 10.0) ** 2)  # ~1000 counts per wedge
    lam = np.empty((num_spots, num_bins))
    lam[0] = 500.0
    for k in range(1, num_spots):
        lam[k] = lam[k - 1] + wedge * (first_boost if k == 1 else 1.0)
    return _meas(rng.poisson(lam))


def test_detector_flags_corrupted_first_wedge():
    rng = np.random.default_rng(1)
    assert detect_corrupted_first_wedge(difference(_room(4.0, rng)))


def test_detector_passes_clean_measurement():
    rng = np.random.default_rng(2)
    assert not detect_corrupted_first_wedge(difference(_room(1.0, rng)))
    # A mildly bright first wedge (x1.5, as in empty_room/staircase) is not flagged.
    assert not detect_corrupted_first_wedge(difference(_room(1.5, rng)))


def test_detector_ignores_noise_next_to_empty_wedges():
    rng = np.random.default_rng(3)
    counts = rng.poisson(1000.0, size=(8, 300))
    assert not detect_corrupted_first_wedge(difference(_meas(counts)))


FLAGGED = {f"mannequins_{d}s" for d in (10, 20, 30, 60)}


@pytest.mark.parametrize(
    "stem",
    [
        f"{scene}_{d}s"
        for scene in (
            "empty_room",
            "big_empty_room",
            "board",
            "mannequin",
            "mannequins",
            "staircase",
        )
        for d in (10, 20, 30, 60)
    ],
)
def test_detector_on_real_files(data_dir, stem):
    from erti.io.mat import read_mat

    meas = read_mat(data_dir / f"{stem}.mat")
    # Independent check of the flagged set from the spot totals: wedge totals are their
    # differences; first over the median of wedges 1-5 (3.7-3.9 mannequins, <= 1.5 others).
    wedge_totals = np.diff(meas.counts.sum(axis=1))
    ratio = wedge_totals[0] / np.median(wedge_totals[1:6])
    assert (ratio > 2.5) == (stem in FLAGGED)
    assert detect_corrupted_first_wedge(difference(meas)) == (stem in FLAGGED)
