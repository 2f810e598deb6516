"""Twin and untwin: a second facet a few cells from one of its own wedge's, or remove one.

The first returns of the 2020 staircase and board want two fronts at nearly one range in
one wedge (a 60 cm step meeting a 90 cm one, a board before a wall; docs/model.md,
"Facets narrower than their wedge, and two surfaces at one range"). A birth draws its
range from the wedge's matched filter and its marks from the prior, so it rarely lands
such a pair where the first front already explains most of the light. The twin move
proposes it directly, and is the within-wedge analogue of dilate/erode
(:mod:`erti.inference.moves.dilate_erode`):

Twin: pick a parent facet uniformly among all ``N``, an offset ``d`` uniformly among the
``2D`` values ``-D..-1, 1..D`` cells, and marks Gaussian about the parent's (log albedo,
log height, transformed orientation; std = the prior's step std). Untwin: pick uniformly
among the ``T`` *twinned* facets (those with another facet of their wedge ``1..D`` cells
away: exactly the facets a twin could have made). With ``P(twin) = P(untwin) = 1/2``:

    log ratio(twin x -> x + xi) = -log T(x + xi) - log q_twin(xi | x)

    q_twin(xi | x) = sum_j (1/N) (1/2D) prod_c N(xi_c | x_jc, sd_c)

over the facets ``j`` of ``xi``'s wedge with ``1 <= |t_j - t_xi| <= D`` (every facet of
``x`` that could have been the parent); its negative for the untwin
of ``xi`` from ``x + xi``. Jacobian 1 (marks drawn in the transformed coordinates).

The prior's hard core (``hard_core_m``, 0.4 m by default) forbids any pair closer than
it, so the move only acts with a hard core smaller than ``D``; it is off by default
(``move_weights.twin = 0``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from erti.inference.moves._kernels import locate, total_facets
from erti.inference.moves.base import NOT_APPLICABLE, KernelMove
from erti.inference.prior import _normal_logpdf

__all__ = ["Twin", "TwinParams", "twin_log_density", "twinned_count"]


class TwinParams(NamedTuple):
    """Parameters of :class:`Twin`.

    Attributes
    ----------
    offset_cells : int
        ``D``: the largest offset of the new facet from its parent, in cells (>= 1).
    mark_sd : ndarray of shape (3,)
        Stds of the new facet's marks about the parent's (log albedo, log height, o).
    """

    offset_cells: int
    mark_sd: np.ndarray


@numba.njit(cache=True)
def _is_twinned(rows, m, i, D):
    """Whether ``rows[i]`` has another of ``rows[:m]`` ``1..D`` cells away."""
    for j in range(m):
        if j != i and 0 < abs(rows[i, 0] - rows[j, 0]) <= D:
            return True
    return False


@numba.njit(cache=True)
def _twinned_in_rows(rows, m, D):
    """Number of ``rows[:m]`` with another of those rows ``1..D`` cells away."""
    c = 0
    for i in range(m):
        if _is_twinned(rows, m, i, D):
            c += 1
    return c


@numba.njit(cache=True)
def twinned_count(F, n, D):
    """``T``: the number of facets with another facet of their wedge ``1..D`` cells away."""
    c = 0
    for k in range(n.shape[0]):
        c += _twinned_in_rows(F[k], n[k], D)
    return c


@numba.njit(cache=True)
def _twinned_index(F, n, D, r):
    """The ``r``-th twinned facet (wedge-major order) as ``(wedge, row)``."""
    c = 0
    for k in range(n.shape[0]):
        for i in range(n[k]):
            if _is_twinned(F[k], n[k], i, D):
                if c == r:
                    return k, i
                c += 1
    return -1, -1


@numba.njit(cache=True)
def twin_log_density(rows, m, skip, row, D, sd, N):
    """``log q_twin(row | x)``: the density that a twin from ``x`` creates ``row``.

    ``x``'s facets of the new row's wedge are ``rows[:m]`` except index ``skip`` (-1:
    none), and ``N`` is ``x``'s total number of facets. ``-inf`` if no parent.
    """
    if N <= 0:
        return -math.inf
    best = -math.inf
    for j in range(m):
        if j == skip:
            continue
        d = abs(rows[j, 0] - row[0])
        if 0 < d <= D:
            lp = _parent_term(rows, j, row, sd)
            if lp > best:
                best = lp
    if best == -math.inf:
        return -math.inf
    total = 0.0
    for j in range(m):
        if j == skip:
            continue
        d = abs(rows[j, 0] - row[0])
        if 0 < d <= D:
            total += math.exp(_parent_term(rows, j, row, sd) - best)
    return best + math.log(total) - math.log(N * 2.0 * D)


@numba.njit(cache=True)
def _parent_term(rows, j, row, sd):
    lp = 0.0
    for c in range(3):
        lp += _normal_logpdf(row[1 + c], rows[j, 1 + c], sd[c])
    return lp


@numba.njit(cache=True)
def twin_kernel(params, F, n, scalars, ctx, rng, scratch):
    """Twin (1/2) or untwin (1/2); kinds ``("twin", "untwin")``."""
    D, sd = params.offset_cells, params.mark_sd
    out = scratch.out
    G = ctx.prior.num_cells
    N = total_facets(n)
    if rng.random() < 0.5:
        if N == 0:
            return NOT_APPLICABLE, 0, 0.0, 0
        k, ip = locate(n, rng.integers(0, N))
        d = rng.integers(1, D + 1)
        if rng.random() < 0.5:
            d = -d
        t = F[k, ip, 0] + float(d)
        m = n[k]
        if t < 0 or t > G - 1 or m >= F.shape[1]:
            return NOT_APPLICABLE, 0, 0.0, 0
        for i in range(m):
            out[i] = F[k, i]
        out[m, 0] = t
        for c in range(3):
            out[m, 1 + c] = F[k, ip, 1 + c] + sd[c] * rng.standard_normal()
        log_q = twin_log_density(F[k], m, -1, out[m], D, sd, N)
        t_new = twinned_count(F, n, D) - _twinned_in_rows(F[k], m, D)
        t_new += _twinned_in_rows(out, m + 1, D)
        return k, m + 1, -math.log(t_new) - log_q, 0
    T = twinned_count(F, n, D)
    if T == 0:
        return NOT_APPLICABLE, 0, 0.0, 1
    k, i = _twinned_index(F, n, D, rng.integers(0, T))
    m = 0
    for j in range(n[k]):
        if j != i:
            out[m] = F[k, j]
            m += 1
    log_q = twin_log_density(F[k], n[k], i, F[k, i], D, sd, N - 1)
    return k, m, log_q + math.log(T), 1


class Twin(KernelMove):
    """Add a facet a few cells from one of its wedge's facets, or remove such a facet."""

    name = "twin"
    kinds = ("twin", "untwin")
    Params = TwinParams
    kernel = twin_kernel

    def __init__(self, posterior, offset_cells: int) -> None:
        self.post = posterior
        sd = np.ascontiguousarray(posterior.prior.mark_step_std, dtype=float)
        self.params = TwinParams(max(int(offset_cells), 1), sd)

    @property
    def D(self) -> int:  # noqa: N802 (the symbol of the docs)
        """The largest offset from the parent, in cells."""
        return self.params.offset_cells

    @classmethod
    def from_settings(cls, posterior, settings) -> Twin:
        """``twin_offset_m`` in cells of ``posterior``'s range grid (at least 1)."""
        return cls(posterior, int(round(settings.twin_offset_m / posterior.data.range_step_m)))
