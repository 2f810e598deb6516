"""Spot files round-trip and fail with one line; the adaptive stopping rule."""

from __future__ import annotations

import math

import numpy as np
import pytest
from live_helpers import small_settings

from erti.errors import ErtiError
from erti.live import LiveReconstruction, SpotError, WedgeCertainty
from erti.live.adaptive import AdaptivePolicy, is_sure, replay_adaptive
from erti.live.spotfile import read_spot_file, spot_file_name, write_spot_file


def test_spot_file_round_trip(tmp_path):
    counts = np.arange(50, dtype=np.int64)
    path = tmp_path / spot_file_name(3)
    assert path.name == "spot_0003.npz"
    write_spot_file(path, counts, 12.5, 16e-12, spot_angle_rad=-0.2, irf=np.ones(3) / 3)
    s = read_spot_file(path)
    np.testing.assert_array_equal(s.counts, counts)
    assert (s.dwell_s, s.bin_width_s, s.spot_angle_rad, s.first_bin_s) == (
        12.5,
        16e-12,
        -0.2,
        0.0,
    )
    np.testing.assert_allclose(s.irf, np.ones(3) / 3)
    write_spot_file(tmp_path / "b.npz", counts, 1.0, 1e-11)
    assert read_spot_file(tmp_path / "b.npz").spot_angle_rad is None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.npz", "spot_0003.npz"]  # no temp


def test_unreadable_or_incomplete_spot_file_is_one_line(tmp_path):
    bad = tmp_path / "spot_0000.npz"
    bad.write_bytes(b"not a zip file")
    with pytest.raises(SpotError, match="spot_0000.npz: cannot read"):
        read_spot_file(bad)
    np.savez(tmp_path / "spot_0001.npz", counts=np.ones(4))
    with pytest.raises(SpotError, match="spot_0001.npz: spot file lacks 'dwell_s'"):
        read_spot_file(tmp_path / "spot_0001.npz")
    with pytest.raises(SpotError, match="no_such.npz"):
        read_spot_file(tmp_path / "no_such.npz")


def test_stopping_rule():
    p = AdaptivePolicy(max_dwell_s=60, step_s=5, min_probability=0.9, max_range_std_m=0.01)
    assert is_sure(WedgeCertainty(0.95, 1.2, 0.005), p)  # occupied and located
    assert not is_sure(WedgeCertainty(0.95, 1.2, 0.05), p)  # occupied, range uncertain
    assert not is_sure(WedgeCertainty(0.5, 1.2, 0.001), p)  # undecided
    assert is_sure(WedgeCertainty(0.05, math.nan, math.nan), p)  # empty
    assert not is_sure(WedgeCertainty(0.95, 1.2, math.nan), p)
    np.testing.assert_allclose(p.ladder_s(), np.arange(5, 61, 5))
    assert AdaptivePolicy(max_dwell_s=12, step_s=5).ladder_s().tolist() == [5, 10, 12]


def test_adaptive_replay_chooses_dwells_on_the_ladder(box_measurement):
    meas = box_measurement
    policy = AdaptivePolicy(max_dwell_s=meas.dwell_s, step_s=meas.dwell_s / 4)
    dwells = []
    for _ in range(2):
        live = LiveReconstruction(small_settings(meas), seed=0)
        dwells.append(replay_adaptive(meas, live, policy, rng=7))
    assert dwells[0] == dwells[1]  # same seeds, same choices
    assert dwells[0][0] == meas.dwell_s / 2
    assert set(dwells[0][1:]) <= set(policy.ladder_s().tolist())
    assert live.dwell_s == tuple(dwells[0]) and live.num_wedges == meas.num_wedges
    with pytest.raises(ErtiError, match="exceeds the measurement's dwell"):
        replay_adaptive(meas, live, AdaptivePolicy(max_dwell_s=2 * meas.dwell_s), rng=0)
