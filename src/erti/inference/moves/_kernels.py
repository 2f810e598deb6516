"""Numba helpers for the moves' proposal densities (sums over many facets)."""

from __future__ import annotations

import math

import numba
import numpy as np

from erti.inference.prior import _carry_orientation, _normal_logpdf, mark_parent_mean

__all__ = [
    "KINDS",
    "birth_death_kernel",
    "ceiling_kernel",
    "dilate_erode_kernel",
    "dilate_log_density",
    "erodable_count",
    "erodable_index",
    "locate",
    "mark_kernel",
    "shift_kernel",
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


# --- proposal kernels -------------------------------------------------------------------
# Each returns (wedge, m, log_ratio, kind): the wedge whose facets change (-1: ceiling,
# -2: the move does not apply), the new number of rows of that wedge (written to
# ``out[:m]``), the log proposal ratio including the Jacobian, and a kind code (KINDS).

KINDS = (
    "birth",
    "death",
    "dilate",
    "erode",
    "shift",
    "albedo",
    "height",
    "orientation",
    "flip",
    "ceiling",
)
NOT_APPLICABLE = -2


@numba.njit(cache=True)
def locate(n, r):
    """Wedge and row of the ``r``-th facet in wedge-major order."""
    k = 0
    while r >= n[k]:
        r -= n[k]
        k += 1
    return k, r


@numba.njit(cache=True)
def _total(n):
    s = 0
    for k in range(n.shape[0]):
        s += n[k]
    return s


@numba.njit(cache=True)
def _birth_marks_mean_std(F, n, k, t, p, buf, mean, std):
    cnt = mark_parent_mean(F, n, F[0], 0, -10, k, t, p, buf)
    for c in range(3):
        if cnt > 0:
            mean[c] = buf[c]
            std[c] = p.mark_step_std[c]
        else:
            mean[c] = p.mark_mean[c]
            std[c] = p.mark_std[c]


@numba.njit(cache=True)
def _log_q_birth(F, n, k, row, p, log_candidates, buf, mean, std):
    """log[(1/L) q_k(t) g(m | parents)] of a birth of ``row`` in wedge ``k``."""
    _birth_marks_mean_std(F, n, k, row[0], p, buf, mean, std)
    lg = 0.0
    for c in range(3):
        lg += _normal_logpdf(row[1 + c], mean[c], std[c])
    return -math.log(n.shape[0]) + log_candidates[k, int(row[0])] + lg


@numba.njit(cache=True)
def birth_death_kernel(F, n, p, log_candidates, cdf, rng, out, buf, mean, std):
    """Birth (prob 1/2) or death (1/2); see :mod:`erti.inference.moves.birth_death`."""
    L = n.shape[0]
    N = _total(n)
    G = cdf.shape[1]
    if rng.random() < 0.5:
        k = rng.integers(0, L)
        t = np.searchsorted(cdf[k], rng.random(), side="right")
        if t > G - 1:
            t = G - 1
        _birth_marks_mean_std(F, n, k, float(t), p, buf, mean, std)
        for i in range(n[k]):
            out[i] = F[k, i]
        m = n[k]
        out[m, 0] = float(t)
        for c in range(3):
            out[m, 1 + c] = mean[c] + std[c] * rng.standard_normal()
        lr = -math.log(N + 1) - _log_q_birth(F, n, k, out[m], p, log_candidates, buf, mean, std)
        return k, m + 1, lr, 0
    if N == 0:
        return NOT_APPLICABLE, 0, 0.0, 1
    k, i = locate(n, rng.integers(0, N))
    lr = _log_q_birth(F, n, k, F[k, i], p, log_candidates, buf, mean, std) + math.log(N)
    m = 0
    for j in range(n[k]):
        if j != i:
            out[m] = F[k, j]
            m += 1
    return k, m, lr, 1


@numba.njit(cache=True)
def dilate_erode_kernel(F, n, p, D, sd, G, rng, out, tmpF, tmpn):
    """Dilate (1/2) or erode (1/2); see :mod:`erti.inference.moves.dilate_erode`."""
    L = n.shape[0]
    N = _total(n)
    if L < 2 or N == 0:
        return NOT_APPLICABLE, 0, 0.0, 2
    if rng.random() < 0.5:
        kp, ip = locate(n, rng.integers(0, N))
        if kp == 0:
            k = 1
        elif kp == L - 1:
            k = L - 2
        else:
            k = kp - 1 if rng.random() < 0.5 else kp + 1
        t = F[kp, ip, 0] + float(rng.integers(-D, D + 1))
        if t < 0 or t > G - 1:
            return NOT_APPLICABLE, 0, 0.0, 2
        for i in range(n[k]):
            out[i] = F[k, i]
        m = n[k]
        if m >= F.shape[1]:
            return NOT_APPLICABLE, 0, 0.0, 2
        o_mean = _carry_orientation(
            F[kp, ip, 3], p.bisectors_rad[kp], p.bisectors_rad[k], p.orientation_max_rad
        )
        out[m, 0] = t
        out[m, 1] = F[kp, ip, 1] + sd[0] * rng.standard_normal()
        out[m, 2] = F[kp, ip, 2] + sd[1] * rng.standard_normal()
        out[m, 3] = o_mean + sd[2] * rng.standard_normal()
        log_q = dilate_log_density(F, n, k, out[m], D, sd, p.bisectors_rad, p.orientation_max_rad)
        tmpF[:] = F
        tmpn[:] = n
        tmpF[k, m] = out[m]
        tmpn[k] = m + 1
        e_new = erodable_count(tmpF, tmpn, D)
        return k, m + 1, -math.log(e_new) - log_q, 2
    E = erodable_count(F, n, D)
    if E == 0:
        return NOT_APPLICABLE, 0, 0.0, 3
    k, i = erodable_index(F, n, D, rng.integers(0, E))
    tmpF[:] = F
    tmpn[:] = n
    m = 0
    for j in range(n[k]):
        if j != i:
            out[m] = F[k, j]
            tmpF[k, m] = F[k, j]
            m += 1
    tmpn[k] = m
    log_q = dilate_log_density(
        tmpF, tmpn, k, F[k, i], D, sd, p.bisectors_rad, p.orientation_max_rad
    )
    return k, m, log_q + math.log(E), 3


@numba.njit(cache=True)
def shift_kernel(F, n, std_cells, G, rng, out):
    """Shift one facet's range cell by round(N(0, std)) (0 -> +-1); symmetric."""
    N = _total(n)
    if N == 0:
        return NOT_APPLICABLE, 0, 0.0, 4
    k, i = locate(n, rng.integers(0, N))
    step = float(np.rint(std_cells * rng.standard_normal()))
    if step == 0.0:
        step = 1.0 if rng.random() < 0.5 else -1.0
    t = F[k, i, 0] + step
    if t < 0 or t > G - 1:
        return NOT_APPLICABLE, 0, 0.0, 4
    for j in range(n[k]):
        out[j] = F[k, j]
    out[i, 0] = t
    return k, n[k], 0.0, 4


@numba.njit(cache=True)
def mark_kernel(F, n, step, flip, rng, out):
    """Random walk of one mark of one facet, or (prob ``flip``) an orientation sign flip."""
    N = _total(n)
    if N == 0:
        return NOT_APPLICABLE, 0, 0.0, 5
    k, i = locate(n, rng.integers(0, N))
    for j in range(n[k]):
        out[j] = F[k, j]
    if rng.random() < flip:
        out[i, 3] = -out[i, 3]
        return k, n[k], 0.0, 8
    c = 1 + rng.integers(0, 3)
    out[i, c] += step * rng.standard_normal()
    return k, n[k], 0.0, 4 + c


@numba.njit(cache=True)
def ceiling_kernel(height_m, albedo, step, rng, out):
    """Log-space random walk of the ceiling; writes ``out[0, :2]``; Jacobian in the ratio."""
    dh = step * rng.standard_normal()
    da = step * rng.standard_normal()
    out[0, 0] = height_m * math.exp(dh)
    out[0, 1] = albedo * math.exp(da)
    return -1, 0, dh + da, 9
