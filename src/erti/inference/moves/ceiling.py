"""Ceiling: a random walk on log height and log albedo of the ceiling.

The step is symmetric in ``(log z_c, log albedo_c)``; the target density is over
``(z_c, albedo_c)``, so the log Jacobian ``log z_c' + log a_c' - log z_c - log a_c``
enters the ratio.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba

from erti.inference.moves.base import CEILING, KernelMove

__all__ = ["CeilingMove", "CeilingParams"]


class CeilingParams(NamedTuple):
    """Parameters of :class:`CeilingMove`.

    Attributes
    ----------
    step : float
        Random-walk std of log height and log albedo.
    """

    step: float


@numba.njit(cache=True)
def ceiling_kernel(params, F, n, scalars, ctx, rng, scratch):
    """Log-space random walk of the ceiling into ``scratch.out[0, :2]``; kinds ``("ceiling",)``."""
    dh = params.step * rng.standard_normal()
    da = params.step * rng.standard_normal()
    scratch.out[0, 0] = scalars[0] * math.exp(dh)
    scratch.out[0, 1] = scalars[1] * math.exp(da)
    return CEILING, 0, dh + da, 0


class CeilingMove(KernelMove):
    """Random walk of the ceiling in log space."""

    name = "ceiling"
    kinds = ("ceiling",)
    Params = CeilingParams
    kernel = ceiling_kernel

    def __init__(self, step_std: float) -> None:
        self.params = CeilingParams(float(step_std))

    @property
    def step(self) -> float:
        """Random-walk std in log space."""
        return self.params.step

    @classmethod
    def from_settings(cls, posterior, settings) -> CeilingMove:
        """``ceiling_step_std``."""
        return cls(settings.ceiling_step_std)
