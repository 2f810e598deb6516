"""Numba helpers of the moves' kernels: proposal densities (sums over many facets)."""

from __future__ import annotations

import math

import numba
import numpy as np

from erti.inference.prior import _carry_orientation, _normal_logpdf, mark_parent_mean

__all__ = [
    "birth_marks_mean_std",
    "copy_wedge",
    "dilate_log_density",
    "erodable_count",
    "erodable_index",
    "locate",
    "draw_cell",
    "log_q_birth",
    "pick_facet",
    "total_facets",
]


@numba.njit(cache=True)
def _has_adjacent(F, n, k, t, D):
    L = n.shape[0]
    for src in (k - 1, k + 1):
        if src < 0 or src >= L:
            continue
        for j in range(n[src]):
            if abs(F[src, j, 0] - t) <= D:
                return True
    return False


@numba.njit(cache=True)
def erodable_count(F, n, D):
    """Number of facets with a facet in an adjacent wedge within ``D`` cells."""
    c = 0
    for k in range(n.shape[0]):
        for i in range(n[k]):
            if _has_adjacent(F, n, k, F[k, i, 0], D):
                c += 1
    return c


@numba.njit(cache=True)
def erodable_index(F, n, D, r):
    """The ``r``-th erodable facet (in wedge-major order) as ``(wedge, row)``."""
    c = 0
    for k in range(n.shape[0]):
        for i in range(n[k]):
            if _has_adjacent(F, n, k, F[k, i, 0], D):
                if c == r:
                    return k, i
                c += 1
    return -1, -1


@numba.njit(cache=True)
def dilate_log_density(F, n, kp, row, D, sd, bisectors, phi_max):
    """Log probability density that a dilate move from ``(F, n)`` creates ``row`` in wedge ``kp``.

    Sum over every possible parent ``p`` (a facet of wedge ``kp - 1`` or ``kp + 1`` within
    ``D`` cells of the new range) of
    ``(1/N) (1/sides(p)) (1/(2D+1)) prod_c N(row_c | parent mark_c, sd_c)``, with the
    parent's orientation carried to wedge ``kp``'s bisector. ``-inf`` if no parent.
    """
    L = n.shape[0]
    N = 0
    for k in range(L):
        N += n[k]
    if N == 0:
        return -math.inf
    # log-sum-exp over the possible parents, two passes for numerical safety
    best = -math.inf
    for src in (kp - 1, kp + 1):
        if src < 0 or src >= L:
            continue
        for j in range(n[src]):
            if abs(F[src, j, 0] - row[0]) > D:
                continue
            lp = _parent_logp(F, n, src, j, kp, row, sd, bisectors, phi_max, L, D, N)
            if lp > best:
                best = lp
    if best == -math.inf:
        return -math.inf
    total = 0.0
    for src in (kp - 1, kp + 1):
        if src < 0 or src >= L:
            continue
        for j in range(n[src]):
            if abs(F[src, j, 0] - row[0]) > D:
                continue
            lp = _parent_logp(F, n, src, j, kp, row, sd, bisectors, phi_max, L, D, N)
            total += math.exp(lp - best)
    return best + math.log(total)


@numba.njit(cache=True)
def _parent_logp(F, n, src, j, kp, row, sd, bisectors, phi_max, L, D, N):
    sides = 0
    if src - 1 >= 0:
        sides += 1
    if src + 1 < L:
        sides += 1
    lp = _normal_logpdf(row[1], F[src, j, 1], sd[0])
    lp += _normal_logpdf(row[2], F[src, j, 2], sd[1])
    o_mean = _carry_orientation(F[src, j, 3], bisectors[src], bisectors[kp], phi_max)
    lp += _normal_logpdf(row[3], o_mean, sd[2])
    return lp - math.log(N * sides * (2 * D + 1))


@numba.njit(cache=True)
def locate(n, r):
    """Wedge and row of the ``r``-th facet in wedge-major order."""
    k = 0
    while r >= n[k]:
        r -= n[k]
        k += 1
    return k, r


@numba.njit(cache=True)
def total_facets(n):
    """Total number of facets of the counts ``n``."""
    s = 0
    for k in range(n.shape[0]):
        s += n[k]
    return s


@numba.njit(cache=True)
def pick_facet(n, rng):
    """A facet drawn uniformly among all ``N``: ``(wedge, row)``, or ``(-1, -1)`` if none."""
    N = total_facets(n)
    if N == 0:
        return -1, -1
    return locate(n, rng.integers(0, N))


@numba.njit(cache=True)
def copy_wedge(F, n, k, out):
    """Copy wedge ``k``'s ``n[k]`` facet rows into ``out``."""
    for j in range(n[k]):
        out[j] = F[k, j]


@numba.njit(cache=True)
def draw_cell(cdf, u):
    """The cell where the cumulative distribution ``cdf`` first exceeds ``u`` (clamped)."""
    t = np.searchsorted(cdf, u, side="right")
    return min(t, cdf.shape[0] - 1)


@numba.njit(cache=True)
def birth_marks_mean_std(F, n, k, t, p, buf, mean, std):
    """Mean and std of a newborn facet's marks at cell ``t`` of wedge ``k`` (prior g)."""
    cnt = mark_parent_mean(F, n, F[0], 0, -10, k, t, p, buf)
    for c in range(3):
        if cnt > 0:
            mean[c] = buf[c]
            std[c] = p.mark_step_std[c]
        else:
            mean[c] = p.mark_mean[c]
            std[c] = p.mark_std[c]


@numba.njit(cache=True)
def log_q_birth(F, n, k, row, p, log_candidates, buf, mean, std):
    """log[(1/L) q_k(t) g(m | parents)] of a birth of ``row`` in wedge ``k``."""
    birth_marks_mean_std(F, n, k, row[0], p, buf, mean, std)
    lg = 0.0
    for c in range(3):
        lg += _normal_logpdf(row[1 + c], mean[c], std[c])
    return -math.log(n.shape[0]) + log_candidates[k, int(row[0])] + lg
