"""Ceiling: a random walk on log height and log albedo of the ceiling.

The step is symmetric in ``(log z_c, log albedo_c)``; the target density is over
``(z_c, albedo_c)``, so the log Jacobian ``log z_c' + log a_c' - log z_c - log a_c``
enters the ratio.
"""

from __future__ import annotations

import numpy as np

from erti.inference.moves._kernels import KINDS, ceiling_kernel
from erti.inference.moves.base import Move, Proposal
from erti.inference.state import State

__all__ = ["CeilingMove"]


class CeilingMove(Move):
    """Random walk of the ceiling in log space."""

    name = "ceiling"

    def __init__(self, step_std: float) -> None:
        self.step = float(step_std)
        self._out = np.zeros((1, 4))

    def propose(self, state: State, rng: np.random.Generator) -> Proposal | None:
        _, _, log_ratio, kind = ceiling_kernel(
            state.ceiling_height_m, state.ceiling_albedo, self.step, rng, self._out
        )
        h, a = float(self._out[0, 0]), float(self._out[0, 1])
        return Proposal(-1, None, (h, a), float(log_ratio), KINDS[kind])
