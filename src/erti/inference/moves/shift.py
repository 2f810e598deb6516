"""Shift: move one facet's range by a symmetric random step (log ratio 0)."""

from __future__ import annotations

import numpy as np

from erti.inference.moves.base import Move, Proposal
from erti.inference.posterior import Posterior
from erti.inference.state import State

__all__ = ["Shift"]


class Shift(Move):
    """Move a facet's range cell by ``round(N(0, std_cells))`` (symmetric, ratio 1)."""

    name = "shift"

    def __init__(self, posterior: Posterior, std_cells: float) -> None:
        self.post = posterior
        self.std = float(std_cells)

    def propose(self, state: State, rng: np.random.Generator) -> Proposal | None:
        N = state.num_facets
        if N == 0:
            return None
        k, i = state.locate(int(rng.integers(N)))
        step = float(np.rint(self.std * rng.standard_normal()))
        if step == 0.0:
            step = 1.0 if rng.random() < 0.5 else -1.0
        t = state.F[k, i, 0] + step
        if not 0 <= t <= self.post.data.num_cells - 1:
            return None
        rows = state.wedge_rows(k).copy()
        rows[i, 0] = t
        return Proposal(k, rows, None, 0.0, "shift")
