"""Shift: move one facet's range by a symmetric random step (log ratio 0)."""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from erti.inference.moves._kernels import copy_wedge, pick_facet
from erti.inference.moves.base import NOT_APPLICABLE, KernelMove

__all__ = ["Shift", "ShiftParams"]


class ShiftParams(NamedTuple):
    """Parameters of :class:`Shift`.

    Attributes
    ----------
    std_cells : float
        Std of the range step, in cells.
    """

    std_cells: float


@numba.njit(cache=True)
def shift_kernel(params, F, n, scalars, ctx, rng, scratch):
    """One facet's range cell ``+ round(N(0, std))`` (0 -> +-1); kinds ``("shift",)``."""
    out = scratch.out
    G = ctx.prior.num_cells
    k, i = pick_facet(n, rng)
    if k < 0:
        return NOT_APPLICABLE, 0, 0.0, 0
    step = float(np.rint(params.std_cells * rng.standard_normal()))
    if step == 0.0:
        step = 1.0 if rng.random() < 0.5 else -1.0
    t = F[k, i, 0] + step
    if t < 0 or t > G - 1:
        return NOT_APPLICABLE, 0, 0.0, 0
    copy_wedge(F, n, k, out)
    out[i, 0] = t
    return k, n[k], 0.0, 0


class Shift(KernelMove):
    """Move a facet's range cell by ``round(N(0, std_cells))`` (symmetric, ratio 1)."""

    name = "shift"
    kinds = ("shift",)
    Params = ShiftParams
    kernel = shift_kernel

    def __init__(self, posterior, std_cells: float) -> None:
        self.post = posterior
        self.params = ShiftParams(float(std_cells))

    @property
    def std(self) -> float:
        """Std of the step in cells."""
        return self.params.std_cells

    @classmethod
    def from_settings(cls, posterior, settings) -> Shift:
        """``shift_std_m`` in cells of ``posterior``'s range grid."""
        return cls(posterior, settings.shift_std_m / posterior.data.range_step_m)
