"""Mark: random-walk one facet's log albedo, log height or orientation, or flip its sign.

Both are symmetric in the transformed coordinates the prior is written in (log ratio 0):
a Gaussian step on one of ``(a, h, o)``, or ``o -> -o`` (the orientation's sign changes
occlusion and plan-view geometry, not a lone facet's transient, so it needs its own
move to mix).
"""

from __future__ import annotations

import numpy as np

from erti.inference.moves.base import Move, Proposal
from erti.inference.state import State

__all__ = ["Mark"]


class Mark(Move):
    """Random walk on one mark of one facet; with probability ``flip`` a sign flip."""

    name = "mark"

    def __init__(self, step_std: float, flip_probability: float = 0.1) -> None:
        self.step = float(step_std)
        self.flip = float(flip_probability)

    def propose(self, state: State, rng: np.random.Generator) -> Proposal | None:
        N = state.num_facets
        if N == 0:
            return None
        k, i = state.locate(int(rng.integers(N)))
        rows = state.wedge_rows(k).copy()
        if rng.random() < self.flip:
            rows[i, 3] = -rows[i, 3]
            return Proposal(k, rows, None, 0.0, "flip")
        c = 1 + int(rng.integers(3))
        rows[i, c] += self.step * rng.standard_normal()
        return Proposal(k, rows, None, 0.0, ("albedo", "height", "orientation")[c - 1])
