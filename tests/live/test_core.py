"""LiveReconstruction: the map grows wedge by wedge, reproducibly, with the batch's data."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from live_helpers import small_settings

from erti.errors import ErtiError
from erti.evaluate import evaluate
from erti.live import LiveReconstruction, SpotError
from erti.preprocess import difference, rebin_time
from erti.reconstruction import Reconstruction


def _feed(live, meas, upto=None):
    for j in range(meas.num_spots if upto is None else upto):
        live.add_spot(meas.counts[j], meas.dwell_s, float(meas.spot_angles_rad[j]))


def _json(result: Reconstruction) -> str:
    d = result.to_dict()
    d.pop("runtime_s")
    d["diagnostics"]["live"].pop("last_update_s")
    return json.dumps(d, sort_keys=True)


def test_wedge_k_appears_after_spot_k_plus_1(box_measurement):
    meas = box_measurement
    live = LiveReconstruction(small_settings(meas), seed=0)
    first = live.snapshot()
    assert first.wedges == () and first.facets == ()
    for j in range(meas.num_spots):
        live.add_spot(meas.counts[j], meas.dwell_s, float(meas.spot_angles_rad[j]))
        snap = live.snapshot()
        assert [w.index for w in snap.wedges] == list(range(j))
        assert all(f.wedge < j for f in snap.facets)
        # the wedge's bounds are those of the measurement's wedge j - 1
        if j:
            w = snap.wedges[-1]
            np.testing.assert_allclose(
                [w.theta_min_rad, w.theta_max_rad], meas.wedge_edges_rad[j - 1], atol=1e-12
            )
        pending = snap.diagnostics["live"]["pending_wedges_rad"]
        assert len(pending) == meas.num_spots - 1 - j


def test_snapshot_is_a_full_reconstruction_and_finds_the_box(box_measurement):
    meas = box_measurement
    live = LiveReconstruction(small_settings(meas), seed=1)
    _feed(live, meas)
    live.finish()
    snap = live.snapshot()
    again = Reconstruction.from_dict(json.loads(json.dumps(snap.to_dict())))
    assert again.facets == snap.facets
    assert snap.ceiling is not None and snap.facets
    assert snap.diagnostics["live"]["finished"] is True
    assert snap.diagnostics["live"]["final_map_from"] in ("warm chain", "fresh chain")
    for f in snap.facets:
        assert 0.0 <= f.existence_probability <= 1.0
        assert set(f.std) == {"distance_m", "height_m", "albedo", "orientation_rad"}
        assert all(v >= 0 for v in f.std.values())
        # own light and shadow as in the batch result; the box casts no black shadows
        light = f.diagnostics["light"]
        assert light["own_counts"] >= 0 and light["shadow_counts"] >= 0
        assert not f.shadow_only
    # the box's nearest walls (truth known) are found in most wedges
    acc = evaluate(snap, meas.truth)
    assert acc.recovered_fraction >= 0.75, acc
    assert abs(snap.ceiling.height_m - 1.8) < 0.15


def test_same_seed_same_snapshots_other_seed_differs(box_measurement):
    meas = box_measurement

    def run(seed):
        live = LiveReconstruction(small_settings(meas), seed=seed)
        out = []
        for j in range(meas.num_spots):
            live.add_spot(meas.counts[j], meas.dwell_s, float(meas.spot_angles_rad[j]))
            out.append(_json(live.snapshot()))
        return out

    a, b, c = run(5), run(5), run(6)
    assert a == b
    assert a != c


def test_equal_dwell_data_are_the_batch_differences(box_measurement):
    meas = box_measurement
    live = LiveReconstruction(small_settings(meas), seed=0)
    _feed(live, meas, 5)
    sig = difference(rebin_time(meas, live.settings.reconstruction.time_rebin))
    data = live._data.level(0, 4)
    np.testing.assert_array_equal(data.y, sig.y[:4])
    gate = data.inv_var[0] > 0
    np.testing.assert_allclose(data.inv_var[:, gate], 1.0 / sig.variance[:4, gate], rtol=1e-12)


def test_unequal_dwell_differences_are_rate_normalised():
    """E[y] = tau_ref (r_hi - r_lo) and Var[y] = tau_ref^2 (r_hi / tau_hi + r_lo / tau_lo)
    for Poisson counts of rates r after dwells tau (checked over many bins)."""
    from erti.live._engine import ReconstructionSettings
    from erti.live.data import LiveData

    rng = np.random.default_rng(0)
    T = 200_000
    s = ReconstructionSettings(time_rebin=1, irf_fwhm_s=0.0)
    d = LiveData(T, 1e-11, 0.0, None, s)
    rate_lo, rate_hi, tau_lo, tau_hi = 4.0, 7.0, 10.0, 25.0
    d.counts = [rng.poisson(rate_lo * tau_lo, T), rng.poisson(rate_hi * tau_hi, T)]
    d.dwell_s = [tau_lo, tau_hi]
    y, var = d._difference(0)
    assert y.mean() == pytest.approx(tau_lo * (rate_hi - rate_lo), rel=0.01)
    expected_var = tau_lo**2 * (rate_hi / tau_hi + rate_lo / tau_lo)
    assert y.var() == pytest.approx(expected_var, rel=0.02)
    assert var.mean() == pytest.approx(expected_var, rel=0.02)


@pytest.mark.parametrize(
    "spot, dwell, angle, message",
    [
        (np.zeros(10), 30.0, None, "must have 1100 bins"),
        (np.full(1100, np.nan), 30.0, None, "NaN"),
        (-np.ones(1100), 30.0, None, "negative"),
        (np.ones(1100) * 0.5, 30.0, None, "whole numbers"),
        (np.ones(1100), 0.0, None, "dwell must be a positive"),
        (np.ones(1100), -3.0, None, "dwell must be a positive"),
        (np.ones(1100), 30.0, 0.5, "must lie in [-pi, 0]"),
        (np.ones(1100), 30.0, 0.0, "must be below the previous"),
    ],
)
def test_bad_spot_names_the_spot_and_changes_nothing(box_measurement, spot, dwell, angle, message):
    meas = box_measurement
    live = LiveReconstruction(small_settings(meas), seed=0)
    _feed(live, meas, 3)
    before = _json(live.snapshot())
    with pytest.raises(SpotError, match="spot 3") as err:
        live.add_spot(spot, dwell, angle)
    assert message in str(err.value)
    assert isinstance(err.value, ErtiError)
    assert live.num_spots == 3
    assert _json(live.snapshot()) == before
    live.add_spot(meas.counts[3], meas.dwell_s, float(meas.spot_angles_rad[3]))  # still works
    assert live.num_wedges == 3


def test_update_last_spot_replaces_its_counts(box_measurement):
    meas = box_measurement
    live = LiveReconstruction(small_settings(meas), seed=0)
    _feed(live, meas, 4)
    half = meas.counts[3] // 2
    live.update_last_spot(half, meas.dwell_s / 2)
    assert live.num_spots == 4 and live.dwell_s[-1] == meas.dwell_s / 2
    np.testing.assert_array_equal(
        live._data.counts[-1], half[: 1100 // 4 * 4].reshape(-1, 4).sum(axis=1)
    )
    c = live.wedge_certainty()
    assert 0.0 <= c.occupied_probability <= 1.0
    assert math.isnan(c.nearest_range_std_m) or c.nearest_range_std_m >= 0
