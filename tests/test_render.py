"""Brute-force renderer: analytic cases derived independently, occlusion, convergence."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import dblquad

from erti.constants import SPEED_OF_LIGHT_M_PER_S
from erti.errors import ErtiError
from erti.irf import gaussian_irf
from erti.measurement import default_spot_angles_rad
from erti.render import (
    apply_irf,
    render_azimuth_range,
    render_spot_histograms,
    render_wedges,
)
from erti.scene import Ceiling, Cylinder, Scene, Wall
from erti.simulate import load_scene

BIN_S = 16e-12
BIN_M = 0.5 * SPEED_OF_LIGHT_M_PER_S * BIN_S  # range width of one bin (m)


def total(scene: Scene, num_bins: int = 2500, **kw) -> float:
    """Whole-half-plane transient summed over a window that holds the whole scene."""
    return float(render_azimuth_range(scene, 0.0, np.pi, 0.0, BIN_S, num_bins, **kw).sum())


def fronto_integral(depth_m, x0, x1, z0, z1, albedo=1.0):
    """Integral of eq. (3.1) over a rectangle of the plane y = depth: cos_s = y / R."""

    def f(z, x):
        r2 = x * x + depth_m * depth_m + z * z
        return albedo * depth_m**2 * z**2 / r2**4

    val, _ = dblquad(f, x0, x1, z0, z1, epsabs=0, epsrel=1e-10)
    return val


def test_fronto_parallel_rectangle_total_matches_quadrature():
    wall = Wall(p0=(-0.4, 1.5), p1=(1.2, 1.5), height_m=1.0, albedo=0.7)
    got = total(Scene(walls=(wall,)))
    want = fronto_integral(1.5, -0.4, 1.2, 0.0, 1.0, albedo=0.7)
    assert got == pytest.approx(want, rel=3e-4)


def test_slanted_wall_total_matches_quadrature():
    # a wall at 30 deg to the x axis; integrate eq. (3.1) along its foot and height
    p0, p1 = np.array([-0.5, 1.0]), np.array([1.0, 1.0 + 1.5 * math.tan(math.radians(30))])
    e = p1 - p0
    length = float(np.hypot(*e))
    n = np.array([-e[1], e[0]]) / length

    def f(z, s):
        p = p0 + s / length * e
        r2 = p @ p + z * z
        cos_s = abs(p @ n) / math.sqrt(r2)
        return cos_s**2 * z**2 / r2**3

    want, _ = dblquad(f, 0.0, length, 0.0, 1.3, epsrel=1e-10)
    got = total(Scene(walls=(Wall(tuple(p0), tuple(p1), 1.3),)))
    assert got == pytest.approx(want, rel=3e-4)


def test_response_starts_at_the_nearest_range():
    depth = 1.5
    h = render_azimuth_range(
        Scene(walls=(Wall((-1.0, depth), (1.0, depth), 1.0),)), 0.0, np.pi, 0.0, BIN_S, 1500
    )
    first = np.flatnonzero(h > 1e-6 * h.max())[0]
    assert first == pytest.approx(depth / BIN_M, abs=2)
    last = np.flatnonzero(h > 0)[-1]
    assert last == pytest.approx(math.sqrt(depth**2 + 1 + 1) / BIN_M, abs=3)


def test_ceiling_sector_per_bin_matches_derivation():
    # Ceiling at z over a sector: dA = r dr dtheta, cos_s = z/R, R dR = r dr, so the
    # shell [R1, R2] holds dtheta * z^4 * int R^-7 dR = dtheta z^4 (R1^-6 - R2^-6) / 6.
    zc, lo, hi, num_bins = 2.5, 0.6, 1.4, 2000
    got = render_azimuth_range(
        Scene(ceiling=Ceiling(height_m=zc, albedo=0.5)), lo, hi, 0.0, BIN_S, num_bins
    )
    edges = np.maximum(np.arange(num_bins + 1) * BIN_M, zc)
    want = 0.5 * (hi - lo) * zc**4 * (edges[:-1] ** -6.0 - edges[1:] ** -6.0) / 6
    assert got.sum() == pytest.approx(want.sum(), rel=1e-4)
    assert np.abs(got - want).sum() / want.sum() < 2e-3
    assert got[: int(zc / BIN_M) - 1].sum() == 0.0


def test_wall_hidden_behind_taller_nearer_wall_gives_nothing():
    front = Wall((-2.0, 1.0), (2.0, 1.0), 2.0)
    back = Wall((-0.5, 2.5), (0.5, 2.5), 1.0)
    both = render_azimuth_range(Scene(walls=(front, back)), 0.0, np.pi, 0.0, BIN_S, 2500)
    alone = render_azimuth_range(Scene(walls=(front,)), 0.0, np.pi, 0.0, BIN_S, 2500)
    np.testing.assert_allclose(both, alone, rtol=1e-12, atol=0)
    assert total(Scene(walls=(back,))) > 5e-3 * alone.sum()  # negative control: not dark


def test_lower_front_wall_hides_only_the_lower_part_of_the_back_wall():
    # the shadow plane over a 0.43 m wall at y = 1 meets y = 2 at z = 0.86 m
    front = Wall((-2.0, 1.0), (2.0, 1.0), 0.43)
    back = Wall((-0.3, 2.0), (0.3, 2.0), 1.93)
    kw = {"patch_size_m": 0.005}
    extra = total(Scene(walls=(front, back)), **kw) - total(Scene(walls=(front,)), **kw)
    want = fronto_integral(2.0, -0.3, 0.3, 0.86, 1.93)
    assert extra == pytest.approx(want, rel=3e-3)
    assert total(Scene(walls=(back,)), **kw) > 1.1 * want  # the shadow removed something


def cylinder_integral(cyl: Cylinder, both_sides: bool = False) -> float:
    cx, cy = cyl.center

    def f(z, psi):
        nx, ny = math.cos(psi), math.sin(psi)
        x, y = cx + cyl.radius_m * nx, cy + cyl.radius_m * ny
        r2 = x * x + y * y + z * z
        cos_s = -(x * nx + y * ny) / math.sqrt(r2)
        cos_s = abs(cos_s) if both_sides else max(cos_s, 0.0)
        return cyl.albedo * cos_s**2 * z**2 / r2**3 * cyl.radius_m

    val, _ = dblquad(f, 0.0, 2 * math.pi, 0.0, cyl.height_m, epsrel=1e-9)
    return val


def test_cylinder_front_only_matches_quadrature():
    cyl = Cylinder(center=(0.4, 1.5), radius_m=0.25, height_m=1.2, albedo=0.9)
    got = total(Scene(cylinders=(cyl,)))
    want = cylinder_integral(cyl)
    assert got == pytest.approx(want, rel=5e-4)
    # negative control: counting the back as well would be visibly larger
    assert cylinder_integral(cyl, both_sides=True) > 1.05 * want


def test_cylinder_casts_its_shadow_on_a_wall():
    # tall cylinder at distance 1.5, radius 0.3: shadow sector asin(0.2) about the y axis,
    # on the wall y = 3 the hidden strip is |x| < 3 tan(asin(0.2)), full height
    cyl = Cylinder(center=(0.0, 1.5), radius_m=0.3, height_m=2.0)
    wall = Wall((-1.0, 3.0), (1.0, 3.0), 1.0)
    kw = {"patch_size_m": 0.005}
    extra = total(Scene(walls=(wall,), cylinders=(cyl,)), **kw) - total(
        Scene(cylinders=(cyl,)), **kw
    )
    xs = 3.0 * math.tan(math.asin(0.2))
    want = 2 * fronto_integral(3.0, xs, 1.0, 0.0, 1.0)
    assert extra == pytest.approx(want, rel=3e-3)


def test_ceiling_hides_what_stands_above_it():
    tall = Wall((-1.0, 2.0), (1.0, 2.0), 5.0)
    clipped = Wall((-1.0, 2.0), (1.0, 2.0), 2.5)
    ceiling = Ceiling(height_m=2.5)
    a = total(Scene(walls=(tall,), ceiling=ceiling), num_bins=4000)
    b = total(Scene(walls=(clipped,), ceiling=ceiling), num_bins=4000)
    assert a == pytest.approx(b, rel=1e-12)


def test_spot_histograms_difference_into_wedges():
    scene, _ = load_scene("cylinder")
    phi = default_spot_angles_rad(9)
    spots = render_spot_histograms(scene, phi, 0.0, BIN_S, 2000, patch_size_m=0.02)
    edges = np.stack([phi[1:] + np.pi, phi[:-1] + np.pi], axis=1)
    wedges = render_wedges(scene, edges, 0.0, BIN_S, 2000, patch_size_m=0.02)
    assert np.all(spots[0] == 0)  # spot 0 (phi = 0) sees no hidden azimuth
    np.testing.assert_allclose(np.diff(spots, axis=0), wedges, rtol=1e-9, atol=1e-15)
    # the wedges partition the union: compare with one render of the whole span
    union = render_azimuth_range(scene, edges[-1, 0], np.pi, 0.0, BIN_S, 2000, patch_size_m=0.02)
    assert wedges.sum() == pytest.approx(union.sum(), rel=1e-3)


def test_convergence_halving_the_patch_size():
    scene, acq = load_scene("staircase")
    phi = default_spot_angles_rad(acq.num_spots, acq.spot_span_rad)
    args = (scene, phi, 0.0, acq.bin_width_s, acq.num_bins)
    coarse = np.diff(render_spot_histograms(*args), axis=0)  # default patch size
    fine = np.diff(render_spot_histograms(*args, patch_size_m=0.005), axis=0)
    rel_total = np.abs(coarse.sum(0) - fine.sum(0)).sum() / fine.sum()
    rel_wedge = np.abs(coarse - fine).sum(1) / fine.sum(1)
    assert rel_total < 1e-3
    assert np.median(rel_wedge) < 2e-3
    assert np.max(rel_wedge) < 5e-3


def test_jittered_patches_agree_with_midpoints():
    scene = Scene(walls=(Wall((-0.4, 1.5), (1.2, 1.5), 1.0),))
    a = total(scene)
    b = total(scene, rng=1)
    assert b == pytest.approx(a, rel=1e-3)
    assert b != a


def test_apply_irf_is_centred_and_keeps_the_total():
    irf = gaussian_irf(1.0e-10, 16e-12)
    x = np.zeros((2, 200))
    x[0, 100] = 1.0
    x[1, 50] = 2.0
    y = apply_irf(x, irf)
    half = irf.size // 2
    np.testing.assert_allclose(y[0, 100 - half : 101 + half], irf, atol=1e-15)
    assert y[1].sum() == pytest.approx(2.0)
    assert np.argmax(y[1]) == 50


def test_render_rejects_bad_wedges():
    scene = Scene(walls=(Wall((-1.0, 1.0), (1.0, 1.0), 1.0),))
    with pytest.raises(ErtiError, match="wedge_edges_rad"):
        render_wedges(scene, np.array([[1.0, 0.5]]), 0.0, BIN_S, 10)
    with pytest.raises(ErtiError, match="patch_size_m"):
        render_wedges(scene, np.array([[0.5, 1.0]]), 0.0, BIN_S, 10, patch_size_m=0.0)
