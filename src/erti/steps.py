"""Staircase step heights from a reconstruction (the 2020 staircase experiment).

The 2020 staircase scene has three steps, 30, 60 and 90 cm tall, side by side about
1.1 m from the edge, each spanning a few wedges; the paper reports them as 41.1, 54.3
and 92.1 cm. In a reconstruction a step shows up, in each wedge it covers, as a **low
facet**: a facet near the staircase's range that is much shorter than the room. The
rule used here, for erti's and the authors' reconstructions alike:

1. **Low facet** of a wedge: its nearest facet with ``min_range_m <= distance_m <=
   max_range_m`` and ``height_m < max_height_m`` (:func:`low_facets`).
2. **Which wedges form which step**: the wedges with a low facet, in wedge order, are
   split into ``num_steps`` runs of consecutive entries, each of at least
   ``min_wedges`` wedges, choosing the split points that minimise the summed absolute
   deviation of the heights from their run's median (:func:`split_steps`; exhaustive
   search, so the answer is the global optimum). Absolute deviations keep one odd
   wedge from pulling a boundary.
3. **Step height**: the median of its wedges' low-facet heights (robust to one odd
   wedge); the mean is reported as well (:func:`step_heights`).

For a simulation the wedges of each step come from the ground truth instead
(:func:`truth_step_groups`): a wedge belongs to a step if the ray along its bisector
first hits that step's front.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from erti.evaluate import ray_distances
from erti.reconstruction import FacetEstimate, Reconstruction
from erti.scene import Scene

__all__ = ["Step", "low_facets", "split_steps", "step_heights", "truth_step_groups"]


@dataclass(frozen=True)
class Step:
    """One step of the staircase as seen in a reconstruction.

    Attributes
    ----------
    wedges : tuple of int
        Wedge indices assigned to the step.
    height_m : float
        Median low-facet height over those wedges (m); NaN if none has a low facet.
    mean_height_m : float
        Mean low-facet height (m).
    distance_m : float
        Median low-facet distance (m).
    num_facets : int
        Wedges of the step that have a low facet.
    """

    wedges: tuple[int, ...]
    height_m: float
    mean_height_m: float
    distance_m: float
    num_facets: int


def low_facets(
    result: Reconstruction,
    *,
    min_range_m: float = 0.8,
    max_range_m: float = 1.5,
    max_height_m: float = 1.5,
) -> dict[int, FacetEstimate]:
    """The nearest low facet of each wedge that has one (rule 1 of the module docstring).

    Returns
    -------
    dict
        Wedge index -> its low facet, in increasing wedge order.
    """
    out: dict[int, FacetEstimate] = {}
    for f in sorted(result.facets, key=lambda f: (f.wedge, f.distance_m)):
        if f.wedge in out:
            continue
        if min_range_m <= f.distance_m <= max_range_m and f.height_m < max_height_m:
            out[f.wedge] = f
    return out


def _l1_cost(h: np.ndarray) -> float:
    return float(np.abs(h - np.median(h)).sum()) if h.size else 0.0


def split_steps(
    wedges: Sequence[int],
    heights_m: Sequence[float],
    *,
    num_steps: int = 3,
    min_wedges: int = 2,
) -> list[tuple[int, ...]]:
    """Split wedges (in order) into runs of similar height (rule 2 of the module docstring).

    Parameters
    ----------
    wedges : sequence of int
        Wedge indices, increasing.
    heights_m : sequence of float
        Height of each wedge's low facet (m), same length.
    num_steps : int
        Number of runs.
    min_wedges : int
        Minimum wedges per run.

    Returns
    -------
    list of tuple of int
        ``num_steps`` runs of wedge indices, in wedge order; an empty list if there are
        fewer than ``num_steps * min_wedges`` wedges.
    """
    w = [int(k) for k in wedges]
    h = np.asarray(heights_m, dtype=float)
    if len(w) != h.size:
        raise ValueError("wedges and heights_m must have the same length")
    n = len(w)
    if num_steps < 1 or n < num_steps * min_wedges:
        return []

    # cost[i][j]: L1 cost of one run over entries i..j-1; best[s][j]: the best cost of
    # splitting the first j entries into s runs (dynamic programming over split points)
    cost = [[_l1_cost(h[i:j]) for j in range(n + 1)] for i in range(n + 1)]
    best = np.full((num_steps + 1, n + 1), math.inf)
    back = np.zeros((num_steps + 1, n + 1), dtype=int)
    best[0, 0] = 0.0
    for s in range(1, num_steps + 1):
        for j in range(s * min_wedges, n + 1):
            for i in range((s - 1) * min_wedges, j - min_wedges + 1):
                c = best[s - 1, i] + cost[i][j]
                if c < best[s, j]:
                    best[s, j], back[s, j] = c, i
    runs = []
    j = n
    for s in range(num_steps, 0, -1):
        i = int(back[s, j])
        runs.append(tuple(w[i:j]))
        j = i
    return runs[::-1]


def step_heights(
    result: Reconstruction,
    groups: Sequence[Sequence[int]] | None = None,
    *,
    num_steps: int = 3,
    min_wedges: int = 2,
    min_range_m: float = 0.8,
    max_range_m: float = 1.5,
    max_height_m: float = 1.5,
) -> list[Step]:
    """The staircase's steps in a reconstruction (rules 1-3 of the module docstring).

    Parameters
    ----------
    result : Reconstruction
    groups : sequence of sequences of int, optional
        Wedges of each step, e.g. found from another reconstruction or the ground truth;
        ``None``: found from ``result``'s own low facets with :func:`split_steps`.
    num_steps, min_wedges : int
        Passed to :func:`split_steps` when ``groups`` is ``None``.
    min_range_m, max_range_m, max_height_m : float
        The low-facet window of :func:`low_facets`.

    Returns
    -------
    list of Step
        One per group, in wedge order (empty if no grouping is possible).
    """
    low = low_facets(
        result, min_range_m=min_range_m, max_range_m=max_range_m, max_height_m=max_height_m
    )
    if groups is None:
        groups = split_steps(
            list(low),
            [f.height_m for f in low.values()],
            num_steps=num_steps,
            min_wedges=min_wedges,
        )
    steps = []
    for g in groups:
        found = [low[k] for k in g if k in low]
        heights = np.array([f.height_m for f in found])
        dists = np.array([f.distance_m for f in found])
        steps.append(
            Step(
                wedges=tuple(int(k) for k in g),
                height_m=float(np.median(heights)) if found else math.nan,
                mean_height_m=float(heights.mean()) if found else math.nan,
                distance_m=float(np.median(dists)) if found else math.nan,
                num_facets=len(found),
            )
        )
    return steps


def truth_step_groups(
    scene: Scene, result: Reconstruction, *, max_height_m: float = 1.5
) -> Mapping[float, tuple[int, ...]]:
    """Wedges of each true step: those whose bisector ray first hits that step's front.

    A step front is any wall lower than ``max_height_m``; surfaces are hit in the floor
    plane (:func:`erti.evaluate.ray_distances`; a cylinder in front hides a step).

    Returns
    -------
    dict
        True step height (m) -> wedge indices, in increasing height.
    """
    groups: dict[float, list[int]] = {}
    bisectors = np.array([0.5 * (w.theta_min_rad + w.theta_max_rad) for w in result.wedges])
    hits = ray_distances(scene, bisectors)  # (walls + cylinders, wedges)
    for col, w in enumerate(result.wedges):
        if hits.shape[0] == 0 or not np.isfinite(hits[:, col]).any():
            continue
        first = int(np.argmin(hits[:, col]))
        if first < len(scene.walls) and scene.walls[first].height_m < max_height_m:
            groups.setdefault(float(scene.walls[first].height_m), []).append(w.index)
    return {h: tuple(groups[h]) for h in sorted(groups)}
