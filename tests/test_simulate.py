"""Simulator: determinism, truth, Poisson statistics, calibration, scene files."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from erti.errors import ErtiError
from erti.io.read import read_measurement
from erti.irf import gaussian_irf
from erti.measurement import default_spot_angles_rad
from erti.preprocess import difference, wedge_snr
from erti.render import apply_irf, render_spot_histograms
from erti.scene import Scene, Wall
from erti.simulate import (
    Acquisition,
    builtin_scenes,
    expected_counts,
    load_scene,
    load_scene_file,
    resolve_first_bin_s,
    simulate,
)

SMALL = Acquisition(num_spots=7, num_bins=1500, dwell_s=10.0)


@pytest.fixture(scope="module")
def staircase():
    return load_scene("staircase")[0]


def test_same_seed_same_counts_different_seed_different(staircase):
    a = simulate(staircase, SMALL, rng=3)
    b = simulate(staircase, SMALL, rng=3)
    c = simulate(staircase, SMALL, rng=4)
    np.testing.assert_array_equal(a.counts, b.counts)
    assert np.any(a.counts != c.counts)


def test_measurement_carries_truth_irf_angles_and_provenance(staircase):
    meas = simulate(staircase, SMALL, rng=0)
    assert meas.truth == staircase
    assert meas.counts.shape == (7, 1500)
    np.testing.assert_array_equal(meas.spot_angles_rad, default_spot_angles_rad(7))
    np.testing.assert_allclose(meas.irf, gaussian_irf(1.0e-10, 16e-12))
    assert meas.provenance.format == "simulated"
    assert meas.dwell_s == 10.0 and meas.bin_width_s == 16e-12 and meas.first_bin_s == 0.0


def test_poisson_mean_matches_the_model(staircase):
    acq = SMALL
    meas = simulate(staircase, acq, rng=11)
    # eq. (S.1) rebuilt from the renderer and the acquisition's constants
    phi = default_spot_angles_rad(acq.num_spots, acq.spot_span_rad)
    hidden = render_spot_histograms(staircase, phi, 0.0, acq.bin_width_s, acq.num_bins)
    flat = acq.visible_counts_per_bin_per_s + acq.background_counts_per_bin_per_s
    irf = gaussian_irf(acq.irf_fwhm_s, acq.bin_width_s)
    mean = acq.dwell_s * (acq.gain * apply_irf(hidden, irf) + flat)
    np.testing.assert_allclose(expected_counts(staircase, acq), mean, rtol=1e-9, atol=1e-9)
    counts = meas.counts.astype(float)
    # totals per spot: (sum n - sum mu) / sqrt(sum mu) ~ N(0, 1)
    z = (counts.sum(1) - mean.sum(1)) / np.sqrt(mean.sum(1))
    assert np.all(np.abs(z) < 5)
    # per-bin scatter: Pearson chi^2 with num_bins dof, (chi2 - n) / sqrt(2 n) ~ N(0, 1)
    chi2 = ((counts - mean) ** 2 / mean).sum(1)
    n = acq.num_bins
    assert np.all(np.abs(chi2 - n) / math.sqrt(2 * n) < 5)
    # negative control: the hidden light is far more than the noise allows to ignore
    z_flat = (counts[-1].sum() - acq.dwell_s * flat * n) / math.sqrt(counts[-1].sum())
    assert z_flat > 50


def test_empty_scene_is_flat_light():
    acq = Acquisition(num_spots=3, num_bins=400, dwell_s=2.0, irf_fwhm_s=None)
    mean = expected_counts(Scene(), acq)
    want = 2.0 * (acq.visible_counts_per_bin_per_s + acq.background_counts_per_bin_per_s)
    np.testing.assert_allclose(mean, want)
    assert simulate(Scene(), acq, rng=0).irf is None


def test_first_bin_is_moved_only_when_the_scene_is_beyond_the_window():
    near = Scene(walls=(Wall((-1.0, 2.0), (1.0, 2.0), 1.0),))
    far = Scene(walls=(Wall((-1.0, 12.0), (1.0, 12.0), 1.0),))
    acq = Acquisition()
    assert resolve_first_bin_s(near, acq) == 0.0
    t0 = resolve_first_bin_s(far, acq)
    t_far = 2 * 12.0 / 299_792_458.0
    assert 0 < t0 < t_far < t0 + acq.num_bins * acq.bin_width_s
    assert resolve_first_bin_s(far, Acquisition(first_bin_s=1e-9)) == 1e-9


def test_builtin_scenes_close_the_field_of_view():
    names = builtin_scenes()
    assert set(names) == {"empty_room", "staircase", "cylinder", "l_room"}
    for name, description in names.items():
        assert description
        scene, _ = load_scene(name)
        assert scene.name == name and scene.ceiling is not None
        # every hidden azimuth ray meets some wall no farther than 10 m
        for theta in np.linspace(0.01, np.pi - 0.01, 181):
            d = np.array([math.cos(theta), math.sin(theta)])
            hit = False
            for w in scene.walls:
                p0, e = np.array(w.p0), np.array(w.p1) - np.array(w.p0)
                det = -d[0] * e[1] + e[0] * d[1]
                if abs(det) < 1e-12:
                    continue
                s = (-p0[0] * e[1] + e[0] * p0[1]) / det
                u = (d[0] * p0[1] - d[1] * p0[0]) / det
                hit |= 0 < s < 10 and 0 <= u <= 1 and w.height_m >= scene.ceiling.height_m
            assert hit, f"{name}: azimuth {theta:.2f} rad escapes the room"


def test_calibration_matches_the_real_staircase(data_dir, staircase):
    real = read_measurement(data_dir / "staircase_30s.mat")
    sim = simulate(staircase, Acquisition(dwell_s=float(real.dwell_s)), rng=0)
    snr_real = wedge_snr(difference(real))
    snr_sim = wedge_snr(difference(sim))
    assert snr_sim.shape == snr_real.shape
    ratio_median = np.median(snr_sim) / np.median(snr_real)
    assert 0.5 < ratio_median < 2.0
    per_wedge = snr_sim / snr_real
    assert np.mean((per_wedge > 0.5) & (per_wedge < 2.0)) >= 0.9
    # counts per spot per second: similar level and the same rise with spot index
    rate_real = real.counts.sum(1) / real.dwell_s
    rate_sim = sim.counts.sum(1) / sim.dwell_s
    assert 0.8 < rate_sim.mean() / rate_real.mean() < 1.25
    assert rate_sim[0] == pytest.approx(rate_real[0], rel=0.05)
    assert rate_sim[-1] == pytest.approx(rate_real[-1], rel=0.05)


# --- scene files ----------------------------------------------------------------------
GOOD = {
    "walls": [{"p0": [-1.6, 0.0], "p1": [-1.6, 2.6], "height_m": 3.0, "albedo": 1.0}],
    "cylinders": [{"center": [0.3, 1.2], "radius_m": 0.2, "height_m": 1.7, "albedo": 0.8}],
    "ceiling": {"height_m": 3.0, "albedo": 1.0},
    "acquisition": {"num_spots": 9, "dwell_s": 5},
}


def test_scene_file_yaml_and_json(tmp_path):
    import yaml

    (tmp_path / "room.yaml").write_text(yaml.safe_dump(GOOD))
    (tmp_path / "room.json").write_text(json.dumps(GOOD))
    for name in ("room.yaml", "room.json"):
        scene, acq = load_scene_file(tmp_path / name)
        assert scene.name == "room"
        assert scene.walls[0].p1 == (-1.6, 2.6) and scene.cylinders[0].albedo == 0.8
        assert acq.num_spots == 9 and acq.dwell_s == 5 and acq.bin_width_s == 16e-12


def _bad(**changes):
    d = json.loads(json.dumps(GOOD))
    for path, value in changes.items():
        *head, last = path.split("__")
        target = d
        for key in head:
            target = target[int(key)] if key.isdigit() else target[key]
        target[int(last) if last.isdigit() else last] = value
    return json.dumps(d)


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("walls: [unclosed", "malformed YAML"),
        (_bad(acquisition__num_spots=1), "acquisition.num_spots"),
        (_bad(acquisition__dwell_s=-1), "acquisition.dwell_s"),
        (_bad(acquisition__spot_span_rad=4.0), "acquisition.spot_span_rad"),
        (_bad(acquisition__num_bins=10.5), "acquisition.num_bins"),
        (_bad(acquisition__gain="x"), "acquisition.gain"),
        (_bad(acquisition__speed=3), "acquisition.speed"),
        (_bad(acquisition=[1, 2]), "acquisition must be a mapping"),
        (_bad(furniture=[]), "unknown key furniture"),
        (_bad(walls__0__height_m=-1.0), "walls[0].height_m"),
        (_bad(walls__0__p1=[-1.6, 0.0]), "walls[0]: p0 == p1"),
        (_bad(walls__0__p0=[-1.6, -0.5]), "walls[0].p0"),
        (_bad(walls__0__colour="red"), "walls[0].colour"),
        (_bad(cylinders__0__radius_m=0.0), "cylinders[0].radius_m"),
        (_bad(ceiling__height_m=0.0), "ceiling.height_m"),
        ("- just\n- a list\n", "must hold a mapping"),
        # keys of mixed types (YAML allows integers): named, not a TypeError of sorting
        ("{1: 2, x: 3, walls: []}\n", "unknown key 1"),
        ("acquisition: {1: 2, x: 1, dwell_s: 1}\n", "unknown key acquisition.1"),
        ("acquisition: {null: 2, 3: 4}\n", "unknown key acquisition.3"),
    ],
)
def test_scene_file_errors_name_the_key(tmp_path, text, key):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ErtiError) as info:
        load_scene_file(path)
    message = str(info.value)
    assert key in message and str(path) in message
    assert "\n" not in message


def test_malformed_json_and_missing_files(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{"walls": [}')
    with pytest.raises(ErtiError, match="malformed JSON"):
        load_scene_file(path)
    with pytest.raises(ErtiError, match="no such scene file"):
        load_scene_file(tmp_path / "missing.yaml")
    with pytest.raises(ErtiError, match="built-in"):
        load_scene("no_such_room")


def test_acquisition_validates_on_construction():
    with pytest.raises(ErtiError, match="acquisition.num_spots"):
        Acquisition(num_spots=1)
    with pytest.raises(ErtiError, match="acquisition.irf_fwhm_s"):
        Acquisition(irf_fwhm_s=0.0)
    assert Acquisition.from_dict(Acquisition().to_dict()) == Acquisition()


@pytest.mark.parametrize(
    "name",
    ["room\nsecond line", "tab\there", "bell\x07", "x" * 257],
    ids=["newline", "tab", "bel", "long"],
)
def test_a_scene_name_is_one_printable_line(tmp_path, name):
    """The name becomes the simulated measurement's source, the prefix of later messages:
    'room\\nsecond line' made 'erti reconstruct' print a two-line error."""
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"name": name, "acquisition": {"num_spots": 2, "num_bins": 8}}))
    with pytest.raises(ErtiError, match="scene.name must be one line of at most 256 printable"):
        load_scene_file(path)


def test_a_file_stem_as_the_default_name_is_made_one_line(tmp_path):
    path = tmp_path / "two\nlines.yaml"
    path.write_text("acquisition: {num_spots: 2, num_bins: 8}\n")
    scene, _ = load_scene_file(path)
    assert scene.name == "two?lines"
