"""Preprocessing: rebinning, cropping and differencing of ERTI histograms.

Pure functions: each returns a new :class:`~erti.measurement.Measurement` or
:class:`WedgeSignals` and leaves its input untouched.

Differencing (Rapp et al. 2020): ``y_k = m_{k+1} - m_k`` keeps only the light of
hidden wedge ``k``; each bin is a Skellam variable (difference of two independent
Poisson counts) whose variance ``m_{k+1} + m_k`` is estimated from the counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from erti.constants import SPEED_OF_LIGHT_M_PER_S
from erti.errors import ErtiError
from erti.irf import rebin_irf
from erti.measurement import Measurement

__all__ = [
    "CORRUPTED_FIRST_WEDGE_NEIGHBOURS",
    "CORRUPTED_FIRST_WEDGE_RATIO",
    "WedgeSignals",
    "crop_time",
    "detect_corrupted_first_wedge",
    "difference",
    "drop_first_wedge",
    "rebin_irf",
    "rebin_spots",
    "rebin_time",
    "select_wedges",
    "wedge_snr",
]

#: Default threshold of :func:`detect_corrupted_first_wedge`. On the 24 experimental
#: 2020 files the first wedge's total over the median of wedges 1-5 is 0.78-1.48 except
#: in the four ``mannequins_*`` files (3.69-3.94); the same statistic for interior
#: wedges ``k`` (over wedges ``k+1 .. k+5``) has 99th percentile 2.03.
CORRUPTED_FIRST_WEDGE_RATIO = 2.5

#: Number of following wedges whose median total is the reference.
CORRUPTED_FIRST_WEDGE_NEIGHBOURS = 5


def _positive_int(value: int, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ErtiError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def rebin_time(meas: Measurement, factor: int) -> Measurement:
    """Sum groups of ``factor`` adjacent time bins.

    Parameters
    ----------
    meas : Measurement
    factor : int
        Number of bins summed into one, >= 1. An incomplete group at the end is dropped.

    Returns
    -------
    Measurement
        ``num_bins // factor`` bins of width ``factor * bin_width_s``; ``first_bin_s``
        unchanged; IRF resampled with :func:`erti.irf.rebin_irf`.
    """
    factor = _positive_int(factor, "time rebin factor")
    num_new = meas.num_bins // factor
    if num_new < 1:
        raise ErtiError(f"{meas.provenance.source}: cannot rebin {meas.num_bins} bins by {factor}")
    counts = meas.counts[:, : num_new * factor].reshape(meas.num_spots, num_new, factor)
    return meas.replace(
        counts=counts.sum(axis=2),
        bin_width_s=meas.bin_width_s * factor,
        irf=None if meas.irf is None else rebin_irf(meas.irf, factor),
    )


def rebin_spots(meas: Measurement, factor: int) -> Measurement:
    """Sum groups of ``factor`` adjacent spots (the coarse level of the 2020 sampler).

    Parameters
    ----------
    meas : Measurement
    factor : int
        Number of spots summed into one, >= 1. An incomplete group at the end is dropped.

    Returns
    -------
    Measurement
        ``num_spots // factor`` spots (at least 2); each new spot angle is the mean of
        its group's angles, so the wedges widen accordingly.
    """
    factor = _positive_int(factor, "spot rebin factor")
    num_new = meas.num_spots // factor
    if num_new < 2:
        raise ErtiError(
            f"{meas.provenance.source}: rebinning {meas.num_spots} spots by {factor} "
            "leaves fewer than 2 spots"
        )
    keep = num_new * factor
    counts = meas.counts[:keep].reshape(num_new, factor, meas.num_bins).sum(axis=1)
    angles = meas.spot_angles_rad[:keep].reshape(num_new, factor).mean(axis=1)
    return meas.replace(counts=counts, spot_angles_rad=angles)


def crop_time(meas: Measurement, start_s: float, stop_s: float) -> Measurement:
    """Keep the whole bins lying inside ``[start_s, stop_s]``.

    Parameters
    ----------
    meas : Measurement
        Must have a known ``first_bin_s`` (times are absolute).
    start_s, stop_s : float
        Time window (s), on the same clock as ``first_bin_s``.

    Returns
    -------
    Measurement
        With ``first_bin_s`` moved to the leading edge of the first kept bin.
    """
    src = meas.provenance.source
    if meas.first_bin_s is None:
        raise ErtiError(f"{src}: cannot crop by time: the time of bin 0 (first_bin_s) is unknown")
    if not (math.isfinite(start_s) and math.isfinite(stop_s)) or stop_s <= start_s:
        raise ErtiError(f"crop window must satisfy start < stop, got [{start_s}, {stop_s}] s")
    # Bin i covers [t0 + i dt, t0 + (i+1) dt]; a relative tolerance absorbs rounding.
    rel = (np.array([start_s, stop_s]) - meas.first_bin_s) / meas.bin_width_s
    first = max(0, math.ceil(rel[0] - 1e-9))
    stop = min(meas.num_bins, math.floor(rel[1] + 1e-9))
    if stop <= first:
        raise ErtiError(
            f"{src}: no whole bin lies inside [{start_s * 1e9:.4g}, {stop_s * 1e9:.4g}] ns"
        )
    return meas.replace(
        counts=meas.counts[:, first:stop],
        first_bin_s=meas.first_bin_s + first * meas.bin_width_s,
    )


@dataclass(frozen=True, eq=False)
class WedgeSignals:
    """Differenced histograms, one per hidden wedge.

    Attributes
    ----------
    y : ndarray of shape (num_wedges, num_bins), float64
        ``m_{k+1} - m_k`` (counts).
    variance : ndarray of shape (num_wedges, num_bins), float64
        Skellam variance estimate ``m_{k+1} + m_k``, floored at 1 count^2.
    lower, upper : ndarray of shape (num_wedges, num_bins), int64
        ``m_k`` and ``m_{k+1}``: the two Poisson counts, for the exact Skellam likelihood.
    wedge_edges_rad : ndarray of shape (num_wedges, 2)
        ``[theta_min, theta_max]`` azimuth of each wedge (rad).
    wedge_index : ndarray of shape (num_wedges,), int
        Index of each wedge in the original measurement (so dropped wedges are traceable).
    bin_width_s : float
        Bin width (s).
    first_bin_s : float
        Time of bin 0's leading edge (s); 0.0 if the measurement's was unknown.
    irf : ndarray of shape (num_irf_bins,) or None
        Instrument response on the same bins (odd length, centred, sum 1).
    """

    y: np.ndarray
    variance: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    wedge_edges_rad: np.ndarray
    wedge_index: np.ndarray
    bin_width_s: float
    first_bin_s: float
    irf: np.ndarray | None = None

    @property
    def num_wedges(self) -> int:
        """Number of wedges."""
        return int(self.y.shape[0])

    @property
    def num_bins(self) -> int:
        """Number of time bins."""
        return int(self.y.shape[1])

    def bin_edges_s(self) -> np.ndarray:
        """ndarray of shape (num_bins + 1,): bin edge times (s)."""
        return self.first_bin_s + self.bin_width_s * np.arange(self.num_bins + 1)

    def bin_centers_range_m(self) -> np.ndarray:
        """ndarray of shape (num_bins,): one-way range ``c t / 2`` at bin centres (m)."""
        edges = self.bin_edges_s()
        return 0.25 * SPEED_OF_LIGHT_M_PER_S * (edges[:-1] + edges[1:])


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def difference(meas: Measurement) -> WedgeSignals:
    """Difference adjacent spots: ``y_k = m_{k+1} - m_k`` (Rapp et al. 2020).

    Parameters
    ----------
    meas : Measurement

    Returns
    -------
    WedgeSignals
        ``num_spots - 1`` wedges, variance ``max(m_{k+1} + m_k, 1)``.
    """
    lower = np.array(meas.counts[:-1], dtype=np.int64)
    upper = np.array(meas.counts[1:], dtype=np.int64)
    return WedgeSignals(
        y=_frozen((upper - lower).astype(np.float64)),
        variance=_frozen(np.maximum(upper + lower, 1).astype(np.float64)),
        lower=_frozen(lower),
        upper=_frozen(upper),
        wedge_edges_rad=_frozen(np.array(meas.wedge_edges_rad, dtype=float)),
        wedge_index=_frozen(np.arange(meas.num_wedges)),
        bin_width_s=float(meas.bin_width_s),
        first_bin_s=0.0 if meas.first_bin_s is None else float(meas.first_bin_s),
        irf=meas.irf,
    )


def select_wedges(signals: WedgeSignals, index) -> WedgeSignals:
    """A subset of the wedges, keeping their original indices.

    Parameters
    ----------
    signals : WedgeSignals
    index : slice, int array or bool mask of shape (num_wedges,)
        Which wedges to keep; at least one.
    """
    sel = np.arange(signals.num_wedges)[index]
    sel = np.atleast_1d(sel)
    if sel.size == 0:
        raise ErtiError("wedge selection is empty: at least one wedge must remain")

    def take(a: np.ndarray) -> np.ndarray:
        return _frozen(np.array(a[sel]))

    return WedgeSignals(
        y=take(signals.y),
        variance=take(signals.variance),
        lower=take(signals.lower),
        upper=take(signals.upper),
        wedge_edges_rad=take(signals.wedge_edges_rad),
        wedge_index=take(signals.wedge_index),
        bin_width_s=signals.bin_width_s,
        first_bin_s=signals.first_bin_s,
        irf=signals.irf,
    )


def drop_first_wedge(signals: WedgeSignals) -> WedgeSignals:
    """All wedges but the first (see :func:`detect_corrupted_first_wedge`)."""
    if signals.num_wedges < 2:
        raise ErtiError("cannot drop the first wedge: it is the only one")
    return select_wedges(signals, slice(1, None))


def wedge_snr(signals: WedgeSignals) -> np.ndarray:
    """Signal-to-noise ratio of each wedge's differenced signal.

    ``SNR_k = sum_t y_k[t] / sqrt(sum_t variance_k[t])``: the total wedge signal over
    its standard deviation under the Skellam noise model (the simulator calibrates
    photon levels with the same definition).

    Returns
    -------
    ndarray of shape (num_wedges,)
        Dimensionless; negative where the difference sums below zero.
    """
    return signals.y.sum(axis=1) / np.sqrt(signals.variance.sum(axis=1))


def detect_corrupted_first_wedge(
    signals: WedgeSignals,
    ratio: float = CORRUPTED_FIRST_WEDGE_RATIO,
    num_neighbours: int = CORRUPTED_FIRST_WEDGE_NEIGHBOURS,
) -> bool:
    """Whether the first wedge's signal looks corrupted by the wall edge itself.

    Rule: flagged if ``total_0 > ratio * reference``, where ``total_k = sum_t y_k[t]``
    and ``reference = max(median(total_1 .. total_n), 3 sqrt(sum_t variance_0[t]))``
    with ``n = num_neighbours``. The noise floor keeps a pure-noise first wedge next to
    empty neighbours from being flagged.

    Measured on the 24 experimental 2020 files (``erti info``): the ratio
    ``total_0 / median(total_1..5)`` is 3.69-3.94 for the four ``mannequins_*`` files
    (flagged) and 0.78-1.48 for all others (not flagged). Interior wedges show the same
    statistic up to 2.0 at the 99th percentile, hence the default threshold 2.5.

    Parameters
    ----------
    signals : WedgeSignals
    ratio : float
        Threshold on ``total_0 / reference``.
    num_neighbours : int
        How many following wedges form the reference.

    Returns
    -------
    bool
        False if there are fewer than 2 wedges.
    """
    if signals.num_wedges < 2:
        return False
    totals = signals.y.sum(axis=1)
    neighbours = totals[1 : 1 + _positive_int(num_neighbours, "num_neighbours")]
    noise_floor = 3.0 * math.sqrt(float(signals.variance[0].sum()))
    reference = max(float(np.median(neighbours)), noise_floor)
    return bool(totals[0] > ratio * reference)
