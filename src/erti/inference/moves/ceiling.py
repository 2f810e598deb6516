"""Ceiling: a random walk on log height and log albedo of the ceiling.

The step is symmetric in ``(log z_c, log albedo_c)``; the target density is over
``(z_c, albedo_c)``, so the log Jacobian ``log z_c' + log a_c' - log z_c - log a_c``
enters the ratio.
"""

from __future__ import annotations

import math

import numpy as np

from erti.inference.moves.base import Move, Proposal
from erti.inference.state import State

__all__ = ["CeilingMove"]


class CeilingMove(Move):
    """Random walk of the ceiling in log space."""

    name = "ceiling"

    def __init__(self, step_std: float) -> None:
        self.step = float(step_std)

    def propose(self, state: State, rng: np.random.Generator) -> Proposal | None:
        dh, da = self.step * rng.standard_normal(2)
        h = state.ceiling_height_m * math.exp(dh)
        a = state.ceiling_albedo * math.exp(da)
        return Proposal(-1, None, (h, a), float(dh + da), "ceiling")
