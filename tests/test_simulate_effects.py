"""The simulator's instrument effects (eq. S.3) and their recovery by the nuisance terms.

Each effect is simulated with a known size and must be recovered at that size by the
estimate of :mod:`erti.inference.nuisance` (setup) or the marginalised likelihood
(reconstruction); simulated without it, it must not be invented (negative control).
Truths are computed here from the simulator's documented parameters:

* pedestal ``F`` per spot -> fraction ``F / (1 + F)`` of each wedge's mean difference;
* visible-side delay growing linearly to ``visible_delay_s`` at the last spot;
* late light ``A`` per second and radian -> per-wedge amplitude
  ``time_rebin * dwell * A * (wedge width)`` in the analysis bins.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from erti.errors import ErtiError
from erti.inference.init import prepare_level
from erti.inference.run import reconstruct
from erti.inference.settings import ReconstructionSettings
from erti.scene import Cylinder
from erti.simulate import Acquisition, load_scene, simulate

PEDESTAL_F = 0.33
DELAY_S = 8.0e-11
LATE_A = 3.0
EFFECTS = dict(
    pedestal_fraction=PEDESTAL_F,
    late_light_counts_per_s=LATE_A,
    visible_feature_counts_per_s=2000.0,
    visible_delay_s=DELAY_S,
)


@pytest.fixture(scope="module")
def scene():
    return load_scene("empty_room")


@pytest.fixture(scope="module")
def with_effects(scene):
    s, a = scene
    return simulate(s, dataclasses.replace(a, **EFFECTS), rng=1)


@pytest.fixture(scope="module")
def without_effects(scene):
    s, a = scene
    return simulate(s, a, rng=1)


def test_effects_are_validated():
    with pytest.raises(ErtiError, match="acquisition.pedestal_fraction"):
        Acquisition(pedestal_fraction=-0.1)
    with pytest.raises(ErtiError, match="acquisition.late_light_exponent"):
        Acquisition.from_dict({"late_light_exponent": 1.0}, "scene.yaml")
    with pytest.raises(ErtiError, match="acquisition.visible_feature_range_m"):
        Acquisition(visible_feature_range_m=0.0)
    with pytest.raises(ErtiError, match="acquisition.interreflection_fraction"):
        Acquisition(interreflection_fraction=-0.2)
    with pytest.raises(ErtiError, match="acquisition.interreflection_length_m"):
        Acquisition.from_dict({"interreflection_length_m": 0.0}, "scene.yaml")


def test_pedestal_fraction_recovered_and_not_invented(with_effects, without_effects):
    s = ReconstructionSettings()
    _, g = prepare_level(with_effects, s)
    truth = PEDESTAL_F / (1 + PEDESTAL_F)
    assert g.nuisance.estimates["pedestal"]["fraction"] == pytest.approx(truth, abs=0.03)
    _, g0 = prepare_level(without_effects, s)
    assert abs(g0.nuisance.estimates["pedestal"]["fraction"]) < 0.02


@pytest.fixture(scope="module")
def near_object_scene(scene):
    """The empty room with a cylinder whose light reaches the pre-hidden window
    (nearest surface 0.49 m, 1 m tall: ranges 0.49-1.1 m) in a few of its wedges."""
    s, a = scene
    cyl = Cylinder(center=(-0.5, 0.4), radius_m=0.15, height_m=1.0, albedo=0.8)
    return dataclasses.replace(s, cylinders=(*s.cylinders, cyl)), a


@pytest.mark.parametrize("fraction", [0.0, PEDESTAL_F])
def test_pedestal_not_confused_with_a_near_object(near_object_scene, fraction):
    """A hidden surface inside the pre-hidden window lights it in its own wedges only:
    the fraction stays what the simulator put in (not the object's light). Before the
    fraction was a median over flat windows, this scene gave ~2-18x the wedges' mean."""
    s, a = near_object_scene
    meas = simulate(s, dataclasses.replace(a, pedestal_fraction=fraction), rng=2)
    _, g = prepare_level(meas, ReconstructionSettings())
    est = g.nuisance.estimates["pedestal"]
    assert est["fraction"] == pytest.approx(fraction / (1 + fraction), abs=0.03)
    assert est["flat_wedges"] < g.nuisance.prior_mean.shape[0]  # the object's were left out


def test_visible_delay_recovered_and_absent_feature_left_out(with_effects, without_effects):
    s = ReconstructionSettings(visible_shift=True)
    _, g = prepare_level(with_effects, s)
    delays = np.array(g.nuisance.estimates["visible_shift"]["delay_s"])
    truth = DELAY_S * np.arange(delays.size) / (delays.size - 1)
    assert np.median(np.abs(delays - truth)) < 1.5e-11
    assert delays[-1] == pytest.approx(DELAY_S, abs=1.5e-11)
    _, g0 = prepare_level(without_effects, s)
    assert "visible_shift" not in g0.nuisance.names
    assert any("visible shift" in n for n in g0.nuisance.notes)


def test_late_light_onset_at_the_ceiling(with_effects, scene):
    _, g = prepare_level(with_effects, ReconstructionSettings(late_light=True))
    onset = g.nuisance.estimates["late_light"]["onset_m"]
    assert onset == pytest.approx(scene[0].ceiling.height_m, abs=0.05)


@pytest.mark.slow
def test_reconstruction_recovers_late_light_and_fits_like_the_simulation(
    with_effects, without_effects
):
    """The full likelihood: late-light amplitudes at their true size with the effects;
    chi^2/dof near 1 with the terms on, worse with them off. (Without late light the
    amplitudes are not near zero: see the xfail test below.)

    At the default budget (3000 moves per wedge per level), one chain: over seeds 0-3
    the median amplitude ratio was 1.04-1.32. At 400 moves, the budget this test used
    before, it was 1.16-1.55 without and 1.27-1.92 with the annealed burn-in: wider than
    the tolerance, so the test measured the seed rather than the term."""
    s = ReconstructionSettings(
        chains=1, pedestal=True, late_light=True, visible_shift=True, interreflection=False
    )
    rec = reconstruct(with_effects, s, seed=0)
    late = np.array(rec.model["nuisance"]["posterior_mean"]["late_light"])
    width = np.array([w.theta_max_rad - w.theta_min_rad for w in rec.wedges])
    truth = s.time_rebin * with_effects.dwell_s * LATE_A * width
    assert np.median(late / truth) == pytest.approx(1.0, abs=0.3)
    assert rec.diagnostics["fit"]["chi2_per_dof"] < 1.03

    off = s.replace(pedestal=False, late_light=False, visible_shift=False)
    rec_off = reconstruct(with_effects, off, seed=0)
    assert (
        rec_off.diagnostics["fit"]["chi2_per_dof"] > rec.diagnostics["fit"]["chi2_per_dof"] + 0.02
    )


def test_terms_that_cannot_be_estimated_fall_back_with_a_note(without_effects):
    """One wedge (two spots): no shared onset, no visible feature to time; the pedestal
    and the relay band (per wedge, at the wedge's first return) are still estimated.
    Every term asked for, no error."""
    two = without_effects.replace(
        counts=without_effects.counts[10:12], spot_angles_rad=without_effects.spot_angles_rad[10:12]
    )
    s = ReconstructionSettings(
        pedestal=True,
        late_light=True,
        visible_shift=True,
        relay_band_follows_facets=False,
        relay_band_prior_std=1.0,
    )
    data, g = prepare_level(two, s)
    assert g.nuisance.names == ("pedestal", "relay_band")
    assert any(n.startswith("late light: one wedge") for n in g.nuisance.notes)
    assert any(n.startswith("visible shift: fewer than three spots") for n in g.nuisance.notes)
    assert data.num_nuisance == 2


def test_relay_band_without_a_first_return_falls_back_with_a_note(without_effects):
    """A wedge whose two spots see the same light (no hidden return at all) has no first
    return to put the band at: the term is left out with a note."""
    first = without_effects.counts[:1]
    flat = without_effects.replace(
        counts=np.concatenate([first, first]), spot_angles_rad=without_effects.spot_angles_rad[:2]
    )
    s = ReconstructionSettings(
        relay_band=True, relay_band_follows_facets=False, relay_band_prior_std=1.0
    )
    data, g = prepare_level(flat, s)
    assert "relay_band" not in g.nuisance.names
    assert any(n.startswith("relay band: no wedge has a first return") for n in g.nuisance.notes)


def test_synthetic_2020_file_has_no_visible_feature(data_dir):
    """The authors' synthetic files hold no visible-side light: the visible-shift term is
    left out with a note, the reconstruction's result carries it."""
    from erti.io.read import read_measurement

    meas = read_measurement(data_dir / "synthetic_empty_room.mat")
    s = ReconstructionSettings(visible_shift=True, iterations=4, chains=1)
    rec = reconstruct(meas, s, seed=0)
    assert "visible_shift" not in rec.model["nuisance"]["terms"]
    assert any("visible shift" in n for n in rec.diagnostics["notes"])


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="known failure (docs/model.md, N.2): without late light the per-wedge late-light "
    "amplitudes still report ~0.2 of a 2020-like level (a bias, not noise) and at 30 s "
    "scatter by ~0.25 about it; the term is off by default for this reason among others",
)
def test_late_light_not_invented_when_absent(without_effects):
    """Measured (median amplitude over a 2020-like level, one chain): 0.43 and 0.14 at the
    default budget (seeds 0, 1; at 400 moves, this test's budget before, 1.02 and 0.70,
    with the facets not yet converged), and at 10x the dwell, where the
    standard error of the median is ~0.05, 0.13, 0.27, 0.22 (seeds 0-2; with late light
    1.17, 1.27). The column's exponent, measured on data whose only late light is the
    single-bounce ceiling's, is that ceiling's (10, the bound), and its amplitudes take up
    part of the fit's remaining misfit (chi^2/dof 1.015-1.036 at 10x the dwell); the
    ceiling's albedo does not trade with them (0.92-0.97 with and without the term)."""
    s = ReconstructionSettings(chains=1, late_light=True, interreflection=False)
    rec0 = reconstruct(without_effects, s, seed=0)
    late0 = np.array(rec0.model["nuisance"]["posterior_mean"]["late_light"])
    width = np.array([w.theta_max_rad - w.theta_min_rad for w in rec0.wedges])
    truth = s.time_rebin * without_effects.dwell_s * LATE_A * width  # the level it would have
    assert abs(np.median(late0)) < 0.3 * np.median(truth)


def test_interreflection_is_the_hidden_light_convolved_with_the_kernel(scene):
    """The simulator's tail against numpy.convolve with the kernel written out."""
    from erti.constants import SPEED_OF_LIGHT_M_PER_S
    from erti.simulate import instrument_effects

    s, a = scene
    acq = dataclasses.replace(a, num_bins=400, interreflection_fraction=0.3)
    rng = np.random.default_rng(0)
    hidden = rng.uniform(0.0, 50.0, size=(3, acq.num_bins))
    got = instrument_effects(s, acq, np.array([0.1, 0.2, 0.3]), hidden)
    decay = np.exp(-SPEED_OF_LIGHT_M_PER_S * acq.bin_width_s / 2.0 / acq.interreflection_length_m)
    j = np.arange(1, acq.num_bins)
    kernel = np.concatenate([[0.0], (1.0 - decay) * decay ** (j - 1)])
    for row in range(3):
        want = 0.3 * np.convolve(hidden[row], kernel)[: acq.num_bins]
        np.testing.assert_allclose(got[row], want, rtol=1e-9, atol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("fraction", [0.3, 0.0])
def test_interreflection_recovered_and_not_invented(scene, fraction):
    """Simulated with later-bounce light of 0.3 of the single bounce (or none), the
    reconstruction's per-wedge tail amplitudes have their median at that size.

    Measured (empty room, pedestal 0 or 0.33, seeds 0-1, one chain, default budget):
    medians 0.277-0.301 for 0.3, 0.008-0.028 for none.
    """
    s, a = scene
    acq = dataclasses.replace(a, interreflection_fraction=fraction, pedestal_fraction=PEDESTAL_F)
    meas = simulate(s, acq, rng=1)
    r = reconstruct(meas, ReconstructionSettings(interreflection=True, chains=1), seed=0)
    amplitudes = r.model["nuisance"]["posterior_mean"]["interreflection"]
    assert np.median(amplitudes) == pytest.approx(fraction, abs=0.06)
    assert r.diagnostics["fit"]["chi2_per_dof"] < 1.03


# --- the relay lobe (docs/simulator.md) and the relay band (docs/model.md, N.7) ---------
def _one_wall():
    from erti.scene import Scene, Wall

    return Scene(walls=(Wall(p0=(-0.6, 1.8), p1=(0.6, 1.8), height_m=2.5, albedo=1.0),))


def test_relay_lobe_multiplies_the_renderer_weight():
    """A lobe wider than the scene multiplies every patch by ``1 + gain``; a narrow lobe
    centred 70 deg away from a wall leaves its transient unchanged."""
    from erti.render import RelayLobe, render_wedges

    scene = _one_wall()
    edges = np.radians([[60.0, 90.0], [90.0, 120.0]])
    kw = dict(first_bin_s=1.0e-8, bin_width_s=6.4e-11, num_bins=200, patch_size_m=0.02)
    plain = render_wedges(scene, edges, **kw)
    assert plain.max() > 0
    wide = RelayLobe(2.0, 0.3, 1.0e4, 1.5, 1.0e4)  # factor within 1e-7 of 3 everywhere
    np.testing.assert_allclose(
        render_wedges(scene, edges, relay_lobe=wide, **kw), 3 * plain, rtol=1e-6
    )
    far = RelayLobe(2.0, 0.3, 0.05, np.radians(175.0), np.radians(3.0))
    np.testing.assert_allclose(
        render_wedges(scene, edges, relay_lobe=far, **kw), plain, atol=1e-9 * plain.max()
    )


def test_relay_lobe_settings_are_validated():
    with pytest.raises(ErtiError, match="acquisition.relay_lobe_gain"):
        Acquisition(relay_lobe_gain=-1.0)
    with pytest.raises(ErtiError, match="acquisition.relay_lobe_elevation_width_deg"):
        Acquisition.from_dict({"relay_lobe_elevation_width_deg": 0.0}, "scene.yaml")
    with pytest.raises(ErtiError, match="acquisition.relay_lobe_azimuth_deg"):
        Acquisition(relay_lobe_azimuth_deg=200.0)


LOBE = dict(
    relay_lobe_gain=1.5,
    relay_lobe_elevation_deg=18.0,
    relay_lobe_elevation_width_deg=3.0,
    relay_lobe_azimuth_deg=165.0,
    relay_lobe_azimuth_width_deg=10.0,
)


def _true_band_amplitudes(scene, acq, data, basis_j):
    """Least-squares amplitude of the noise-free lobe light of each wedge on its band
    column: ``expected_counts`` with the lobe minus without, differenced and summed to
    the analysis bins as the reconstruction does."""
    from erti.simulate import expected_counts

    extra = expected_counts(scene, acq) - expected_counts(
        scene, dataclasses.replace(acq, relay_lobe_gain=0.0)
    )
    f = ReconstructionSettings().time_rebin
    T = extra.shape[1] // f * f
    extra = extra[:, :T].reshape(extra.shape[0], -1, f).sum(axis=2)
    wedge = np.diff(extra, axis=0)[:, : data.y.shape[1]]
    w = data.inv_var
    num = np.sum(w * wedge * basis_j, axis=1)
    den = np.sum(w * basis_j * basis_j, axis=1)
    return np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)


@pytest.mark.slow
def test_relay_band_recovered_and_not_invented(scene):
    """Simulated with a glossy relay lobe (gain 1.5 at 18 deg elevation, 165 +- 10 deg of
    azimuth), the reconstruction's band amplitudes match the lobe light's own amplitude
    on the band columns in the wedges it lights (truth > 0.3) and scatter about 0 in
    those it does not (truth < 0.02); simulated without it, they stay near 0 where it
    would be (negative control).

    Measured (empty room, pedestal 0.33, seed 0, one chain, default budget): lit wedges
    0-7, truth 0.31-0.63, recovered within 0.11; unlit wedges mean 0.001 (sd 0.16, 35
    wedges: faint far walls' columns are noisy), -0.006 without the lobe; without the
    lobe |amplitude| <= 0.07 in wedges 0-7; chi^2/dof 1.002 and 1.009.
    """
    s, a = scene
    out = {}
    for gain in (1.5, 0.0):
        acq = dataclasses.replace(
            a, **{**LOBE, "relay_lobe_gain": gain}, pedestal_fraction=PEDESTAL_F
        )
        meas = simulate(s, acq, rng=1)
        settings = ReconstructionSettings(
            relay_band=True,
            relay_band_elevation_deg=18.0,
            relay_band_width_deg=3.0,
            relay_band_follows_facets=False,
            relay_band_prior_std=1.0,
            chains=1,
        )
        data, guess = prepare_level(meas, settings)
        j = guess.nuisance.names.index("relay_band")
        truth = _true_band_amplitudes(s, acq, data, data.nuis_basis[:, j, :])
        r = reconstruct(meas, settings, seed=0)
        got = np.array(r.model["nuisance"]["posterior_mean"]["relay_band"])
        out[gain] = (truth, got, r.diagnostics["fit"]["chi2_per_dof"])
    truth, got, chi2 = out[1.5]
    lit = truth > 0.3
    far = truth < 0.02
    assert lit.sum() >= 4 and far.sum() >= 10
    assert np.abs(got[lit] - truth[lit]).max() < 0.15
    assert abs(got[far].mean()) < 0.06 and abs(out[0.0][1][far].mean()) < 0.06
    assert np.abs(out[0.0][1][lit]).max() < 0.12
    assert chi2 < 1.03 and out[0.0][2] < 1.03


@pytest.mark.slow
def test_facet_following_band_recovers_the_lobe_gain(scene):
    """The facet-following band's amplitude is the relay lobe's gain: simulated with a
    lobe of gain 1.5 (18 deg elevation, width 3 deg; azimuth 165 +- 10 deg), the wedge at
    azimuth ``a_k`` holds ``1.5 exp(-(a_k - 165)^2 / 2 10^2)`` of it (the lobe's own
    factor, eq. S.3), and the reconstruction with the band (width 3 deg) reports that;
    simulated without the lobe it reports ~0 there (negative control)."""
    s, a = scene
    out = {}
    for gain in (1.5, 0.0):
        acq = dataclasses.replace(
            a, **{**LOBE, "relay_lobe_gain": gain}, pedestal_fraction=PEDESTAL_F
        )
        meas = simulate(s, acq, rng=1)
        settings = ReconstructionSettings(
            relay_band_follows_facets=True, relay_band_width_deg=3.0, chains=1
        )
        r = reconstruct(meas, settings, seed=0)
        azimuth = np.degrees([0.5 * (w.theta_min_rad + w.theta_max_rad) for w in r.wedges])
        truth = gain * np.exp(-0.5 * ((azimuth - 165.0) / 10.0) ** 2)
        got = np.array(r.model["nuisance"]["posterior_mean"]["relay_band"])
        out[gain] = (truth, got, r.diagnostics["fit"]["chi2_per_dof"])
    truth, got, chi2 = out[1.5]
    lit, dark = truth > 0.75, truth < 0.01
    assert lit.sum() >= 3 and dark.sum() >= 20
    assert np.abs(got[lit] - truth[lit]).max() < 0.35
    assert abs(np.median(got[dark])) < 0.1
    assert np.abs(out[0.0][1][lit]).max() < 0.2
    assert chi2 < 1.03 and out[0.0][2] < 1.03


def test_mitransient_refuses_a_relay_lobe(scene):
    """Mitsuba's relay spots are Lambertian: a relay lobe asked of the multi-bounce
    renderer is refused in one line before anything is rendered, not left out."""
    from erti.render_mitransient import expected_counts_mitransient

    s, a = scene
    with pytest.raises(ErtiError, match="acquisition.relay_lobe_gain: the mitransient renderer"):
        expected_counts_mitransient(s, dataclasses.replace(a, relay_lobe_gain=1.0))


# --- the occluded ceiling (docs/model.md, N.8) ----------------------------------------
def test_occluded_ceiling_lets_hidden_ceiling_patches_through():
    """The renderer's ``occluded_ceiling`` adds ``zeta`` of the hidden ceiling's light and
    nothing else: linear in ``zeta``, zero without walls, and the same before the first
    range at which the wall hides the ceiling."""
    from erti.render import render_wedges
    from erti.scene import Ceiling, Scene

    wall = _one_wall()
    scene = Scene(walls=wall.walls, ceiling=Ceiling(height_m=3.0, albedo=1.0))
    edges = np.array([[1.45, 1.69]])
    kw = dict(first_bin_s=0.0, bin_width_s=6.4e-11, num_bins=420)
    dark = render_wedges(scene, edges, **kw)
    half = render_wedges(scene, edges, occluded_ceiling=0.5, **kw)
    full = render_wedges(scene, edges, occluded_ceiling=1.0, **kw)
    np.testing.assert_allclose(half - dark, 0.5 * (full - dark), rtol=1e-9, atol=1e-15)
    # the wall (2.5 m tall at 1.8 m) hides the ceiling beyond sqrt((1.8 * 3 / 2.5)^2 + 3^2)
    r = 0.5 * 299792458.0 * 6.4e-11 * (np.arange(420) + 0.5)
    first = np.hypot(1.8 * 3.0 / 2.5, 3.0)
    assert not (full - dark)[0][r < first - 0.05].any()
    assert (full - dark)[0][r > first + 0.1].sum() > 0
    open_room = Scene(ceiling=Ceiling(height_m=3.0, albedo=1.0))
    np.testing.assert_array_equal(
        render_wedges(open_room, edges, occluded_ceiling=1.0, **kw),
        render_wedges(open_room, edges, **kw),
    )


def test_occluded_ceiling_fraction_is_validated(scene):
    with pytest.raises(ErtiError, match="acquisition.occluded_ceiling_fraction"):
        Acquisition(occluded_ceiling_fraction=1.5)
    with pytest.raises(ErtiError, match="acquisition.occluded_ceiling_fraction"):
        Acquisition.from_dict({"occluded_ceiling_fraction": "half"}, "scene.yaml")
    from erti.render_mitransient import expected_counts_mitransient

    s, a = scene
    with pytest.raises(ErtiError, match="acquisition.occluded_ceiling_fraction: the mitransient"):
        expected_counts_mitransient(s, dataclasses.replace(a, occluded_ceiling_fraction=0.5))


@pytest.mark.slow
@pytest.mark.parametrize("fraction", [0.5, 0.0])
def test_occluded_ceiling_recovered_and_not_invented(scene, fraction):
    """The empty room (walls reaching the 3 m ceiling) simulated with ``fraction`` of the
    ceiling's light behind its walls let through: reconstructed with the term on (prior
    N(0, 0.5^2)), the wedges' amplitudes have their median at that size.

    The interreflection tail is off here: both columns hold light just after a wall's
    top, and with the tail on the two share it (measured: median 0.27 for 0.5, the tail's
    amplitudes taking the rest; -0.02 for none).
    """
    s, a = scene
    acq = dataclasses.replace(a, occluded_ceiling_fraction=fraction, pedestal_fraction=PEDESTAL_F)
    meas = simulate(s, acq, rng=1)
    settings = ReconstructionSettings(occluded_ceiling=True, interreflection=False, chains=1)
    r = reconstruct(meas, settings, seed=0)
    amplitudes = np.array(r.model["nuisance"]["posterior_mean"]["occluded_ceiling"])
    assert np.median(amplitudes) == pytest.approx(fraction, abs=0.1)
    assert r.diagnostics["fit"]["chi2_per_dof"] < 1.03


# --- the instrument response's exponential tail (erti.irf, eq. I.2) ----------------------
def test_irf_tail_is_validated():
    with pytest.raises(ErtiError, match=r"acquisition.irf_tail_fraction must be in \[0, 1\]"):
        Acquisition(irf_tail_fraction=1.5)
    with pytest.raises(ErtiError, match="acquisition.irf_tail_fraction must be a finite number"):
        Acquisition.from_dict({"irf_tail_fraction": float("nan")}, "scene.yaml")
    with pytest.raises(ErtiError, match=r"acquisition.irf_tail_s must be in \(0, 1e-09\] s"):
        Acquisition(irf_tail_s=0.0)
    with pytest.raises(ErtiError, match=r"acquisition.irf_tail_s must be in \(0, 1e-09\] s"):
        Acquisition(irf_tail_s=2e-9)
    with pytest.raises(ErtiError, match="irf_tail_fraction must be 0 without a Gaussian core"):
        Acquisition(irf_fwhm_s=None, irf_tail_fraction=0.1)
    # (4 sigma + 10 tau) / dt = (170 ps + 10 ns) / 16 ps -> 636 bins each side, 1273
    # samples: more than the 1001 allowed with 100 bins
    with pytest.raises(ErtiError, match=r"irf_tail_s must be short enough .*\(1273 samples\)"):
        Acquisition(num_bins=100, irf_tail_fraction=0.1, irf_tail_s=1e-9)


@pytest.mark.parametrize(("f", "tau"), [(0.2, 3e-10), (0.5, 1e-10)])
def test_irf_tail_delays_the_light_by_f_tau(f, tau):
    """The tail convolves every return with a response of mean ``f tau`` (eq. I.2's
    first moment), so the hidden light's and the visible-side return's centroids move by
    ``f tau``, and no light is made or lost."""
    from erti.irf import gaussian_irf_with_tail
    from erti.simulate import expected_counts

    acq = Acquisition(
        num_spots=6,
        num_bins=2000,  # 4.8 m of range: the wall's light (to 3.1 m) and its tail inside
        visible_counts_per_bin_per_s=0.0,
        background_counts_per_bin_per_s=0.0,
    )
    tailed = dataclasses.replace(acq, irf_tail_fraction=f, irf_tail_s=tau)
    t = acq.bin_width_s * np.arange(acq.num_bins)
    scene = _one_wall()
    wall = expected_counts(scene, acq, patch_size_m=0.05)
    wall_tailed = expected_counts(scene, tailed, patch_size_m=0.05)
    visible = {"visible_feature_counts_per_s": 1e3}
    # the visible-side return alone: the same scene's counts with it, less those without
    returns = (
        (wall, wall_tailed),
        (
            expected_counts(scene, dataclasses.replace(acq, **visible), patch_size_m=0.05) - wall,
            expected_counts(scene, dataclasses.replace(tailed, **visible), patch_size_m=0.05)
            - wall_tailed,
        ),
    )
    for base, moved in returns:
        lit = base.sum(axis=1) > 0  # the first spot sees no hidden light
        assert lit.sum() >= 3
        for b, m in zip(base[lit], moved[lit], strict=True):
            assert m.sum() == pytest.approx(b.sum(), rel=1e-9)
            shift = (m @ t) / m.sum() - (b @ t) / b.sum()
            assert shift == pytest.approx(f * tau, rel=2e-3)
    meas = simulate(_one_wall(), tailed, rng=0)
    np.testing.assert_array_equal(meas.irf, gaussian_irf_with_tail(1e-10, 1.6e-11, f, tau))
