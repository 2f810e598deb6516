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

import numpy as np

from erti.inference.moves._kernels import dilate_log_density, erodable_count, erodable_index
from erti.inference.moves.base import Move, Proposal
from erti.inference.posterior import Posterior
from erti.inference.prior import _carry_orientation
from erti.inference.state import State

__all__ = ["DilateErode"]


class DilateErode(Move):
    """Grow a facet into a neighbouring wedge, or remove one that has a neighbour."""

    name = "dilate_erode"

    def __init__(self, posterior: Posterior, offset_cells: int) -> None:
        self.post = posterior
        self.D = max(int(offset_cells), 0)
        self._sd = np.ascontiguousarray(posterior.prior.mark_step_std, dtype=float)

    def propose(self, state: State, rng: np.random.Generator) -> Proposal | None:
        L = self.post.data.num_wedges
        N = state.num_facets
        if L < 2 or N == 0:
            return None
        p = self.post.prior
        if rng.random() < 0.5:  # dilate
            kp, ip = state.locate(int(rng.integers(N)))
            parent = state.F[kp, ip]
            sides = [s for s in (kp - 1, kp + 1) if 0 <= s < L]
            k = sides[int(rng.integers(len(sides)))]
            t = parent[0] + float(rng.integers(-self.D, self.D + 1))
            if not 0 <= t <= self.post.data.num_cells - 1:
                return None
            o_mean = _carry_orientation(
                parent[3], p.bisectors_rad[kp], p.bisectors_rad[k], p.orientation_max_rad
            )
            mean = np.array([parent[1], parent[2], o_mean])
            marks = mean + self._sd * rng.standard_normal(3)
            row = np.array([t, marks[0], marks[1], marks[2]])
            rows = np.vstack([state.wedge_rows(k), row])
            log_q = dilate_log_density(
                state.F, state.n, k, row, self.D, self._sd, p.bisectors_rad, p.orientation_max_rad
            )
            new = state.with_wedge(k, rows, 0.0, 0.0)
            E_new = erodable_count(new.F, new.n, self.D)
            return Proposal(k, rows, None, -math.log(E_new) - log_q, "dilate")
        E = erodable_count(state.F, state.n, self.D)
        if E == 0:
            return None
        k, i = erodable_index(state.F, state.n, self.D, int(rng.integers(E)))
        row = state.F[k, i].copy()
        rows = np.delete(state.wedge_rows(k), i, axis=0)
        new = state.with_wedge(k, rows, 0.0, 0.0)
        log_q = dilate_log_density(
            new.F, new.n, k, row, self.D, self._sd, p.bisectors_rad, p.orientation_max_rad
        )
        return Proposal(k, rows, None, log_q + math.log(E), "erode")
