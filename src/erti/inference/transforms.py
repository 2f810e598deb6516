"""The one map between physical facet parameters and the sampler's rows ``[t, a, h, o]``.

A facet of wedge ``k`` is sampled as the row ``[t, a, h, o]`` (docs/inference.md, section 2):

* ``t``: range cell, ``distance_m = min_range_m + t * range_step_m``;
* ``a = log albedo``;
* ``h = log height_m``; the forward model uses ``min(exp(h), ceiling_height_m)``
  (heights are capped at the ceiling);
* ``o``: transformed orientation, ``orientation_rad = orientation_max_rad * tanh(o)``.

The inverse of the orientation map needs ``|phi| < orientation_max_rad``; every place
that turns an orientation back into ``o`` clamps it first with :func:`clamp_orientation`
at :data:`ORIENTATION_CLAMP` of the bound (one clamp for the whole package).

The compiled helpers (``*_nb``) are used inside numba code (prior, proposal kernels,
likelihood); :func:`physical_rows` and :func:`transformed_rows` are their array forms
for Python code (summaries, initial states, tests).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

__all__ = [
    "ORIENTATION_CLAMP",
    "RangeGrid",
    "clamp_orientation",
    "o_from_orientation",
    "orientation_from_o",
    "physical_rows",
    "to_physical",
    "transformed_rows",
]

#: Orientations are clamped to this fraction of ``orientation_max_rad`` before
#: ``atanh`` (the map's inverse is infinite at the bound).
ORIENTATION_CLAMP = 0.999


class RangeGrid(NamedTuple):
    """The range grid and orientation bound that define the transform of one level.

    Attributes
    ----------
    min_range_m : float
        Range of cell 0 (m).
    range_step_m : float
        Cell step (m).
    orientation_max_rad : float
        Orientation bound (rad).
    """

    min_range_m: float
    range_step_m: float
    orientation_max_rad: float


@numba.njit(cache=True)
def clamp_orientation(phi, phi_max):
    """``phi`` limited to ``+-ORIENTATION_CLAMP * phi_max`` (rad)."""
    lim = ORIENTATION_CLAMP * phi_max
    if phi > lim:
        return lim
    if phi < -lim:
        return -lim
    return phi


@numba.njit(cache=True)
def o_from_orientation(phi, phi_max):
    """Transformed orientation ``o = atanh(clamp(phi) / phi_max)``."""
    x = clamp_orientation(phi, phi_max) / phi_max
    return 0.5 * math.log((1.0 + x) / (1.0 - x))


@numba.njit(cache=True)
def orientation_from_o(o, phi_max):
    """Orientation (rad) ``phi_max * tanh(o)``."""
    return phi_max * math.tanh(o)


@numba.njit(cache=True)
def to_physical(rows, nk, ceil_h, r0, step, phi_max, out):
    """Transformed rows ``[t, a, h, o]`` to forward-model rows (``out``, shape (>= nk, 4)).

    ``out[i] = [distance_m, height_m, albedo, orientation_rad]`` with
    ``distance = r0 + t step``, ``height = min(exp(h), ceiling)`` (no cap if
    ``ceil_h <= 0``), ``albedo = exp(a)``, ``phi = phi_max tanh(o)``.
    """
    for i in range(nk):
        out[i, 0] = r0 + rows[i, 0] * step
        h = math.exp(rows[i, 2])
        if ceil_h > 0.0 and h > ceil_h:
            h = ceil_h
        out[i, 1] = h
        out[i, 2] = math.exp(rows[i, 1])
        out[i, 3] = phi_max * math.tanh(rows[i, 3])


def physical_rows(rows: np.ndarray, grid: RangeGrid, ceiling_height_m) -> np.ndarray:
    """Rows ``[t, a, h, o]`` (m, 4) to ``[distance_m, height_m, albedo, orientation_rad]``.

    ``ceiling_height_m`` (float, or an array of one per row) caps the heights.
    """
    rows = np.asarray(rows, float).reshape(-1, 4)
    out = np.empty_like(rows)
    out[:, 0] = grid.min_range_m + rows[:, 0] * grid.range_step_m
    out[:, 1] = np.minimum(np.exp(rows[:, 2]), ceiling_height_m)
    out[:, 2] = np.exp(rows[:, 1])
    out[:, 3] = grid.orientation_max_rad * np.tanh(rows[:, 3])
    return out


def transformed_rows(phys: np.ndarray, grid: RangeGrid, *, round_cells: bool = False) -> np.ndarray:
    """Physical rows ``[distance_m, height_m, albedo, orientation_rad]`` to ``[t, a, h, o]``.

    ``t`` is rounded to the nearest cell if ``round_cells``; albedos and heights are
    floored at 1e-12 before the logarithm; orientations clamped (:data:`ORIENTATION_CLAMP`).
    """
    phys = np.asarray(phys, float).reshape(-1, 4)
    phi_max = grid.orientation_max_rad
    lim = ORIENTATION_CLAMP * phi_max
    t = (phys[:, 0] - grid.min_range_m) / grid.range_step_m
    return np.column_stack(
        [
            np.round(t) if round_cells else t,
            np.log(np.maximum(phys[:, 2], 1e-12)),
            np.log(np.maximum(phys[:, 1], 1e-12)),
            np.arctanh(np.clip(phys[:, 3], -lim, lim) / phi_max),
        ]
    )
