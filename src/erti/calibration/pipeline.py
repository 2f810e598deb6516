"""Calibration of the whole reconstruction: posterior draws, truths, ranks, coverage.

Two quantities are checked per simulated room:

* the **ceiling height** ``z_c`` (m);
* per wedge, the **nearest range** (m): the distance from the edge base to the nearest
  point, within the wedge's angular sector, of the nearest surface at least
  ``min_height_m`` tall (default: the settings' ``min_height_m``, 0.1 m, the height below
  which the reconstruction drops a facet). For a posterior draw it is the smallest
  ``distance_m`` of the draw's facets in that wedge that are at least that tall (a facet's
  ``distance_m`` is exactly its nearest point in the wedge, docs/inference.md section 2);
  a draw with no such facet has nearest range ``+inf`` (the wedge looks empty: nothing
  is hit). For the truth it is, for a simulated room, the nearest surface point in the
  wedge (:func:`erti.evaluate.surface_distances`), and for model-consistent data the
  smallest ``distance_m`` of the true facets (:func:`erti.calibration.rooms.facetize`).
  ``inf`` is an ordinary value for ranks and quantiles: a truth below every draw with
  no facet ranks below them.

Everything taken from the reconstruction's internals goes through one adapter,
:func:`reconstruct_with_draws`.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy import stats

from erti.calibration.ranks import (
    CoverageEstimate,
    UniformityTest,
    central_interval,
    coverage,
    effective_sample_size,
    fractional_rank,
    thin_to_independent,
    uniformity_test,
)
from erti.errors import ErtiError
from erti.evaluate import surface_distances
from erti.inference.run import reconstruct
from erti.inference.settings import ReconstructionSettings
from erti.measurement import Measurement
from erti.reconstruction import Reconstruction
from erti.scene import Scene

__all__ = [
    "LEVELS",
    "PosteriorDraws",
    "RoomCalibration",
    "RoomSeeds",
    "StudySummary",
    "calibrate_room",
    "facet_truth",
    "overconfident",
    "reconstruct_with_draws",
    "room_seeds",
    "scene_truth",
    "summarise",
]

#: Nominal probabilities of the intervals whose coverage is measured.
LEVELS = (0.68, 0.95)


class RoomSeeds(NamedTuple):
    """The seeds of one room of the study: its layout, its noise, its reconstruction and
    its rank randomisation."""

    room: int
    noise: int
    reconstruction: int
    rank: int


def room_seeds(seed: int, room: int) -> RoomSeeds:
    """Seeds of room ``room`` of the study with ``seed``: the four streams of
    ``SeedSequence([seed, room]).spawn(4)``, each as one 32-bit integer."""
    streams = np.random.SeedSequence([seed, room]).spawn(4)
    return RoomSeeds(*(int(s.generate_state(1)[0]) for s in streams))


class PosteriorDraws(NamedTuple):
    """The fine level's post-burn-in draws of the tested quantities, per chain.

    Attributes
    ----------
    wedge_index : ndarray of shape (num_wedges,)
        Wedge numbers, as ``Reconstruction.wedges[i].index``.
    ceiling_height_m : ndarray of shape (num_chains, num_draws)
    nearest_range_m : ndarray of shape (num_chains, num_draws, num_wedges)
        ``inf`` where a draw has no facet (at least ``min_height_m`` tall) in the wedge.
    """

    wedge_index: np.ndarray
    ceiling_height_m: np.ndarray
    nearest_range_m: np.ndarray


def _read_samples(path: Path, wedge_index: np.ndarray, min_height_m: float) -> PosteriorDraws:
    """Read an ``erti-samples`` file (:func:`erti.io.samples.read_samples`)."""
    from erti.io.samples import read_samples

    column = {int(w): i for i, w in enumerate(wedge_index)}
    ceilings, nearest = [], []
    for ch in read_samples(path):
        num_draws = ch.offsets.size - 1
        draw = np.repeat(np.arange(num_draws), np.diff(ch.offsets))
        keep = ch.facets[:, 1] >= min_height_m
        near = np.full((num_draws, wedge_index.size), np.inf)
        cols = np.array([column[int(w)] for w in ch.wedge[keep]], dtype=np.int64)
        np.minimum.at(near, (draw[keep], cols), ch.facets[keep, 0])
        ceilings.append(np.asarray(ch.ceiling)[:, 0])
        nearest.append(near)
    n = min(c.size for c in ceilings)  # chains of one run have equal lengths
    return PosteriorDraws(
        wedge_index=np.asarray(wedge_index),
        ceiling_height_m=np.stack([c[:n] for c in ceilings]),
        nearest_range_m=np.stack([a[:n] for a in nearest]),
    )


def reconstruct_with_draws(
    measurement: Measurement,
    settings: ReconstructionSettings | None = None,
    *,
    seed: int | None = 0,
    min_height_m: float | None = None,
) -> tuple[Reconstruction, PosteriorDraws]:
    """Reconstruct and return the posterior draws of the tested quantities.

    The one adapter between this package and the reconstruction's internals: the draws
    are written by ``reconstruct(..., samples_path=...)`` to a temporary ``erti-samples``
    file and read back with :func:`erti.io.samples.read_samples`.

    Parameters
    ----------
    measurement : Measurement
    settings : ReconstructionSettings, optional
    seed : int or None
        Seed of the reconstruction.
    min_height_m : float, optional
        Facets shorter than this do not count for the nearest range; default the
        settings' ``min_height_m``.

    Returns
    -------
    Reconstruction, PosteriorDraws
    """
    s = settings or ReconstructionSettings()
    h_min = s.min_height_m if min_height_m is None else float(min_height_m)
    with tempfile.TemporaryDirectory(prefix="erti-sbc-") as tmp:
        path = Path(tmp) / "samples.h5"
        result = reconstruct(measurement, s, seed=seed, samples_path=path)
        wedge_index = np.array([w.index for w in result.wedges], dtype=np.int64)
        draws = _read_samples(path, wedge_index, h_min)
    return result, draws


def overconfident(measurement: Measurement, factor: int = 4) -> Measurement:
    """The negative control: every count multiplied by ``factor``.

    The differences scale by ``factor`` and their true standard deviation by ``factor``,
    while the variances the inference estimates from the counts (``m_{k+1} + m_k``)
    scale by ``factor`` only: the likelihood claims noise ``1/sqrt(factor)`` of the true
    one (half for ``factor = 4``). The data scale (``gain``) is estimated from the data
    and the detector gate is relative, so nothing else changes: the posterior is too
    narrow by about ``sqrt(factor)`` and its ranks must fail the uniformity tests.
    """
    if factor < 1:
        raise ErtiError(f"factor must be >= 1, got {factor}")
    return measurement.replace(counts=measurement.counts * int(factor))


def scene_truth(scene: Scene, result: Reconstruction) -> tuple[float, np.ndarray]:
    """True ceiling height and nearest range per reconstructed wedge of a simulated room.

    Returns
    -------
    ceiling_height_m : float
    nearest_range_m : ndarray of shape (num_wedges,)
        Nearest surface point in each of ``result.wedges`` (``inf`` if none).
    """
    if scene.ceiling is None:
        raise ErtiError("the scene has no ceiling")
    near = np.array(
        [surface_distances(scene, w.theta_min_rad, w.theta_max_rad)[0] for w in result.wedges]
    )
    return float(scene.ceiling.height_m), near


def facet_truth(
    scene: Scene, facets: list[np.ndarray], result: Reconstruction, min_height_m: float
) -> tuple[float, np.ndarray]:
    """True ceiling height and nearest range per reconstructed wedge of facet-model data.

    ``facets[k]`` are the true facets of wedge ``k`` (original numbering, as
    :func:`erti.calibration.rooms.model_measurement` returns them).
    """
    near = []
    for w in result.wedges:
        f = facets[w.index]
        f = f[f[:, 1] >= min_height_m]
        near.append(float(f[:, 0].min()) if f.size else math.inf)
    return float(scene.ceiling.height_m), np.array(near)


class RoomCalibration(NamedTuple):
    """Ranks and interval hits of one simulated room (``num_wedges`` reconstructed).

    Attributes
    ----------
    ceiling_truth_m : float
    ceiling_rank : float
        Fractional rank (eq. SBC.2) of the truth among the thinned draws.
    ceiling_ess : float
        Effective sample size of the ceiling draws (all chains).
    ceiling_covered : ndarray of shape (len(LEVELS),), bool
        Truth inside the equal-tailed posterior interval of each level.
    ceiling_reported_covered : ndarray of shape (len(LEVELS),), bool
        Truth inside the reported ``height_m +- z height_std_m`` (``z`` the normal
        quantile of the level: 0.994, 1.960).
    nearest_truth_m, nearest_rank, nearest_ess : ndarray of shape (num_wedges,)
    nearest_covered, nearest_reported_covered : ndarray of shape (num_wedges, len(LEVELS))
        As for the ceiling; *reported* is the reconstruction's nearest facet in the wedge,
        ``distance_m +- z std["distance_m"]`` (not covered if it reports no facet there).
    max_rhat : float
        Worst split R-hat the reconstruction reports (facet count, ceiling, log posterior).
    runtime_s : float
    """

    ceiling_truth_m: float
    ceiling_rank: float
    ceiling_ess: float
    ceiling_covered: np.ndarray
    ceiling_reported_covered: np.ndarray
    nearest_truth_m: np.ndarray
    nearest_rank: np.ndarray
    nearest_ess: np.ndarray
    nearest_covered: np.ndarray
    nearest_reported_covered: np.ndarray
    max_rhat: float
    runtime_s: float


def _inside(x: float, lo: float, hi: float) -> bool:
    return bool(lo <= x <= hi)


def calibrate_room(
    result: Reconstruction,
    draws: PosteriorDraws,
    ceiling_truth_m: float,
    nearest_truth_m: np.ndarray,
    rng: np.random.Generator | int | None = None,
) -> RoomCalibration:
    """Ranks (thinned draws) and interval coverage (all draws) of one room.

    Parameters
    ----------
    result, draws : from :func:`reconstruct_with_draws`
    ceiling_truth_m : float
    nearest_truth_m : ndarray of shape (num_wedges,)
        Aligned with ``draws.wedge_index``.
    rng : Generator, int or None
        For the rank randomisation.
    """
    rng = np.random.default_rng(rng)
    z = [float(stats.norm.ppf(0.5 * (1 + lv))) for lv in LEVELS]

    def hits(truth: float, samples: np.ndarray) -> np.ndarray:
        return np.array([_inside(truth, *central_interval(samples, lv)) for lv in LEVELS])

    c = draws.ceiling_height_m
    ceil_rank = fractional_rank(ceiling_truth_m, thin_to_independent(c), rng)
    ce = result.ceiling
    ceil_rep = np.array(
        [
            _inside(
                ceiling_truth_m,
                ce.height_m - zz * ce.height_std_m,
                ce.height_m + zz * ce.height_std_m,
            )
            for zz in z
        ]
    )
    nearest_facet = {}
    for f in result.facets:
        if f.wedge not in nearest_facet or f.distance_m < nearest_facet[f.wedge].distance_m:
            nearest_facet[f.wedge] = f
    num_wedges = draws.wedge_index.size
    ranks, ess = np.zeros(num_wedges), np.zeros(num_wedges)
    covered = np.zeros((num_wedges, len(LEVELS)), bool)
    reported = np.zeros((num_wedges, len(LEVELS)), bool)
    for i, w in enumerate(draws.wedge_index):
        x = draws.nearest_range_m[:, :, i]
        truth = float(nearest_truth_m[i])
        ranks[i] = fractional_rank(truth, thin_to_independent(x), rng)
        ess[i] = effective_sample_size(x)
        covered[i] = hits(truth, x)
        f = nearest_facet.get(int(w))
        if f is not None:
            sd = f.std["distance_m"]
            reported[i] = [
                _inside(truth, f.distance_m - zz * sd, f.distance_m + zz * sd) for zz in z
            ]
    rhat = result.diagnostics.get("rhat", {})
    return RoomCalibration(
        ceiling_truth_m=float(ceiling_truth_m),
        ceiling_rank=ceil_rank,
        ceiling_ess=effective_sample_size(c),
        ceiling_covered=hits(ceiling_truth_m, c),
        ceiling_reported_covered=ceil_rep,
        nearest_truth_m=np.asarray(nearest_truth_m, float),
        nearest_rank=ranks,
        nearest_ess=ess,
        nearest_covered=covered,
        nearest_reported_covered=reported,
        max_rhat=max(
            (float(v) for v in rhat.values() if v is not None and v == v), default=math.nan
        ),
        runtime_s=float(result.runtime_s),
    )


class StudySummary(NamedTuple):
    """The calibration of a set of simulated rooms.

    Attributes
    ----------
    num_rooms : int
    ceiling_uniformity : UniformityTest
        Of the rooms' ceiling ranks (independent: one per room).
    nearest_uniformity : UniformityTest
        Of one nearest-range rank per room, from a wedge drawn uniformly (independent).
    nearest_pooled_uniformity : UniformityTest
        Of every wedge's rank. Wedges of one room share the data scale, the ceiling and
        walls, so these ranks are correlated and the p-values are optimistic about
        independence: read them as descriptive.
    ceiling_coverage, ceiling_reported_coverage : tuple of CoverageEstimate
        Per level of :data:`LEVELS`: posterior intervals; reported mean +- z std.
    nearest_coverage, nearest_reported_coverage : tuple of CoverageEstimate
        The same over every (room, wedge), pooled (correlated within a room).
    median_ceiling_ess, median_nearest_ess : float
        Medians over rooms (and wedges) of the effective sample sizes, ignoring
        constant traces.
    stuck_fraction : float
        Fraction of (room, wedge) nearest-range traces that never changed.
    """

    num_rooms: int
    ceiling_uniformity: UniformityTest
    nearest_uniformity: UniformityTest
    nearest_pooled_uniformity: UniformityTest
    ceiling_coverage: tuple[CoverageEstimate, ...]
    ceiling_reported_coverage: tuple[CoverageEstimate, ...]
    nearest_coverage: tuple[CoverageEstimate, ...]
    nearest_reported_coverage: tuple[CoverageEstimate, ...]
    median_ceiling_ess: float
    median_nearest_ess: float
    stuck_fraction: float


def summarise(
    rooms: list[RoomCalibration], rng: np.random.Generator | int | None = None
) -> StudySummary:
    """Uniformity tests and coverage over rooms; ``rng`` picks each room's test wedge."""
    rng = np.random.default_rng(rng)
    if len(rooms) < 2:
        raise ErtiError("summarise needs at least two rooms")
    pick = np.array([r.nearest_rank[rng.integers(r.nearest_rank.size)] for r in rooms])
    cover_c = np.array([r.ceiling_covered for r in rooms])
    cover_cr = np.array([r.ceiling_reported_covered for r in rooms])
    cover_n = np.concatenate([r.nearest_covered for r in rooms])
    cover_nr = np.concatenate([r.nearest_reported_covered for r in rooms])
    nearest_ess = np.concatenate([r.nearest_ess for r in rooms])
    return StudySummary(
        num_rooms=len(rooms),
        ceiling_uniformity=uniformity_test(np.array([r.ceiling_rank for r in rooms])),
        nearest_uniformity=uniformity_test(pick),
        nearest_pooled_uniformity=uniformity_test(np.concatenate([r.nearest_rank for r in rooms])),
        ceiling_coverage=tuple(coverage(cover_c[:, j], lv) for j, lv in enumerate(LEVELS)),
        ceiling_reported_coverage=tuple(
            coverage(cover_cr[:, j], lv) for j, lv in enumerate(LEVELS)
        ),
        nearest_coverage=tuple(coverage(cover_n[:, j], lv) for j, lv in enumerate(LEVELS)),
        nearest_reported_coverage=tuple(
            coverage(cover_nr[:, j], lv) for j, lv in enumerate(LEVELS)
        ),
        median_ceiling_ess=float(np.nanmedian([r.ceiling_ess for r in rooms])),
        median_nearest_ess=float(np.nanmedian(nearest_ess)),
        stuck_fraction=float(np.mean(np.isnan(nearest_ess))),
    )
