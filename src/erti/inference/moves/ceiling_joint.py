"""Ceiling with its full-height facets: one log-space step for the ceiling height and the
log heights of the facets that reach it.

A facet whose height ``exp(h)`` reaches the ceiling is drawn capped at it (the forward
model uses ``min(exp(h), z_c)``), so a plain ceiling move that raises ``z_c`` above such a
facet's ``exp(h)`` shortens it, which the data resist: the ceiling and the full-height
walls trade off. This move draws ``delta ~ N(0, step)`` and sets ``log z_c' = log z_c +
delta`` and ``h_i' = h_i + delta`` for the set ``S`` of facets with ``h_i >= log z_c``
(those at the ceiling), and ``log albedo_c' = log albedo_c + N(0, step)``. It is proposed
only if the same set reaches the new ceiling (``S' = S``: the reverse move exists and
shifts the same facets); otherwise it does not apply. The step is symmetric; the
Jacobian of the ceiling's ``(z_c, albedo_c)`` in log space gives ``log ratio = delta +
delta_albedo`` (the facet marks are already log heights: Jacobian 1).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba

from erti.inference.moves.base import GLOBAL, NOT_APPLICABLE, KernelMove

__all__ = ["CeilingJoint", "CeilingJointParams"]


class CeilingJointParams(NamedTuple):
    """Parameters of :class:`CeilingJoint`.

    Attributes
    ----------
    step : float
        Std of the log-space step of the ceiling (and of the facets that reach it).
    """

    step: float


@numba.njit(cache=True)
def ceiling_joint_kernel(params, F, n, scalars, ctx, rng, scratch):
    """Joint step of the ceiling and its full-height facets; kinds ``("ceiling_joint",)``."""
    delta = params.step * rng.standard_normal()
    delta_a = params.step * rng.standard_normal()
    log_z = math.log(scalars[0])
    new_log_z = log_z + delta
    newF, newn = scratch.tmpF, scratch.tmpn
    newF[:] = F
    newn[:] = n
    for k in range(n.shape[0]):
        for i in range(n[k]):
            h = F[k, i, 2]
            reaches = h >= log_z
            if reaches:
                newF[k, i, 2] = h + delta
            if (newF[k, i, 2] >= new_log_z) != reaches:
                return NOT_APPLICABLE, 0, 0.0, 0
    scratch.out[0, 0] = scalars[0] * math.exp(delta)
    scratch.out[0, 1] = scalars[1] * math.exp(delta_a)
    return GLOBAL, 0, delta + delta_a, 0


class CeilingJoint(KernelMove):
    """Random walk of the ceiling that carries the facets reaching it along."""

    name = "ceiling_joint"
    kinds = ("ceiling_joint",)
    Params = CeilingJointParams
    kernel = ceiling_joint_kernel

    def __init__(self, step_std: float) -> None:
        self.params = CeilingJointParams(float(step_std))

    @classmethod
    def from_settings(cls, posterior, settings) -> CeilingJoint:
        """``ceiling_step_std``."""
        return cls(settings.ceiling_step_std)
