"""Relocate: move one facet to a range drawn from its wedge's candidate distribution.

A mode-crossing move. The random-walk shift moves a facet by a few centimetres; when two
explanations of a wedge put a facet 0.3-0.5 m apart (a far wall at 2.96 m or at 3.36 m,
measured on staircase_30s; docs/inference.md, section 8), only a birth followed by a
death can cross, and the intermediate state pays for one facet too many. Relocate jumps
directly: pick a facet uniformly among all ``N``, draw a new range cell ``t'`` from the
wedge's birth-range distribution ``q_k`` (matched filter mixed with a uniform floor, as
births do, independently of the current cell), and rescale its albedo so that its
returned light stays about the same:

    a' = a + log B(u, eta) - log B(u', eta)

with ``a`` the log albedo, ``u`` the range, ``eta`` the (capped) height and
``B(u, eta) = u^-2 F(atan(eta / u))`` the single-bounce light of a vertical facet facing
the corner (Lambertian facet and floor spot, ``cos^2 (z/R)^2 / R^4`` over the facet's
area ``u dalpha dz``):

    integral_0^eta z^2 u^3 / (u^2 + z^2)^4 dz = u^-2 integral_0^atan(eta/u) sin^2 cos^4 dth
    F(Th) = Th/16 + sin(2Th)/64 - sin(4Th)/64 - sin(6Th)/192

The albedo map is a translation in ``a`` for given ``(u, u', eta)``, so its Jacobian is
1, and the reverse move (drawing ``t`` from ``q_k``) maps ``a'`` back to ``a`` exactly.
The proposal ratio is therefore

    log ratio = log q_k(t) - log q_k(t')

The height and orientation are kept. ``B`` only shapes the proposal: a poor brightness
model lowers the acceptance, never the correctness.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from erti.inference.moves._kernels import copy_wedge, draw_cell, pick_facet
from erti.inference.moves.base import NOT_APPLICABLE, KernelMove
from erti.inference.moves.birth_death import candidate_distribution

__all__ = ["Relocate", "RelocateParams", "log_facet_brightness"]


class RelocateParams(NamedTuple):
    """Parameters of :class:`Relocate`.

    Attributes
    ----------
    cdf : ndarray of shape (L, G)
        Cumulative range-cell distribution of each wedge (the birth move's ``q_k``).
    log_q : ndarray of shape (L, G)
        ``log q_k``, normalised.
    """

    cdf: np.ndarray
    log_q: np.ndarray


@numba.njit(cache=True)
def log_facet_brightness(distance_m: float, height_m: float) -> float:
    """``log B(u, eta)``: log single-bounce light of a vertical facet (module docstring).

    Parameters
    ----------
    distance_m : float
        Range ``u`` of the facet from the corner (m), > 0.
    height_m : float
        Height ``eta`` of the facet (m), > 0.
    """
    th = math.atan(height_m / distance_m)
    f = th / 16.0 + math.sin(2 * th) / 64.0 - math.sin(4 * th) / 64.0 - math.sin(6 * th) / 192.0
    return -2.0 * math.log(distance_m) + math.log(max(f, 1e-300))


@numba.njit(cache=True)
def relocate_kernel(params, F, n, scalars, ctx, rng, scratch):
    """One facet's range cell redrawn from ``q_k``, albedo rescaled; kinds ``("relocate",)``."""
    out = scratch.out
    k, i = pick_facet(n, rng)
    if k < 0:
        return NOT_APPLICABLE, 0, 0.0, 0
    cdf = params.cdf[k]
    t_new = draw_cell(cdf, rng.random())
    t_old = int(F[k, i, 0])
    if t_new == t_old:
        return NOT_APPLICABLE, 0, 0.0, 0
    r0, step = ctx.data.min_range_m, ctx.data.range_step_m
    height = math.exp(F[k, i, 2])
    if scalars[0] > 0.0 and height > scalars[0]:
        height = scalars[0]  # the forward model's cap (erti.inference.transforms)
    u_old, u_new = r0 + t_old * step, r0 + t_new * step
    if u_old <= 0.0 or u_new <= 0.0:
        return NOT_APPLICABLE, 0, 0.0, 0
    copy_wedge(F, n, k, out)
    out[i, 0] = float(t_new)
    out[i, 1] = (
        F[k, i, 1] + log_facet_brightness(u_old, height) - log_facet_brightness(u_new, height)
    )
    return k, n[k], params.log_q[k, t_old] - params.log_q[k, t_new], 0


class Relocate(KernelMove):
    """Redraw a facet's range from its wedge's candidate distribution (a mode jump)."""

    name = "relocate"
    kinds = ("relocate",)
    Params = RelocateParams
    kernel = relocate_kernel

    def __init__(self, posterior) -> None:
        self.post = posterior
        self.params = RelocateParams(*candidate_distribution(posterior.data.log_candidates))

    @classmethod
    def from_settings(cls, posterior, settings) -> Relocate:
        """The move for ``posterior``'s level (no settings of its own)."""
        return cls(posterior)
