"""The prior: a marked spatial point process of facets over (wedge, range).

Facets live on a grid: wedge ``k`` in ``0..L-1`` and range cell ``t`` in ``0..G-1``
(range ``min_range_m + t * range_step_m``). Marks are transformed so that they are
unbounded: ``a = log albedo``, ``h = log height_m``, ``o`` with
``orientation_rad = orientation_max_rad * tanh(o)``.

The log prior of a configuration ``x`` (docs/inference.md, section 3, Prior) is

    log p(x) = n(x) log(beta)                                    Poisson reference
               - eta * A(x) / |B|                                area interaction
               + log 1[no two facets of a wedge closer than the hard core]
               + log 1[no facet hidden entirely by nearer ones]  (if visible_only)
               + sum_i log g(m_i | parents(i))                    marks

* ``A(x)`` is the number of grid cells covered by the union of the facets' boxes,
  each box spanning wedges ``k-1..k+1`` and cells ``t-w..t+w`` (clipped to the grid),
  and ``|B| = 3 (2w + 1)`` one box's cell count: a lone facet costs ``eta``, a facet
  whose box is covered by its neighbours' costs nothing (attraction).
* ``beta = facets_per_wedge / G``: the reference intensity per grid cell, so that the
  expected number of facets scales with the number of wedges.
* Marks follow a Gaussian Markov chain along the wedges (a directed chain, so the
  density is normalised for every configuration): the parents of facet ``i`` in wedge
  ``k`` are the facets of wedge ``k-1`` within ``neighbour`` cells of its range; with
  parents, each mark is Gaussian about their mean (std ``*_step_std``); without, about
  the isolated-facet mean (std ``*_std``). For the orientation each parent proposes
  the average of its own orientation carried to wedge ``k``'s bisector (a straight
  wall's normal keeps its absolute direction, ``phi' = phi_p + beta_{k-1} - beta_k``)
  and the orientation of the straight wall through the parent and the facet itself
  (from their ranges): walls' orientations follow the run of their ranges.

Because the mark density integrates to one for every configuration, the distribution
of the facet configuration itself is the point process above, and the mark marginals
follow by ancestral sampling along the wedges (used by the prior-recovery test).

All functions here are numba-compiled and take the configuration as a fixed-capacity
array ``F`` of shape (L, K, 4) with rows ``[t, a, h, o]`` and counts ``n`` (L,).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from erti.inference.transforms import clamp_orientation, o_from_orientation

__all__ = [
    "CeilingPrior",
    "PriorParams",
    "ceiling_log_prior",
    "full_log_prior",
    "gamma_logpdf",
    "local_log_prior",
    "mark_parent_mean",
]

_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


class PriorParams(NamedTuple):
    """Prior hyperparameters in grid units, as numba-friendly scalars and arrays.

    Attributes
    ----------
    log_beta : float
        Log reference intensity per (wedge, cell).
    eta_per_cell : float
        Area-interaction weight per covered cell, ``eta / |B|``.
    box_half_cells : int
        Box half extent ``w`` in cells.
    hard_core_cells : int
        Minimum separation of two facets in one wedge, in cells.
    neighbour_cells : int
        Parent window in cells.
    mark_mean : ndarray of shape (3,)
        Isolated-facet means of ``(a, h, o)``.
    mark_std : ndarray of shape (3,)
        Isolated-facet stds.
    mark_step_std : ndarray of shape (3,)
        Stds about the parents' mean.
    orientation_max_rad : float
    bisectors_rad : ndarray of shape (L,)
        Wedge bisector azimuths.
    num_cells : int
        ``G``.
    min_range_m, range_step_m : float
        The range grid (cell ``t`` at ``min_range_m + t * range_step_m``), for the
        orientation implied by neighbouring facets' ranges.
    visible_only : bool
        The visibility condition: no facet hidden entirely by nearer ones of its wedge
        (docs/inference.md, section 3). It needs the facets' physical geometry (heights
        capped by the ceiling, the model's half-angle), so it is evaluated with each
        wedge's likelihood (:func:`erti.inference.posterior.wedge_hidden`), not here.
    soft_core_cells : int
        The soft core's reach in cells: pairs of one wedge's facets closer than this
        cost ``soft_core_penalty`` each (a Strauss interaction; docs/inference.md,
        section 3).
    soft_core_penalty : float
        Nats per such pair; 0: no soft core.
    """

    log_beta: float
    eta_per_cell: float
    box_half_cells: int
    hard_core_cells: int
    neighbour_cells: int
    mark_mean: np.ndarray
    mark_std: np.ndarray
    mark_step_std: np.ndarray
    orientation_max_rad: float
    bisectors_rad: np.ndarray
    num_cells: int
    min_range_m: float
    range_step_m: float
    visible_only: bool = False
    soft_core_cells: int = 0
    soft_core_penalty: float = 0.0


@numba.njit(cache=True)
def _row_cover(F, n, Fk, nk, k, row, w, G, lo, hi):
    """Cells of ``row`` covered by the union of boxes of wedges ``row-1..row+1``.

    Wedge ``k``'s facets are taken from ``Fk[:nk]`` instead of ``F[k]``.
    ``lo``/``hi`` are scratch buffers.
    """
    L = n.shape[0]
    m = 0
    for src in range(row - 1, row + 2):
        if src < 0 or src >= L:
            continue
        cnt = nk if src == k else n[src]
        for i in range(cnt):
            t = Fk[i, 0] if src == k else F[src, i, 0]
            a = int(t) - w
            b = int(t) + w
            if a < 0:
                a = 0
            if b > G - 1:
                b = G - 1
            # insertion sort by lower end
            j = m
            while j > 0 and lo[j - 1] > a:
                lo[j] = lo[j - 1]
                hi[j] = hi[j - 1]
                j -= 1
            lo[j] = a
            hi[j] = b
            m += 1
    total = 0
    if m == 0:
        return 0
    cur_lo = lo[0]
    cur_hi = hi[0]
    for j in range(1, m):
        if lo[j] > cur_hi + 1:
            total += cur_hi - cur_lo + 1
            cur_lo = lo[j]
            cur_hi = hi[j]
        elif hi[j] > cur_hi:
            cur_hi = hi[j]
    total += cur_hi - cur_lo + 1
    return total


@numba.njit(cache=True)
def _carry_orientation(o_parent, from_bisector, to_bisector, phi_max):
    """Transformed orientation of a parent, carried to another wedge's bisector."""
    return o_from_orientation(phi_max * math.tanh(o_parent) + from_bisector - to_bisector, phi_max)


@numba.njit(cache=True)
def _implied_orientation(t_parent, t_child, b_parent, b_child, p):
    """Orientation (rad) in the child's wedge of the straight wall through both facets.

    The facets' nearest points are placed at their wedges' bisectors, ``P`` at
    ``(range_p, b_parent)`` and ``C`` at ``(range_c, b_child)``; the wall through them has the
    normal perpendicular to ``C - P`` pointing away from the origin, at azimuth ``psi``; the
    child's orientation is ``psi - b_child``, clamped (:func:`erti.inference.transforms.
    clamp_orientation`).
    """
    rp = p.min_range_m + t_parent * p.range_step_m
    rc = p.min_range_m + t_child * p.range_step_m
    px, py = rp * math.cos(b_parent), rp * math.sin(b_parent)
    cx, cy = rc * math.cos(b_child), rc * math.sin(b_child)
    tx, ty = cx - px, cy - py
    nx, ny = ty, -tx
    if nx * cx + ny * cy < 0.0:
        nx, ny = -nx, -ny
    phi = math.atan2(ny, nx) - b_child
    phi = (phi + math.pi) % (2.0 * math.pi) - math.pi
    return clamp_orientation(phi, p.orientation_max_rad)


@numba.njit(cache=True)
def mark_parent_mean(F, n, Fk, nk, k, wedge, t, p, out):
    """Mean marks of the parents of a facet at cell ``t`` in ``wedge``.

    Parents are the facets of ``wedge - 1`` within ``neighbour_cells`` (wedge ``k`` read
    from ``Fk``). Log albedo and log height: the parents' mean. Orientation: for each
    parent the average of (a) its own orientation carried to this wedge's bisector
    (same absolute normal) and (b) the orientation of the straight wall through the
    parent and this facet (:func:`_implied_orientation`), so that a wall's orientation
    follows the run of its ranges across wedges; then transformed, ``o = atanh(phi /
    phi_max)``, and averaged. Writes ``(a, h, o)`` into ``out``; returns the parent count.
    """
    if wedge == 0:
        return 0
    src = wedge - 1
    cnt = nk if src == k else n[src]
    bis = p.bisectors_rad
    phi_max = p.orientation_max_rad
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    num = 0
    for i in range(cnt):
        if src == k:
            tp = Fk[i, 0]
            a = Fk[i, 1]
            h = Fk[i, 2]
            o = Fk[i, 3]
        else:
            tp = F[src, i, 0]
            a = F[src, i, 1]
            h = F[src, i, 2]
            o = F[src, i, 3]
        if abs(tp - t) <= p.neighbour_cells:
            s0 += a
            s1 += h
            carried = phi_max * math.tanh(o) + bis[src] - bis[wedge]
            phi = 0.5 * (carried + _implied_orientation(tp, t, bis[src], bis[wedge], p))
            s2 += o_from_orientation(phi, phi_max)
            num += 1
    if num > 0:
        out[0] = s0 / num
        out[1] = s1 / num
        out[2] = s2 / num
    return num


@numba.njit(cache=True)
def _normal_logpdf(x, mu, sd):
    z = (x - mu) / sd
    return -0.5 * z * z - math.log(sd) - 0.9189385332046727


@numba.njit(cache=True)
def _wedge_mark_logp(F, n, Fk, nk, k, wedge, p, buf):
    """Sum over facets of ``wedge`` of log g(marks | parents in wedge - 1)."""
    cnt = nk if wedge == k else n[wedge]
    total = 0.0
    for i in range(cnt):
        if wedge == k:
            row = Fk[i]
        else:
            row = F[wedge, i]
        num = mark_parent_mean(F, n, Fk, nk, k, wedge, row[0], p, buf)
        for c in range(3):
            if num > 0:
                total += _normal_logpdf(row[1 + c], buf[c], p.mark_step_std[c])
            else:
                total += _normal_logpdf(row[1 + c], p.mark_mean[c], p.mark_std[c])
    return total


@numba.njit(cache=True)
def _core_log_prior(Fk, nk, p):
    """One wedge's hard and soft core: ``-inf`` if two of its facets are closer than
    ``hard_core_cells``, else ``-soft_core_penalty`` times the pairs closer than
    ``soft_core_cells`` (a Strauss interaction; 0 without a soft core)."""
    pairs = 0
    for i in range(nk):
        for j in range(i + 1, nk):
            gap = abs(Fk[i, 0] - Fk[j, 0])
            if gap < p.hard_core_cells:
                return -np.inf
            if gap < p.soft_core_cells:
                pairs += 1
    return -p.soft_core_penalty * pairs


@numba.njit(cache=True)
def _local(F, n, Fk, nk, k, p, lo, hi, buf):
    core = _core_log_prior(Fk, nk, p)
    if core == -np.inf:
        return -np.inf
    G = p.num_cells
    for i in range(nk):
        if Fk[i, 0] < 0 or Fk[i, 0] > G - 1:
            return -np.inf
    L = n.shape[0]
    total = nk * p.log_beta + core  # core is -0.0 without a soft core: exact
    for row in range(k - 1, k + 2):
        if 0 <= row < L:
            total -= p.eta_per_cell * _row_cover(F, n, Fk, nk, k, row, p.box_half_cells, G, lo, hi)
    total += _wedge_mark_logp(F, n, Fk, nk, k, k, p, buf)
    if k + 1 < L:
        total += _wedge_mark_logp(F, n, Fk, nk, k, k + 1, p, buf)
    return total


def _scratch(F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cap = 3 * F.shape[1] + 3
    return np.empty(cap, np.int64), np.empty(cap, np.int64), np.empty(3)


def local_log_prior(
    F: np.ndarray, n: np.ndarray, k: int, Fk: np.ndarray, nk: int, p: PriorParams
) -> float:
    """The terms of the log prior that involve wedge ``k``'s facets.

    With wedge ``k``'s facets taken from ``Fk[:nk]``: ``nk log beta``, the area terms of
    rows ``k-1..k+1``, the hard and soft core of wedge ``k``, and the mark terms of wedges
    ``k`` and ``k+1``. The difference of this quantity between two configurations that
    differ only in wedge ``k`` equals the difference of :func:`full_log_prior`.
    """
    lo, hi, buf = _scratch(F)
    return _local(F, n, Fk, nk, k, p, lo, hi, buf)


@numba.njit(cache=True)
def _full(F, n, p, lo, hi, buf):
    L = n.shape[0]
    total = 0.0
    dummy = F[0]
    G = p.num_cells
    for k in range(L):
        core = _core_log_prior(F[k], n[k], p)
        if core == -np.inf:
            return -np.inf
        for i in range(n[k]):
            if F[k, i, 0] < 0 or F[k, i, 0] > G - 1:
                return -np.inf
        total += n[k] * p.log_beta + core
        total -= p.eta_per_cell * _row_cover(F, n, dummy, 0, -10, k, p.box_half_cells, G, lo, hi)
        total += _wedge_mark_logp(F, n, dummy, 0, -10, k, p, buf)
    return total


def full_log_prior(F: np.ndarray, n: np.ndarray, p: PriorParams) -> float:
    """The whole configuration's log prior (up to the normalising constant)."""
    lo, hi, buf = _scratch(F)
    return _full(F, n, p, lo, hi, buf)


class CeilingPrior(NamedTuple):
    """Gamma priors of the ceiling (docs/inference.md, section 3, Prior).

    Attributes
    ----------
    height_shape, height_scale_m : float
        Gamma shape and scale (m) of the ceiling height.
    albedo_shape, albedo_scale : float
        Gamma shape and scale of the ceiling albedo (relative to the data scale).
    """

    height_shape: float
    height_scale_m: float
    albedo_shape: float
    albedo_scale: float


@numba.njit(cache=True)
def gamma_logpdf(x, shape, scale):
    """Log density of Gamma(shape, scale) at ``x`` (``-inf`` for ``x <= 0``)."""
    if x <= 0.0:
        return -np.inf
    return (shape - 1.0) * math.log(x) - x / scale - math.lgamma(shape) - shape * math.log(scale)


@numba.njit(cache=True)
def ceiling_log_prior(height_m, albedo, cp):
    """``log Gamma(height_m; cp.height_*) + log Gamma(albedo; cp.albedo_*)``."""
    return gamma_logpdf(height_m, cp[0], cp[1]) + gamma_logpdf(albedo, cp[2], cp[3])
