"""Which facets the nearer ones hide entirely (:func:`erti.forward.hidden_facets`).

Checked against two independent computations: ray casting of the true geometry on a
dense grid of each facet's points (for facets that do not cross inside the wedge, where
the model's occlusion (M6) is exact), and the model's own transient (a hidden facet
adds exactly nothing to it; :func:`erti.forward.facet_light`).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from erti.errors import ErtiError
from erti.forward import facet_light, hidden_facets


def _ray_cast_hidden(facets: np.ndarray, g: float, grid: int = 161) -> np.ndarray:
    """Hidden facets by casting rays from the origin to a grid of each facet's points.

    A point of facet ``j`` at azimuth ``delta`` (in the wedge) and height ``z`` lies at
    ``rho = v_j / cos(delta - phi_j)`` along the floor; facet ``i`` hides it if the ray
    crosses ``i``'s plane before the point (``p . n_i > v_i``) below ``i``'s top edge
    (``z v_i / (p . n_i) < eta_i``).
    """
    v = np.where(
        np.abs(facets[:, 3]) > g, facets[:, 0] * np.cos(np.abs(facets[:, 3]) - g), facets[:, 0]
    )
    delta = np.linspace(-g, g, grid)[1:-1, None]
    out = np.zeros(len(facets), bool)
    for j, (_, eta, _, phi) in enumerate(facets):
        z = np.linspace(0.0, eta, grid)[None, 1:-1]
        rho = v[j] / np.cos(delta - phi)
        covered = np.zeros((delta.size, z.size), bool)
        for i, (_, eta_i, _, phi_i) in enumerate(facets):
            if i == j:
                continue
            pn = rho * np.cos(delta - phi_i)
            covered |= (pn > v[i]) & (z * v[i] / pn < eta_i)
        out[j] = covered.all()
    return out


def _crossing(facets: np.ndarray, g: float) -> bool:
    """Whether two facets' planes cross inside the wedge (where M6 is not exact)."""
    delta = np.linspace(-g, g, 401)
    v = np.where(
        np.abs(facets[:, 3]) > g, facets[:, 0] * np.cos(np.abs(facets[:, 3]) - g), facets[:, 0]
    )
    rho = v[:, None] / np.cos(delta[None, :] - facets[:, 3:4])
    order = np.argsort(facets[:, 0])
    diff = np.diff(rho[order], axis=0)
    return bool(np.any(diff <= 0))


def _random_wedge(rng: np.random.Generator):
    g = float(rng.uniform(0.02, 0.1))
    n = int(rng.integers(2, 5))
    facets = np.column_stack(
        [
            rng.uniform(0.8, 4.0, n),
            rng.uniform(0.1, 3.0, n),
            rng.uniform(0.1, 1.0, n),
            rng.uniform(-1.0, 1.0, n) * (0.5 * math.pi - g - 0.05),
        ]
    )
    return facets, g


def test_a_taller_nearer_wall_hides_a_farther_one_exactly_below_its_sight_line():
    # Fronto-parallel: the near wall (distance r1, height h1) hides every point of the far
    # wall (r2) below h1 r2 / r1, so the far wall is hidden iff h2 <= h1 r2 / r1.
    g = 0.05
    r1, h1, r2 = 1.0, 1.0, 2.0
    for h2, hidden in ((1.9, True), (1.99, True), (2.01, False), (2.5, False)):
        flags = hidden_facets([[r1, h1, 0.5, 0.0], [r2, h2, 0.5, 0.0]], g)
        assert list(flags) == [False, hidden], h2


def test_the_nearest_facet_is_never_hidden_and_order_does_not_matter():
    g = 0.05
    rows = np.array([[2.0, 1.0, 0.5, 0.0], [1.0, 3.0, 0.5, 0.0], [3.0, 2.5, 0.5, 0.3]])
    flags = hidden_facets(rows, g)
    assert list(flags) == [True, False, True]
    assert list(hidden_facets(rows[::-1], g)) == [True, False, True]
    assert not hidden_facets(rows[1:2], g).any()
    assert hidden_facets(np.zeros((0, 4)), g).shape == (0,)


def test_agrees_with_ray_casting_where_the_facets_do_not_cross():
    rng = np.random.default_rng(3)
    checked = hidden = 0
    while checked < 400:
        facets, g = _random_wedge(rng)
        if _crossing(facets, g):
            continue
        expected = _ray_cast_hidden(facets, g)
        got = hidden_facets(facets, g)
        # a grid point can miss a sliver thinner than the grid: only where the ray cast
        # says hidden and the predicate says visible; such slivers are checked below
        # against the model's own light instead
        assert not np.any(got & ~expected), (facets, g, got, expected)
        for j in np.flatnonzero(~got & expected):
            assert facet_light(facets, int(j), None, g, 0.0, 64e-12, 600).own < 1e-3
        checked += len(facets)
        hidden += int(got.sum())
    assert hidden > 50  # the comparison saw both kinds


def test_a_hidden_facet_adds_no_light_and_a_visible_one_adds_some():
    rng = np.random.default_rng(4)
    seen = {True: 0, False: 0}
    for _ in range(300):
        facets, g = _random_wedge(rng)
        if _crossing(facets, g):
            continue
        for j, is_hidden in enumerate(hidden_facets(facets, g)):
            light = facet_light(facets, j, None, g, 0.0, 64e-12, 600)
            assert (light.own == 0.0) == bool(is_hidden), (facets, g, j, light)
            seen[bool(is_hidden)] += 1
    assert min(seen.values()) > 50, seen


def test_bad_facets_are_refused_in_one_line():
    with pytest.raises(ErtiError, match="height_m must be > 0"):
        hidden_facets([[1.0, -1.0, 0.5, 0.0]], 0.05)
