"""The canonical ERTI measurement.

Every reader (the 2020 ``.mat`` files, erti's HDF5 format, the simulator) returns a
:class:`Measurement`; every later stage (preprocessing, inference, plotting) takes one.
Construction validates the data, so a ``Measurement`` that exists is a sane one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from erti.constants import (
    DEFAULT_SPOT_SPAN_RAD,
    MAX_BIN_WIDTH_S,
    MAX_DWELL_S,
    MAX_TOTAL_COUNTS,
    MAX_WINDOW_S,
    MIN_BIN_WIDTH_S,
    MIN_DWELL_S,
    SPEED_OF_LIGHT_M_PER_S,
)
from erti.errors import ErtiError
from erti.scene import Scene

__all__ = ["Measurement", "Provenance", "default_spot_angles_rad", "max_irf_samples"]


def max_irf_samples(num_bins: int) -> int:
    """Most samples an instrument response of a ``num_bins``-bin measurement may have:
    ``max(2 num_bins + 1, 1001)`` (twice the window; a longer one is not a response of
    this measurement, and a huge one would only cost time: docs/limits.md)."""
    return max(2 * int(num_bins) + 1, 1001)


@dataclass(frozen=True)
class Provenance:
    """Where a measurement came from.

    Attributes
    ----------
    source : str
        The file it was read from (or ``"simulated"``, ``"memory"``).
    format : str
        ``"erti2020-mat"``, ``"erti-hdf5"``, ``"simulated"``, ...
    reader_version : str
        erti version that read or produced it.
    notes : str
        Free text: assumptions made while reading (e.g. default spot angles).
    """

    source: str = "memory"
    format: str = "memory"
    reader_version: str = ""
    notes: str = ""


def default_spot_angles_rad(num_spots: int, span_rad: float = DEFAULT_SPOT_SPAN_RAD) -> np.ndarray:
    """Spot polar angles for files that do not store them.

    The 2020 convention (docs/data-format.md, "Spot angles"): the ``L = num_spots - 1``
    wedges lie evenly from azimuth pi down to ``pi - span_rad``, so spot ``k`` sits at
    floor polar angle ``phi_k = -k * span_rad / L``.

    Parameters
    ----------
    num_spots : int
        Number of illumination spots, >= 2.
    span_rad : float
        Total azimuthal span of the wedges (rad), in (0, pi].

    Returns
    -------
    ndarray of shape (num_spots,)
        Polar angles (rad), from 0 down to ``-span_rad``.
    """
    if num_spots < 2:
        raise ErtiError(f"need at least 2 spots, got {num_spots}")
    if not 0 < span_rad <= np.pi:
        raise ErtiError(f"spot span must lie in (0, pi] rad, got {span_rad}")
    return -np.arange(num_spots) * (span_rad / (num_spots - 1))


@dataclass(frozen=True, eq=False)
class Measurement:
    """ERTI photon-count histograms, one per illumination spot, with their geometry.

    Attributes
    ----------
    counts : ndarray of shape (num_spots, num_bins), int64
        Photon counts per spot (scan order, spot 0 first) and time bin. Non-negative.
    bin_width_s : float
        Histogram bin width (s), > 0.
    spot_angles_rad : ndarray of shape (num_spots,)
        Floor polar angle ``phi_k`` of each spot (rad) in [-pi, 0]; strictly decreasing.
        Spot ``k`` sees the hidden azimuths ``[phi_k + pi, pi]``; wedge ``k`` is
        ``[phi_{k+1} + pi, phi_k + pi]``.
    dwell_s : float
        Acquisition time per spot (s), > 0.
    first_bin_s : float or None
        Time of the leading edge of bin 0 relative to the laser pulse's return from the
        edge base (s); ``None`` if unknown (readers of the 2020 files set 0.0, the
        authors' own convention).
    irf : ndarray of shape (num_irf_bins,) or None
        Instrument response sampled at ``bin_width_s``, odd length, time zero at the
        centre sample, summing to 1.
    truth : Scene or None
        Ground-truth hidden scene, if known (simulations).
    provenance : Provenance
    """

    counts: np.ndarray
    bin_width_s: float
    spot_angles_rad: np.ndarray
    dwell_s: float
    first_bin_s: float | None = 0.0
    irf: np.ndarray | None = None
    truth: Scene | None = None
    provenance: Provenance = field(default_factory=Provenance)

    def __post_init__(self) -> None:
        src = self.provenance.source
        counts = np.asarray(self.counts)
        if counts.dtype.kind not in "biuf":
            raise ErtiError(f"{src}: counts must be numeric, got dtype {counts.dtype}")
        if counts.ndim != 2:
            raise ErtiError(f"{src}: counts must be 2-D (spots, bins), got shape {counts.shape}")
        if counts.shape[0] < 2:
            raise ErtiError(f"{src}: need at least 2 spots, got {counts.shape[0]}")
        if counts.shape[1] < 1:
            raise ErtiError(f"{src}: counts have no time bins")
        if counts.dtype.kind == "f":
            if not np.all(np.isfinite(counts)):
                raise ErtiError(f"{src}: counts contain NaN or infinite values")
            if np.any(counts != np.round(counts)):
                raise ErtiError(f"{src}: counts must be whole numbers of photons")
        elif counts.dtype.kind == "b":
            raise ErtiError(
                f"{src}: counts must be photon counts, got a logical (true/false) array"
            )
        elif counts.dtype.kind not in "iu":
            raise ErtiError(f"{src}: counts must be numeric, got dtype {counts.dtype}")
        if np.any(counts < 0):
            raise ErtiError(f"{src}: counts must be non-negative")
        total = float(np.sum(counts, dtype=np.float64))
        if total > MAX_TOTAL_COUNTS:
            raise ErtiError(
                f"{src}: the counts add up to {total:.4g} photons, more than 2**53 "
                "(sums of them would overflow or lose precision); not photon counts"
            )
        counts = counts.astype(np.int64)
        counts.setflags(write=False)
        object.__setattr__(self, "counts", counts)

        bw = float(self.bin_width_s)
        if not np.isfinite(bw) or bw <= 0:
            raise ErtiError(f"{src}: bin width must be a positive number of seconds, got {bw}")
        if not MIN_BIN_WIDTH_S <= bw <= MAX_BIN_WIDTH_S:
            raise ErtiError(
                f"{src}: bin width {bw:g} s is not a histogram bin (expected "
                f"{MIN_BIN_WIDTH_S:g} to {MAX_BIN_WIDTH_S:g} s; the 2020 files use 16 ps)"
            )
        if counts.shape[1] * bw > MAX_WINDOW_S:
            raise ErtiError(
                f"{src}: {counts.shape[1]} bins of {bw:g} s make a window of "
                f"{counts.shape[1] * bw:g} s, longer than {MAX_WINDOW_S:g} s"
            )
        object.__setattr__(self, "bin_width_s", bw)
        dwell = float(self.dwell_s)
        if not np.isfinite(dwell) or dwell <= 0:
            raise ErtiError(f"{src}: dwell must be a positive number of seconds, got {dwell}")
        if not MIN_DWELL_S <= dwell <= MAX_DWELL_S:
            raise ErtiError(
                f"{src}: dwell {dwell:g} s is implausible (expected {MIN_DWELL_S:g} to "
                f"{MAX_DWELL_S:g} s per spot)"
            )
        object.__setattr__(self, "dwell_s", dwell)
        if self.first_bin_s is not None:
            t0 = float(self.first_bin_s)
            if not np.isfinite(t0) or abs(t0) > MAX_WINDOW_S:
                raise ErtiError(
                    f"{src}: first_bin_s must be finite and within +-{MAX_WINDOW_S:g} s, got {t0}"
                )
            object.__setattr__(self, "first_bin_s", t0)

        angles = np.asarray(self.spot_angles_rad, dtype=float)
        if angles.shape != (counts.shape[0],):
            raise ErtiError(
                f"{src}: spot_angles_rad must have shape ({counts.shape[0]},), got {angles.shape}"
            )
        if not np.all(np.isfinite(angles)):
            raise ErtiError(f"{src}: spot angles contain NaN or infinite values")
        if np.any(angles > 1e-9) or np.any(angles < -np.pi - 1e-9):
            raise ErtiError(f"{src}: spot angles must lie in [-pi, 0] rad")
        if np.any(np.diff(angles) >= 0):
            raise ErtiError(f"{src}: spot angles must be strictly decreasing (scan order)")
        angles = angles.copy()
        angles.setflags(write=False)
        object.__setattr__(self, "spot_angles_rad", angles)

        if self.irf is not None:
            raw = np.asarray(self.irf)
            if raw.dtype.kind not in "iuf":  # true/false, text, complex: not a response
                raise ErtiError(f"{src}: irf must be numeric samples, got dtype {raw.dtype}")
            irf = raw.astype(float)
            if irf.ndim != 1 or irf.size % 2 != 1:
                raise ErtiError(f"{src}: irf must be 1-D with an odd number of samples")
            longest = max_irf_samples(counts.shape[1])
            if irf.size > longest:
                raise ErtiError(
                    f"{src}: irf has {irf.size} samples, more than {longest} (twice the "
                    f"{counts.shape[1]}-bin window): not an instrument response of this "
                    "measurement"
                )
            if not np.all(np.isfinite(irf)) or np.any(irf < 0) or irf.sum() <= 0:
                raise ErtiError(f"{src}: irf must be finite, non-negative and not all zero")
            # Normalise only if needed, so that validation is idempotent (replace() and
            # file round trips must not nudge the last bits of an already-unit IRF).
            if abs(irf.sum() - 1.0) > 1e-12:
                irf = irf / irf.sum()
            else:
                irf = irf.copy()
            irf.setflags(write=False)
            object.__setattr__(self, "irf", irf)

    # --- derived quantities -------------------------------------------------------
    @property
    def num_spots(self) -> int:
        """Number of illumination spots."""
        return int(self.counts.shape[0])

    @property
    def num_bins(self) -> int:
        """Number of time bins per histogram."""
        return int(self.counts.shape[1])

    @property
    def num_wedges(self) -> int:
        """Number of hidden wedges, ``num_spots - 1``."""
        return self.num_spots - 1

    @property
    def wedge_edges_rad(self) -> np.ndarray:
        """ndarray of shape (num_wedges, 2): ``[theta_min, theta_max]`` azimuths (rad)."""
        a = self.spot_angles_rad + np.pi
        return np.stack([a[1:], a[:-1]], axis=1)

    def bin_edges_s(self) -> np.ndarray:
        """ndarray of shape (num_bins + 1,): bin edge times (s); unknown offset taken as 0."""
        t0 = 0.0 if self.first_bin_s is None else self.first_bin_s
        return t0 + self.bin_width_s * np.arange(self.num_bins + 1)

    def bin_centers_range_m(self) -> np.ndarray:
        """ndarray of shape (num_bins,): one-way range ``c t / 2`` at bin centres (m)."""
        edges = self.bin_edges_s()
        return 0.25 * SPEED_OF_LIGHT_M_PER_S * (edges[:-1] + edges[1:])

    def replace(self, **changes) -> Measurement:
        """A copy with some fields changed (validated again)."""
        fields = {
            "counts": self.counts,
            "bin_width_s": self.bin_width_s,
            "spot_angles_rad": self.spot_angles_rad,
            "dwell_s": self.dwell_s,
            "first_bin_s": self.first_bin_s,
            "irf": self.irf,
            "truth": self.truth,
            "provenance": self.provenance,
        }
        fields.update(changes)
        return Measurement(**fields)
