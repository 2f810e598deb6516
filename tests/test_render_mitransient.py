"""Multi-bounce renderer (Mitsuba 3 + mitransient) against erti's brute-force renderer.

Where both must agree (one wall, no ceiling, one hidden bounce, spot and detector close
to the edge base) the differenced transients match erti's renderer, which shares no code
with it; with more bounces the extra light is non-negative and never arrives before the
first single-bounce return. Renders are coarse (128 ps bins, few spots, ~1e6 paths).
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest

from erti.cli import main
from erti.constants import SPEED_OF_LIGHT_M_PER_S
from erti.errors import ErtiError
from erti.measurement import default_spot_angles_rad
from erti.render import render_spot_histograms
from erti.scene import Ceiling, Scene, Wall
from erti.simulate import Acquisition, simulate

BIN_S = 128e-12
#: Spot arc and detector close to the edge base: erti's confocal limit to ~0.3 %.
NEAR = {
    "spot_radius_m": 2e-3,
    "emitter_radius_m": 1e-4,
    "detector_xy_m": (0.0, 2e-3),
    "detector_radius_m": 5e-4,
}


@pytest.fixture(scope="module")
def mitransient():
    """The renderer module, its Mitsuba loaded; fails (not skips) under CI=true."""
    import erti.render_mitransient as rm

    try:
        rm._mitsuba(rm.MitransientSettings().variant)
    except ErtiError as exc:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"erti[render] is not usable ({exc}); CI=true: render tests must run")
        pytest.skip(str(exc))
    return rm


ONE_WALL = Scene(walls=(Wall((-1.0, 1.5), (1.5, 2.0), 2.0),), name="one_wall")


@pytest.mark.render
@pytest.mark.slow
def test_single_bounce_agrees_with_erti_renderer(mitransient):
    """One slanted wall, no ceiling, max_bounces=1: the wedges' transients agree.

    Matched: the overall scale ``s = sum(d_mi) / sum(d_erti)`` over all wedges and bins
    (theory, eq. (M.1): s = 1 exactly in the confocal limit); asserted ``|s - 1| < 1 %``
    and the relative L1 of ``d_mi / s - d_erti`` below 5 % (measured: s = 1.0016,
    L1 = 0.034 at 2^21 paths per spot; the L1 is the Monte Carlo noise, ~1/sqrt(paths)).
    """
    phi = default_spot_angles_rad(9)
    num_bins = 160  # 128 ps bins: 0 to 3.07 m of range, the whole wall
    ref = render_spot_histograms(ONE_WALL, phi, 0.0, BIN_S, num_bins)
    settings = mitransient.MitransientSettings(max_bounces=1, samples_per_spot=2**21, **NEAR)
    got = mitransient.render_spot_histograms_mitransient(
        ONE_WALL, phi, 0.0, BIN_S, num_bins, settings=settings, rng=0
    )
    d_ref, d_got = np.diff(ref, axis=0), np.diff(got, axis=0)
    assert d_ref.sum() > 0 and np.count_nonzero(d_ref.sum(axis=1)) >= 4  # several lit wedges
    scale = d_got.sum() / d_ref.sum()
    l1 = np.abs(d_got / scale - d_ref).sum() / np.abs(d_ref).sum()
    assert abs(scale - 1.0) < 0.01, scale
    assert l1 < 0.05, l1
    # wedges that see no wall receive (almost) nothing: < 0.5 % of the lit wedges' light
    # (the spot's 0.7 mm move changes the whole wall's light a little: measured 0.15 %)
    dark = d_ref.sum(axis=1) == 0
    assert np.abs(d_got[dark].sum(axis=1)).sum() < 5e-3 * d_ref.sum()
    # spot 0 (phi = 0) lies in the occluding wall's plane: no hidden light at all
    assert not got[0].any()


BOX = Scene(
    walls=(
        Wall((-1.5, 0.0), (-1.5, 2.5), 2.5),
        Wall((-1.5, 2.5), (1.5, 2.5), 2.5),
        Wall((1.5, 2.5), (1.5, 0.0), 2.5),
    ),
    ceiling=Ceiling(2.5),
    name="box",
)


@pytest.mark.render
@pytest.mark.slow
def test_more_bounces_add_light_only_after_the_first_return(mitransient):
    """Same seed, 1 vs 2 bounces: the second bounce adds light, never negative, never early.

    Common random numbers make the single-bounce part of both renders identical, so the
    difference is exactly the two-bounce light. No path can be shorter than going out to
    the nearest surface and back (less the spot and detector offsets), so every order is
    zero before ``(2 R_min - r_spot - r_detector) / c``; nor can it be at the very start.
    """
    phi = default_spot_angles_rad(4)
    num_bins = 160  # 10.2 m of path
    common = dict(samples_per_spot=2**20, **NEAR)
    one, two = (
        mitransient.render_spot_histograms_mitransient(
            BOX,
            phi,
            0.0,
            BIN_S,
            num_bins,
            settings=mitransient.MitransientSettings(max_bounces=b, **common),
            rng=3,
        )
        for b in (1, 2)
    )
    extra = two - one
    assert extra.sum() > 0.02 * one.sum()  # white room: the second bounce is tens of %
    assert extra.min() >= -1e-6 * one.max()
    r_min = 1.5  # the side walls
    t_min = (2 * r_min - NEAR["spot_radius_m"] - NEAR["detector_xy_m"][1]) / SPEED_OF_LIGHT_M_PER_S
    early = int(math.floor(t_min / BIN_S))
    assert one[:, early + 1 :].sum() > 0
    assert not two[:, :early].any()
    # the single bounce itself agrees with erti's renderer (scale within 1 %)
    ref = render_spot_histograms(BOX, phi, 0.0, BIN_S, num_bins)
    assert abs(one[1:].sum() / ref[1:].sum() - 1.0) < 0.01


def _wall_patches(wall: Wall, size_m: float):
    """Midpoints (n, 3), unit normal (3,) and patch area (m^2) of a wall's grid."""
    p0, p1 = np.asarray(wall.p0, float), np.asarray(wall.p1, float)
    length = float(np.hypot(*(p1 - p0)))
    ns, nz = math.ceil(length / size_m), math.ceil(wall.height_m / size_m)
    s, z = np.meshgrid((np.arange(ns) + 0.5) / ns, (np.arange(nz) + 0.5) / nz, indexing="ij")
    pts = np.column_stack([p0 + s.ravel()[:, None] * (p1 - p0), wall.height_m * z.ravel()])
    t = (p1 - p0) / length
    return pts, np.array([-t[1], t[0], 0.0]), (length / ns) * (wall.height_m / nz)


def two_bounce_quadrature(walls, spot, detector, bin_s: float, num_bins: int, size_m=0.08):
    """Light of the paths spot -> wall A -> wall B -> detector, by a double patch sum.

    Radiometry written out independently of the renderer: a Lambertian emitter of unit
    radiance x area on the floor at ``spot`` (cosine z/d), two Lambertian reflections
    (reflectance/pi each, cosines in and out on the same face of a two-sided wall) and
    the irradiance at ``detector`` (cosine z/d); times pi, like the renderers' transients.
    No occluders between the walls (the caller's geometry guarantees it).
    """
    out = np.zeros(num_bins)
    patches = [(*_wall_patches(w, size_m), w.albedo) for w in walls]
    for ia, (a, na, da, ra) in enumerate(patches):
        for ib, (b, nb, db, rb) in enumerate(patches):
            if ia == ib:
                continue  # a flat wall does not light itself
            v_sa = spot - a
            d_sa = np.linalg.norm(v_sa, axis=1)
            in_a = v_sa @ na / d_sa
            v_ab = b[None, :, :] - a[:, None, :]
            d_ab = np.linalg.norm(v_ab, axis=2)
            out_a, in_b = (v_ab @ na) / d_ab, -(v_ab @ nb) / d_ab
            v_bd = detector - b
            d_bd = np.linalg.norm(v_bd, axis=1)
            out_b = v_bd @ nb / d_bd
            same_face = (np.sign(in_a)[:, None] == np.sign(out_a)) & (
                np.sign(in_b) == np.sign(out_b)[None, :]
            )
            w = (
                (a[:, 2] / d_sa * np.abs(in_a) / d_sa**2)[:, None]
                * (ra / np.pi)
                * np.abs(out_a * in_b)
                / d_ab**2
                * (rb / np.pi)
                * (np.abs(out_b) * b[:, 2] / d_bd / d_bd**2)[None, :]
                * (da * db)
                * same_face
            )
            path = d_sa[:, None] + d_ab + d_bd[None, :]
            idx = np.floor(path / (SPEED_OF_LIGHT_M_PER_S * bin_s)).astype(np.int64)
            keep = idx < num_bins
            out += np.bincount(idx[keep], weights=w[keep], minlength=num_bins)
    return np.pi * out


@pytest.mark.render
@pytest.mark.slow
def test_second_bounce_agrees_with_a_double_patch_sum(mitransient):
    """Two walls, black floor and occluder: render(2) - render(1) is the A <-> B light.

    Reference: :func:`two_bounce_quadrature` (8 cm patches; 4 cm changes its total by
    0.09 %). Asserted: total within 3 %, relative L1 of the shape (after matching the
    total) below 8 % (measured at 2^21 paths: total ratio 1.005, L1 0.033).
    """
    walls = (Wall((-1.0, 2.0), (1.0, 2.0), 2.0), Wall((-1.5, 0.5), (-1.5, 2.5), 2.0))
    r = NEAR["spot_radius_m"]
    spot = np.array([-r, 0.0, 1e-4])  # phi = -pi: the spot sees the whole hidden half-space
    detector = np.array([*NEAR["detector_xy_m"], 1e-4])
    num_bins = 200
    ref = two_bounce_quadrature(walls, spot, detector, BIN_S, num_bins)
    common = dict(samples_per_spot=2**21, floor_albedo=0.0, occluder_albedo=0.0, **NEAR)
    one, two = (
        mitransient.render_spot_histograms_mitransient(
            Scene(walls=walls),
            np.array([-np.pi]),
            0.0,
            BIN_S,
            num_bins,
            settings=mitransient.MitransientSettings(max_bounces=b, **common),
            rng=1,
        )[0]
        for b in (1, 2)
    )
    extra = two - one
    ratio = extra.sum() / ref.sum()
    l1 = np.abs(extra / ratio - ref).sum() / ref.sum()
    assert abs(ratio - 1.0) < 0.03, ratio
    assert l1 < 0.08, l1


@pytest.mark.render
def test_simulate_gives_the_builtin_measurement_layout(mitransient):
    """Same time axis, dwell, IRF and spot angles as erti.simulate; seeded; spot 0 flat."""
    acq = Acquisition(num_spots=3, num_bins=120, bin_width_s=BIN_S, dwell_s=10.0)
    settings = mitransient.MitransientSettings(max_bounces=2, samples_per_spot=2**16)
    a = mitransient.simulate_mitransient(BOX, acq, rng=7, settings=settings)
    b = mitransient.simulate_mitransient(BOX, acq, rng=7, settings=settings)
    c = mitransient.simulate_mitransient(BOX, acq, rng=8, settings=settings)
    ref = simulate(BOX, acq, rng=7)
    np.testing.assert_array_equal(a.counts, b.counts)
    assert not np.array_equal(a.counts, c.counts)
    assert a.counts.shape == ref.counts.shape == (3, 120)
    for key in ("bin_width_s", "dwell_s", "first_bin_s"):
        assert getattr(a, key) == getattr(ref, key)
    np.testing.assert_array_equal(a.irf, ref.irf)
    np.testing.assert_array_equal(a.spot_angles_rad, ref.spot_angles_rad)
    assert a.truth == BOX and "mitransient" in a.provenance.notes
    # spot 0 sees no hidden light: Poisson with mean dwell * (visible + background)
    flat = acq.dwell_s * (acq.visible_counts_per_bin_per_s + acq.background_counts_per_bin_per_s)
    z = (a.counts[0].sum() - flat * acq.num_bins) / math.sqrt(flat * acq.num_bins)
    assert abs(z) < 5
    assert a.counts[2].sum() > a.counts[0].sum() + 10 * math.sqrt(flat * acq.num_bins)


@pytest.mark.render
def test_cli_renderer_option(mitransient, tmp_path, capsys):
    scene_file = tmp_path / "wall.yaml"
    scene_file.write_text(
        "walls:\n  - {p0: [-1.0, 1.5], p1: [1.5, 2.0], height_m: 2.0}\n"
        "acquisition: {num_spots: 3, num_bins: 100, bin_width_s: 1.28e-10}\n"
    )
    out = tmp_path / "wall.h5"
    argv = ["simulate", str(scene_file), "-o", str(out), "--seed", "2"]
    assert main([*argv, "--renderer", "mitransient"]) == 0
    assert out.is_file() and "SNR" in capsys.readouterr().out
    from erti.io.read import read_measurement

    back = read_measurement(out)
    assert back.counts.shape == (3, 100) and "mitransient" in back.provenance.notes


def test_missing_extra_is_one_line_error(monkeypatch, tmp_path, capsys):
    import erti.render_mitransient as rm

    rm._mitsuba.cache_clear()
    monkeypatch.setitem(sys.modules, "mitsuba", None)  # import mitsuba -> ImportError
    monkeypatch.setenv("DRJIT_LIBLLVM_PATH", os.environ.get("DRJIT_LIBLLVM_PATH", "unused"))
    try:
        with pytest.raises(ErtiError, match=r"install erti\[render\]"):
            rm.render_spot_histograms_mitransient(ONE_WALL, np.array([0.0, -1.0]), 0.0, BIN_S, 10)
        out = tmp_path / "x.h5"
        assert main(["simulate", "empty_room", "-o", str(out), "--renderer", "mitransient"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("erti: error: ") and "erti[render]" in err[0]
        assert not out.exists()
    finally:
        rm._mitsuba.cache_clear()


def test_bad_settings_and_albedos_are_errors():
    from erti.render_mitransient import MitransientSettings, render_spot_histograms_mitransient

    with pytest.raises(ErtiError, match="max_bounces"):
        MitransientSettings(max_bounces=0)
    with pytest.raises(ErtiError, match="floor_albedo"):
        MitransientSettings(floor_albedo=1.5)
    with pytest.raises(ErtiError, match="detector_xy_m"):
        MitransientSettings(detector_xy_m=(0.0, -0.01))
    bright = Scene(walls=(Wall((-1.0, 1.0), (1.0, 1.0), 2.0, albedo=2.0),))
    with pytest.raises(ErtiError, match=r"walls\[0\]\.albedo"):
        render_spot_histograms_mitransient(bright, np.array([0.0, -1.0]), 0.0, BIN_S, 10)
    with pytest.raises(ErtiError, match="spot_angles_rad"):
        render_spot_histograms_mitransient(ONE_WALL, np.array([-1.0, 0.0]), 0.0, BIN_S, 10)
