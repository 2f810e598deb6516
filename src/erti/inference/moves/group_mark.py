"""Group mark walk: one common step of one mark for a whole run of neighbouring facets.

The marks' prior is a Gaussian Markov chain across the wedges: a facet's albedo, height
and orientation are expected near those of its parents in the previous wedge (facets
within ``neighbour_cells``). A wall seen across several wedges is a run of such facets,
and when the data leave a mark loosely determined (a wall seen obliquely: its
orientation trades with its albedo), the run has two or more collective states, e.g.
orientations of about +0.2 or -0.8 rad along wedges 37-42 of empty_room_30s
(docs/inference.md, section 8). The single-facet mark move cannot carry a run from one
to the other: every facet that steps alone pays the prior's neighbour penalty. This move
steps them together, a cluster move in the spirit of Swendsen and Wang (1987) with a
deterministic cluster.

Proposal: pick a facet uniformly among all ``N``; its *run* is its connected component
in the neighbour graph (facets of adjacent wedges within ``neighbour_cells`` of each
other, the prior's parent relation in both directions) among the wedges within a
half-width ``w`` of the facet's own, ``w`` drawn uniformly from ``(1, 2, 4, 8, all)`` so
that runs of every scale move (the slow modes of a Gaussian Markov chain are its long
ones; a multigrid idea); pick one mark ``c`` of
``(log albedo, log height, transformed orientation)`` uniformly and add one
``delta ~ N(0, s_c)`` to that mark of every facet of the run. Ranges do not change, so the
run (a function of the picked facet, ``w`` and the ranges only) is the same after the
move, and it is picked with the same probability in both directions; the step is
symmetric and a translation (Jacobian 1): ``log ratio = 0``.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from erti.inference.moves._kernels import locate, total_facets
from erti.inference.moves.base import GLOBAL, NOT_APPLICABLE, KernelMove

__all__ = ["GroupMark", "GroupMarkParams", "neighbour_run"]


class GroupMarkParams(NamedTuple):
    """Parameters of :class:`GroupMark`.

    Attributes
    ----------
    step_std : ndarray of shape (3,)
        Std of the common step of the log albedo, log height and transformed orientation.
    half_widths : ndarray of int64
        The run is cut to the wedges within a half-width drawn uniformly from these of
        the picked facet's wedge (one scale per proposal, from a few wedges to all).
    """

    step_std: np.ndarray
    half_widths: np.ndarray


@numba.njit(cache=True)
def neighbour_run(F, n, k0, i0, neighbour_cells, half_width, in_run, queue):
    """Mark in ``in_run`` (L, K) the connected component of facet ``(k0, i0)`` among the
    facets of wedges ``k0 - half_width .. k0 + half_width``.

    Two facets are connected if they lie in adjacent wedges and their range cells differ
    by at most ``neighbour_cells``. ``queue`` (at least ``2 * sum(n)`` ints) is work
    space. Returns the component's size.
    """
    L = n.shape[0]
    in_run[:, :] = False
    in_run[k0, i0] = True
    queue[0], queue[1] = k0, i0
    head, tail, size = 0, 2, 1
    while head < tail:
        k, i = queue[head], queue[head + 1]
        head += 2
        t = F[k, i, 0]
        for kk in (k - 1, k + 1):
            if kk < 0 or kk >= L or abs(kk - k0) > half_width:
                continue
            for j in range(n[kk]):
                if not in_run[kk, j] and abs(F[kk, j, 0] - t) <= neighbour_cells:
                    in_run[kk, j] = True
                    queue[tail], queue[tail + 1] = kk, j
                    tail += 2
                    size += 1
    return size


@numba.njit(cache=True)
def group_mark_kernel(params, F, n, scalars, ctx, rng, scratch):
    """Common step of one mark over a facet's run (GLOBAL proposal);
    kinds ``("group_albedo", "group_height", "group_orientation")``."""
    N = total_facets(n)
    if N == 0:
        return NOT_APPLICABLE, 0, 0.0, 0
    k0, i0 = locate(n, rng.integers(0, N))
    L, K = F.shape[0], F.shape[1]
    in_run = np.zeros((L, K), np.bool_)
    queue = np.empty(2 * N, np.int64)
    w = params.half_widths[rng.integers(0, params.half_widths.shape[0])]
    neighbour_run(F, n, k0, i0, ctx.prior.neighbour_cells, w, in_run, queue)
    c = rng.integers(0, 3)
    delta = params.step_std[c] * rng.standard_normal()
    newF, newn = scratch.tmpF, scratch.tmpn
    newF[:] = F
    newn[:] = n
    for k in range(L):
        for i in range(n[k]):
            if in_run[k, i]:
                newF[k, i, 1 + c] += delta
    scratch.out[0, 0] = scalars[0]
    scratch.out[0, 1] = scalars[1]
    return GLOBAL, 0, 0.0, c


class GroupMark(KernelMove):
    """One common step of one mark over a run of neighbouring facets (a cluster move)."""

    name = "group_mark"
    kinds = ("group_albedo", "group_height", "group_orientation")
    Params = GroupMarkParams
    kernel = group_mark_kernel

    def __init__(self, step_std, half_widths=(1, 2, 4, 8, 1 << 30)) -> None:
        step = np.broadcast_to(np.asarray(step_std, float), (3,)).copy()
        widths = np.asarray(half_widths, np.int64)
        if widths.ndim != 1 or widths.size == 0 or np.any(widths < 1):
            raise ValueError("half_widths must be a non-empty list of integers >= 1")
        self.params = GroupMarkParams(step, widths)

    @classmethod
    def from_settings(cls, posterior, settings) -> GroupMark:
        """``log_albedo_step_std``, ``log_height_step_std``, ``orientation_step_std``:
        the prior's own step std of each mark (how far a facet's mark may differ from its
        parent's), so that one group step is one neighbour-sized change."""
        s = settings
        return cls([s.log_albedo_step_std, s.log_height_step_std, s.orientation_step_std])
