"""How well a reconstruction explains the data: per-wedge differences against the model."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from erti.errors import ErtiError
from erti.measurement import Measurement
from erti.reconstruction import Reconstruction

__all__ = ["model_transients", "plot_fit", "wedge_signals_for"]


def wedge_signals_for(result: Reconstruction, measurement: Measurement):
    """The differenced data at the resolution the result was computed at.

    The measurement is rebinned in time by ``result.model["time_rebin"]`` (if present
    and > 1), then differenced (:func:`erti.preprocess.difference`).

    Raises
    ------
    ErtiError
        If the numbers of wedges of the data and the result differ.
    """
    from erti import preprocess

    factor = int(result.model.get("time_rebin") or 1)
    meas = preprocess.rebin_time(measurement, factor) if factor > 1 else measurement
    signals = preprocess.difference(meas)
    num_wedges = np.asarray(signals.y).shape[0]
    index = np.array([w.index for w in result.wedges])
    left_out = bool(result.model.get("spots_left_out"))
    if left_out and index.size and index.min() >= 0 and index.max() < num_wedges:
        # the reconstruction left a corrupted first wedge out: show the wedges it kept
        return preprocess.select_wedges(signals, index)
    if num_wedges != len(result.wedges):
        raise ErtiError(
            f"{measurement.provenance.source}: {num_wedges} wedges in the data but "
            f"{len(result.wedges)} in the reconstruction {result.input!r}"
        )
    return signals


def model_transients(
    result: Reconstruction,
    first_bin_s: float,
    bin_width_s: float,
    num_bins: int,
    measured_irf: np.ndarray | None = None,
) -> np.ndarray:
    """Each wedge's model transient (1/m^2) under ``result.model``'s settings.

    Uses ``width_factor`` (default 1) and the instrument response the reconstruction
    used: the measurement's own (``measured_irf``, at ``bin_width_s``) when
    ``result.model["irf_from_measurement"]``, else a Gaussian of ``irf_fwhm_s`` if set
    (:func:`erti.irf.gaussian_irf`).

    Returns
    -------
    ndarray of shape (num_wedges, num_bins)
    """
    from erti.forward import wedge_transient
    from erti.irf import gaussian_irf

    model = result.model
    width_factor = float(model.get("width_factor") or 1.0)
    fwhm = model.get("irf_fwhm_s")
    irf = gaussian_irf(float(fwhm), bin_width_s) if fwhm else None
    if model.get("irf_from_measurement") and measured_irf is not None:
        irf = measured_irf
    ceiling = None if result.ceiling is None else (result.ceiling.height_m, result.ceiling.albedo)
    out = np.zeros((len(result.wedges), num_bins))
    for k, w in enumerate(result.wedges):
        rows = [
            [f.distance_m, f.height_m, f.albedo, f.orientation_rad]
            for f in result.facets
            if f.wedge == w.index
        ]
        out[k] = wedge_transient(
            np.asarray(rows, dtype=float).reshape(-1, 4),
            ceiling,
            0.5 * (w.theta_max_rad - w.theta_min_rad),
            first_bin_s,
            bin_width_s,
            num_bins,
            irf,
            width_factor=width_factor,
        )
    return out


def _weighted_gain(y: np.ndarray, variance: np.ndarray, transient: np.ndarray) -> float:
    """Global gain minimising sum (y - g m)^2 / var:  g = sum(y m / var) / sum(m^2 / var)."""
    ok = variance > 0
    w = np.where(ok, 1.0 / np.where(ok, variance, 1.0), 0.0)
    den = float(np.sum(w * transient**2))
    return float(np.sum(w * y * transient)) / den if den > 0 else 0.0


def plot_fit(
    result: Reconstruction, measurement: Measurement, *, max_range_m: float | None = None
) -> Figure:
    """Per-wedge panels: the differenced data, its +-1 sigma band, and the model.

    The data are ``y_k = m_{k+1} - m_k`` (rebinned as ``result.model["time_rebin"]``)
    with the band ``+- sqrt(variance)``; the model is ``gain * wedge_transient(...)``
    with the result's ceiling, facets, ``width_factor`` and IRF. If
    ``result.model["gain"]`` is missing or None, one global gain is fitted to all wedges
    by weighted least squares (weights 1/variance) and the figure says so.

    Parameters
    ----------
    result : Reconstruction
    measurement : Measurement
    max_range_m : float, optional
        Right end of the range axis (m); default: 1.5 m past the farthest facet and at
        least the ceiling height plus 3 m, within the data.

    Returns
    -------
    matplotlib.figure.Figure
        One axes per wedge, in a grid, x axis the one-way range (m).
    """
    signals = wedge_signals_for(result, measurement)
    y = np.asarray(signals.y, dtype=float)
    var = np.asarray(signals.variance, dtype=float)
    num_wedges, num_bins = y.shape
    r = np.asarray(signals.bin_centers_range_m())
    transients = model_transients(
        result, signals.first_bin_s, signals.bin_width_s, num_bins, signals.irf
    )

    gain_value: Any = result.model.get("gain")
    if gain_value is None:
        gain = _weighted_gain(y, var, transients)
        gain_note = f"gain fitted here by weighted least squares: {gain:.4g} counts m^2"
    else:
        gain = float(gain_value)
        gain_note = f"gain {gain:.4g} counts m^2 (from the result)"
    expected = gain * transients

    far = max([f.distance_m for f in result.facets] + [0.0])
    ceil_h = result.ceiling.height_m if result.ceiling is not None else 0.0
    if max_range_m is None:
        max_range_m = max(far + 1.5, ceil_h + 3.0)
    max_range_m = min(float(max_range_m), float(r[-1]))
    shown = r <= max_range_m

    ncols = min(num_wedges, max(1, math.ceil(math.sqrt(num_wedges * 1.6))))
    nrows = math.ceil(num_wedges / ncols)
    fig = Figure(figsize=(2.1 * ncols, 1.45 * nrows + 0.8), layout="constrained")
    axes = fig.subplots(nrows, ncols, sharex=True, squeeze=False)
    sigma = np.sqrt(np.clip(var, 0.0, None))
    for k in range(nrows * ncols):
        ax = axes.flat[k]
        if k >= num_wedges:
            fig.delaxes(ax)
            continue
        ax.fill_between(
            r[shown], (y[k] - sigma[k])[shown], (y[k] + sigma[k])[shown], color="0.8", lw=0
        )
        ax.plot(r[shown], y[k][shown], color="0.25", lw=0.6)
        ax.plot(r[shown], expected[k][shown], color="tab:red", lw=1.0)
        for f in result.facets:
            if f.wedge == result.wedges[k].index:
                ax.axvline(f.distance_m, color="tab:blue", lw=0.5, ls=":")
        ax.text(
            0.97,
            0.9,
            f"w{result.wedges[k].index}",
            transform=ax.transAxes,
            ha="right",
            va="top",
            fontsize=7,
        )
        ax.tick_params(labelsize=6)
        ax.set_xlim(float(r[0]), max_range_m)
    # Panels above an empty grid slot are the lowest of their column: label their x axis.
    for k in range(max(0, num_wedges - ncols), num_wedges):
        if k + ncols >= num_wedges:
            axes.flat[k].xaxis.set_tick_params(labelbottom=True)
    fig.supxlabel("range c t / 2 (m)", fontsize=9)
    fig.supylabel("counts per bin (difference)", fontsize=9)
    fig.suptitle(
        f"fit: data (grey, +-1 sigma band) and model (red), {num_wedges} wedges; {gain_note}",
        fontsize=9,
    )
    return fig
