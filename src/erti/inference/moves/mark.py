"""Mark: random-walk one facet's log albedo, log height or orientation, or flip its sign.

Both are symmetric in the transformed coordinates the prior is written in (log ratio 0):
a Gaussian step on one of ``(a, h, o)``, or ``o -> -o`` (the orientation's sign changes
occlusion and plan-view geometry, not a lone facet's transient, so it needs its own
move to mix).
"""

from __future__ import annotations

from typing import NamedTuple

import numba

from erti.inference.moves._kernels import copy_wedge, pick_facet
from erti.inference.moves.base import NOT_APPLICABLE, KernelMove

__all__ = ["Mark", "MarkParams"]


class MarkParams(NamedTuple):
    """Parameters of :class:`Mark`.

    Attributes
    ----------
    step : float
        Random-walk std in transformed units (log albedo, log height, ``o``).
    flip_probability : float
        Probability of a sign flip of the orientation instead of a step.
    """

    step: float
    flip_probability: float


@numba.njit(cache=True)
def mark_kernel(params, F, n, scalars, ctx, rng, scratch):
    """Step one mark of one facet, or flip its orientation.

    Kinds ``("albedo", "height", "orientation", "flip")``.
    """
    out = scratch.out
    k, i = pick_facet(n, rng)
    if k < 0:
        return NOT_APPLICABLE, 0, 0.0, 0
    copy_wedge(F, n, k, out)
    if rng.random() < params.flip_probability:
        out[i, 3] = -out[i, 3]
        return k, n[k], 0.0, 3
    c = 1 + rng.integers(0, 3)
    out[i, c] += params.step * rng.standard_normal()
    return k, n[k], 0.0, c - 1


class Mark(KernelMove):
    """Random walk on one mark of one facet; with probability ``flip`` a sign flip."""

    name = "mark"
    kinds = ("albedo", "height", "orientation", "flip")
    Params = MarkParams
    kernel = mark_kernel

    def __init__(self, step_std: float, flip_probability: float = 0.1) -> None:
        self.params = MarkParams(float(step_std), float(flip_probability))

    @property
    def step(self) -> float:
        """Random-walk std."""
        return self.params.step

    @property
    def flip(self) -> float:
        """Probability of a sign flip."""
        return self.params.flip_probability

    @classmethod
    def from_settings(cls, posterior, settings) -> Mark:
        """``mark_step_std`` and ``mark_flip_probability``."""
        return cls(settings.mark_step_std, settings.mark_flip_probability)
