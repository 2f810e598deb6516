"""Settings of a live reconstruction: the instrument, the scan, the update budget."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from erti.constants import DEFAULT_SPOT_SPAN_RAD
from erti.errors import ErtiError
from erti.live._engine import ReconstructionSettings
from erti.measurement import Measurement

__all__ = ["LiveSettings"]


@dataclass(frozen=True, eq=False)
class LiveSettings:
    """How a live reconstruction reads spots and spends its time per spot.

    Instrument and scan
    -------------------
    num_bins : int
        Histogram bins per spot (every spot must have this many).
    bin_width_s : float
        Histogram bin width (s).
    first_bin_s : float
        Time of bin 0's leading edge after the pulse's return from the edge base (s).
    irf : ndarray of shape (n,) or None
        Instrument response at ``bin_width_s`` (odd length); None: the reconstruction
        settings' Gaussian ``irf_fwhm_s``.
    num_spots : int or None
        Spots expected in the scan (the live view shows the wedges still to come; a
        spot without an angle then sits at ``-j * span / (num_spots - 1)``).
    spot_step_rad : float or None
        Angular step between spots given without an angle; default
        ``DEFAULT_SPOT_SPAN_RAD / (num_spots - 1)``.
    source : str
        Name reported as the result's ``input``.

    Inference
    ---------
    reconstruction : ReconstructionSettings
        Prior, likelihood (Gaussian only), proposals, post-processing; its
        ``iterations``, ``chains`` and ``levels`` are not used.
    window_wedges : int
        Wedges sampled after a new spot: the new wedge and the ``window_wedges - 1``
        before it (the prior couples adjacent wedges).
    moves_per_spot : int
        Moves of that window run.
    refresh_every : int
        Every this many wedges, all wedges and the ceiling are sampled instead.
    refresh_moves_per_wedge : int
        Moves per wedge of such a refresh.
    final_moves_per_wedge : int
        Moves per wedge of :meth:`LiveReconstruction.finish`'s last refresh.
    samples_per_run : int
        Posterior samples recorded per run (each wedge's uncertainty comes from the
        last run that sampled it).
    burn_in_fraction : float
        Share of a run's moves before samples are recorded.
    """

    num_bins: int
    bin_width_s: float
    first_bin_s: float = 0.0
    irf: np.ndarray | None = None
    num_spots: int | None = None
    spot_step_rad: float | None = None
    source: str = "live"
    reconstruction: ReconstructionSettings = field(default_factory=ReconstructionSettings)
    window_wedges: int = 3
    moves_per_spot: int = 4000
    refresh_every: int = 8
    refresh_moves_per_wedge: int = 200
    final_moves_per_wedge: int = 3000
    samples_per_run: int = 40
    burn_in_fraction: float = 0.3

    def __post_init__(self) -> None:
        def need(ok: bool, key: str, what: str) -> None:
            if not ok:
                raise ErtiError(f"live settings: {key} must be {what}, got {getattr(self, key)!r}")

        need(isinstance(self.num_bins, int) and self.num_bins >= 2, "num_bins", "an integer >= 2")
        need(math.isfinite(self.bin_width_s) and self.bin_width_s > 0, "bin_width_s", "positive")
        need(math.isfinite(self.first_bin_s), "first_bin_s", "finite")
        need(
            self.num_spots is None or (isinstance(self.num_spots, int) and self.num_spots >= 2),
            "num_spots",
            "an integer >= 2 or None",
        )
        need(
            self.spot_step_rad is None or 0 < self.spot_step_rad < math.pi,
            "spot_step_rad",
            "in (0, pi) or None",
        )
        for key in (
            "window_wedges",
            "moves_per_spot",
            "refresh_every",
            "refresh_moves_per_wedge",
            "final_moves_per_wedge",
            "samples_per_run",
        ):
            need(isinstance(getattr(self, key), int) and getattr(self, key) >= 1, key, ">= 1")
        need(0 <= self.burn_in_fraction < 1, "burn_in_fraction", "in [0, 1)")
        need(
            self.reconstruction.likelihood == "gaussian",
            "reconstruction",
            "settings with the Gaussian likelihood (spots of unequal dwell)",
        )
        if self.irf is not None:
            irf = np.asarray(self.irf, dtype=float)
            if irf.ndim != 1 or irf.size % 2 != 1 or not np.all(np.isfinite(irf)):
                raise ErtiError("live settings: irf must be 1-D, finite, of odd length")
            object.__setattr__(self, "irf", irf / irf.sum())

    @property
    def default_step_rad(self) -> float:
        """Angular step between spots that come without an angle (rad)."""
        if self.spot_step_rad is not None:
            return self.spot_step_rad
        num = self.num_spots or 45
        return DEFAULT_SPOT_SPAN_RAD / (num - 1)

    def replace(self, **changes) -> LiveSettings:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_measurement(cls, meas: Measurement, **changes) -> LiveSettings:
        """Settings to replay ``meas`` spot by spot (instrument and spot count from it)."""
        base = {
            "num_bins": meas.num_bins,
            "bin_width_s": meas.bin_width_s,
            "first_bin_s": 0.0 if meas.first_bin_s is None else meas.first_bin_s,
            "irf": meas.irf,
            "num_spots": meas.num_spots,
            "source": meas.provenance.source,
        }
        base.update(changes)
        return cls(**base)
