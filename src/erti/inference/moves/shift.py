"""Shift: move one facet's range by a symmetric random step (log ratio 0)."""

from __future__ import annotations

import numpy as np

from erti.inference.moves._kernels import KINDS, NOT_APPLICABLE, shift_kernel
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
        self._out = np.zeros((posterior.capacity + 1, 4))

    def propose(self, state: State, rng: np.random.Generator) -> Proposal | None:
        k, m, log_ratio, kind = shift_kernel(
            state.F, state.n, self.std, self.post.data.num_cells, rng, self._out
        )
        if k == NOT_APPLICABLE:
            return None
        return Proposal(int(k), self._out[:m].copy(), None, float(log_ratio), KINDS[kind])
