"""Calibration of erti's posterior: simulation-based calibration and interval coverage.

* :mod:`erti.calibration.rooms`: the documented random-room generator, the room's facet
  form and model-consistent measurements;
* :mod:`erti.calibration.ranks`: rank statistics, thinning to independent draws,
  uniformity tests, interval coverage (Talts et al. 2018);
* :mod:`erti.calibration.pipeline`: the adapter to the reconstruction's posterior draws,
  the truths, the negative control and the per-room and per-study summaries.

docs/calibration.md describes the study (``studies/sbc.py``) and its results.
"""

from erti.calibration.pipeline import (
    LEVELS,
    PosteriorDraws,
    RoomCalibration,
    StudySummary,
    calibrate_room,
    facet_truth,
    overconfident,
    reconstruct_with_draws,
    room_seeds,
    scene_truth,
    summarise,
)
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
from erti.calibration.rooms import (
    RoomPrior,
    facetize,
    model_measurement,
    random_room,
    truncated_gamma,
    wedge_edges_rad,
)

__all__ = [
    "LEVELS",
    "CoverageEstimate",
    "PosteriorDraws",
    "RoomCalibration",
    "RoomPrior",
    "StudySummary",
    "UniformityTest",
    "calibrate_room",
    "central_interval",
    "coverage",
    "effective_sample_size",
    "facet_truth",
    "facetize",
    "fractional_rank",
    "model_measurement",
    "overconfident",
    "random_room",
    "reconstruct_with_draws",
    "room_seeds",
    "scene_truth",
    "summarise",
    "thin_to_independent",
    "truncated_gamma",
    "uniformity_test",
    "wedge_edges_rad",
]
