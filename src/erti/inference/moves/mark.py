"""Mark: random-walk one facet's log albedo, log height or orientation, or flip its sign.

Both are symmetric in the transformed coordinates the prior is written in (log ratio 0):
a Gaussian step on one of ``(a, h, o)``, or ``o -> -o`` (the orientation's sign changes
occlusion and plan-view geometry, not a lone facet's transient, so it needs its own
move to mix).
"""

from __future__ import annotations

import numpy as np

from erti.inference.moves._kernels import KINDS, NOT_APPLICABLE, mark_kernel
from erti.inference.moves.base import Move, Proposal
from erti.inference.state import State

__all__ = ["Mark"]


class Mark(Move):
    """Random walk on one mark of one facet; with probability ``flip`` a sign flip."""

    name = "mark"

    def __init__(self, step_std: float, flip_probability: float = 0.1, capacity: int = 32) -> None:
        self.step = float(step_std)
        self.flip = float(flip_probability)
        self._out = np.zeros((capacity + 1, 4))

    def propose(self, state: State, rng: np.random.Generator) -> Proposal | None:
        if self._out.shape[0] < state.F.shape[1] + 1:
            self._out = np.zeros((state.F.shape[1] + 1, 4))
        k, m, log_ratio, kind = mark_kernel(state.F, state.n, self.step, self.flip, rng, self._out)
        if k == NOT_APPLICABLE:
            return None
        return Proposal(int(k), self._out[:m].copy(), None, float(log_ratio), KINDS[kind])
