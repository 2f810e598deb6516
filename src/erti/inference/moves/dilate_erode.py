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

import numpy as np

from erti.inference.moves._kernels import KINDS, NOT_APPLICABLE, dilate_erode_kernel
from erti.inference.moves.base import Move, Proposal
from erti.inference.posterior import Posterior
from erti.inference.state import State

__all__ = ["DilateErode"]


class DilateErode(Move):
    """Grow a facet into a neighbouring wedge, or remove one that has a neighbour."""

    name = "dilate_erode"

    def __init__(self, posterior: Posterior, offset_cells: int) -> None:
        self.post = posterior
        self.D = max(int(offset_cells), 0)
        self.sd = np.ascontiguousarray(posterior.prior.mark_step_std, dtype=float)
        self._out = np.zeros((posterior.capacity + 1, 4))
        self._tmpF = np.zeros((posterior.data.num_wedges, posterior.capacity, 4))
        self._tmpn = np.zeros(posterior.data.num_wedges, np.int64)

    def propose(self, state: State, rng: np.random.Generator) -> Proposal | None:
        k, m, log_ratio, kind = dilate_erode_kernel(
            state.F,
            state.n,
            self.post.prior,
            self.D,
            self.sd,
            self.post.data.num_cells,
            rng,
            self._out,
            self._tmpF,
            self._tmpn,
        )
        if k == NOT_APPLICABLE:
            return None
        return Proposal(int(k), self._out[:m].copy(), None, float(log_ratio), KINDS[kind])
