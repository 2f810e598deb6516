"""Dilate and erode: grow a facet into an adjacent wedge, or remove such a grown facet.

Dilate: pick a parent facet uniformly among all ``N``, one of its existing adjacent
wedges uniformly, a range offset uniformly in ``[-D, D]`` cells, and marks Gaussian
about the parent's (orientation carried to the new wedge's bisector; std = the prior's
step std). Erode: pick uniformly among the ``E`` *erodable* facets (those with a facet
in an adjacent wedge within ``D`` cells: exactly the facets a dilate could have made).
With ``P(dilate) = P(erode) = 1/2``:

    log ratio(dilate x -> x + xi) = -log E(x + xi) - log q_dil(xi | x)

where ``q_dil(xi | x)`` sums over every facet of ``x`` that could have been the parent
(:func:`erti.inference.moves._kernels.dilate_log_density`); erode uses the negative.
Jacobian 1 (marks drawn directly in transformed coordinates).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from erti.inference.moves._kernels import (
    dilate_log_density,
    erodable_count,
    erodable_index,
    locate,
    total_facets,
)
from erti.inference.moves.base import NOT_APPLICABLE, KernelMove
from erti.inference.prior import _carry_orientation

__all__ = ["DilateErode", "DilateErodeParams"]


class DilateErodeParams(NamedTuple):
    """Parameters of :class:`DilateErode`.

    Attributes
    ----------
    offset_cells : int
        ``D``: half width of the uniform range offset from the parent, in cells.
    mark_sd : ndarray of shape (3,)
        Stds of the new facet's marks about the parent's (log albedo, log height, o).
    """

    offset_cells: int
    mark_sd: np.ndarray


@numba.njit(cache=True)
def dilate_erode_kernel(params, F, n, scalars, ctx, rng, scratch):
    """Dilate (1/2) or erode (1/2); kinds ``("dilate", "erode")``."""
    p = ctx.prior
    D, sd = params.offset_cells, params.mark_sd
    out, tmpF, tmpn = scratch.out, scratch.tmpF, scratch.tmpn
    G = p.num_cells
    L = n.shape[0]
    N = total_facets(n)
    if L < 2 or N == 0:
        return NOT_APPLICABLE, 0, 0.0, 0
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
            return NOT_APPLICABLE, 0, 0.0, 0
        for i in range(n[k]):
            out[i] = F[k, i]
        m = n[k]
        if m >= F.shape[1]:
            return NOT_APPLICABLE, 0, 0.0, 0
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
        return k, m + 1, -math.log(e_new) - log_q, 0
    E = erodable_count(F, n, D)
    if E == 0:
        return NOT_APPLICABLE, 0, 0.0, 1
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
    return k, m, log_q + math.log(E), 1


class DilateErode(KernelMove):
    """Grow a facet into a neighbouring wedge, or remove one that has a neighbour."""

    name = "dilate_erode"
    kinds = ("dilate", "erode")
    Params = DilateErodeParams
    kernel = dilate_erode_kernel

    def __init__(self, posterior, offset_cells: int) -> None:
        self.post = posterior
        sd = np.ascontiguousarray(posterior.prior.mark_step_std, dtype=float)
        self.params = DilateErodeParams(max(int(offset_cells), 0), sd)

    @property
    def D(self) -> int:  # noqa: N802 (the symbol of the docs)
        """Half width of the range offset in cells."""
        return self.params.offset_cells

    @classmethod
    def from_settings(cls, posterior, settings) -> DilateErode:
        """``dilate_offset_m`` in cells of ``posterior``'s range grid."""
        return cls(posterior, int(round(settings.dilate_offset_m / posterior.data.range_step_m)))
