"""Turn: rotate one facet and rescale its albedo so that its returned light stays about
the same.

In a narrow wedge a facet's orientation and albedo trade off: turning a facet away from
the corner dims it roughly as ``cos(phi)`` (both Lambertian factors at the facet, times
the longer stretch of the rotated facet inside the wedge), so the data constrain
``albedo * cos(phi)`` much better than either (docs/inference.md, section 8.5: two
chains holding the same walls at transformed orientations +0.16 and -0.82 with albedos
0.79 and 1.12). The single-mark random walk must cross that ridge one coordinate at a
time. Turn steps along it:

    o' = o + N(0, s),   a' = a + log cos(phi) - log cos(phi'),   phi = phi_max tanh(o)

with ``o`` the transformed orientation and ``a`` the log albedo. For given ``(o, o')``
the albedo map is a translation (Jacobian 1), the step in ``o`` is symmetric, and the
reverse turn maps ``a'`` back to ``a`` exactly: ``log ratio = 0``. The brightness model
only shapes the proposal; a poor one lowers the acceptance, never the correctness.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba

from erti.inference.moves._kernels import copy_wedge, pick_facet
from erti.inference.moves.base import NOT_APPLICABLE, KernelMove

__all__ = ["Turn", "TurnParams"]


class TurnParams(NamedTuple):
    """Parameters of :class:`Turn`.

    Attributes
    ----------
    step : float
        Random-walk std of the transformed orientation.
    """

    step: float


@numba.njit(cache=True)
def turn_kernel(params, F, n, scalars, ctx, rng, scratch):
    """Turn one facet, albedo rescaled by ``cos(phi) / cos(phi')``; kinds ``("turn",)``."""
    out = scratch.out
    k, i = pick_facet(n, rng)
    if k < 0:
        return NOT_APPLICABLE, 0, 0.0, 0
    copy_wedge(F, n, k, out)
    phi_max = ctx.prior.orientation_max_rad
    o_new = F[k, i, 3] + params.step * rng.standard_normal()
    phi_old = phi_max * math.tanh(F[k, i, 3])
    phi_new = phi_max * math.tanh(o_new)
    out[i, 3] = o_new
    out[i, 1] = F[k, i, 1] + math.log(math.cos(phi_old)) - math.log(math.cos(phi_new))
    return k, n[k], 0.0, 0


class Turn(KernelMove):
    """Rotate a facet along its orientation/albedo trade-off."""

    name = "turn"
    kinds = ("turn",)
    Params = TurnParams
    kernel = turn_kernel

    def __init__(self, step_std: float, posterior=None) -> None:
        self.post = posterior  # its prior's orientation bound, for ``propose``
        self.params = TurnParams(float(step_std))

    @classmethod
    def from_settings(cls, posterior, settings) -> Turn:
        """``turn_step_std``."""
        return cls(settings.turn_step_std, posterior)
