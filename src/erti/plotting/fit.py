"""How well a reconstruction explains the data: per-wedge differences against the model."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from erti.errors import ErtiError
from erti.measurement import Measurement
from erti.reconstruction import Reconstruction

__all__ = ["model_transients", "nuisance_part", "plot_fit", "wedge_rows", "wedge_signals_for"]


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


def wedge_rows(result: Reconstruction, wedge: int) -> np.ndarray:
    """Facet rows ``[distance_m, height_m, albedo, orientation_rad]`` of the result's
    wedge with index ``wedge`` (the forward model's physical rows), shape (m, 4)."""
    rows = [
        [f.distance_m, f.height_m, f.albedo, f.orientation_rad]
        for f in result.facets
        if f.wedge == wedge
    ]
    return np.asarray(rows, dtype=float).reshape(-1, 4)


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
        out[k] = wedge_transient(
            wedge_rows(result, w.index),
            ceiling,
            0.5 * (w.theta_max_rad - w.theta_min_rad),
            first_bin_s,
            bin_width_s,
            num_bins,
            irf,
            width_factor=width_factor,
        )
    return out


def nuisance_part(
    result: Reconstruction, measurement: Measurement, facet_model: np.ndarray | None = None
) -> np.ndarray | None:
    """The nuisance terms at their posterior means (counts), shape (num_wedges, num_bins).

    Rebuilds the fine level's nuisance columns (:mod:`erti.inference.nuisance`) from the
    measurement with the result's settings, gain and ceiling, and weights them with
    ``result.model["nuisance"]["posterior_mean"]``. The interreflection tail's column is
    the facet model (``facet_model``, counts, shape (num_wedges, num_bins)) convolved with
    the tail's kernel (docs/model.md, N.6); the occluded ceiling's (N.8) the free
    ceiling's light minus the ceiling's behind the result's facets. ``None`` if the result
    has no nuisance terms (or was made by a version without them), or has the tail and no
    ``facet_model``.
    """
    from erti.inference.init import prepare_level
    from erti.inference.settings import ReconstructionSettings

    nuis = result.model.get("nuisance") or {}
    means = nuis.get("posterior_mean") or {}
    names = list(nuis.get("terms") or [])
    if not names or any(n not in means for n in names) or result.ceiling is None:
        return None
    try:
        settings = ReconstructionSettings.from_mapping(
            {k: v for k, v in result.settings.items() if k != "seed"}
        )
    except ErtiError:
        return None
    meas = measurement
    if result.model.get("spots_left_out"):
        meas = meas.replace(counts=meas.counts[1:], spot_angles_rad=meas.spot_angles_rad[1:])
    data, guess = prepare_level(
        meas,
        settings,
        gain=float(result.model["gain"]),
        ceiling=(result.ceiling.height_m, result.ceiling.albedo),
    )
    dependent = ("interreflection", "occluded_ceiling", *(("relay_band",) if data.band_std else ()))
    fixed = [n for n in names if n not in dependent]
    if guess.nuisance is None or list(guess.nuisance.names) != fixed:
        return None
    out = np.zeros(data.y.shape)
    if fixed:
        beta = np.array([means[n] for n in fixed], dtype=float).T  # (L, J)
        if beta.shape[0] != data.num_wedges:
            return None
        out += np.einsum("lj,ljt->lt", beta, data.nuis_basis)
    if "interreflection" in names:
        from erti.inference.posterior import tail_into

        rho = np.asarray(means["interreflection"], dtype=float)
        if facet_model is None or facet_model.shape != out.shape or rho.shape[0] != out.shape[0]:
            return None
        col = np.zeros(out.shape[1])
        for k in range(out.shape[0]):
            model_k = np.ascontiguousarray(facet_model[k], dtype=float)
            tail_into(col, model_k, data.tail_decay, data.tail_efficiency)
            out[k] += rho[k] * col
    if "occluded_ceiling" in names:
        # N.8: the free ceiling minus the ceiling behind the result's facets
        import dataclasses

        zeta = np.asarray(means["occluded_ceiling"], dtype=float)
        if zeta.shape[0] != out.shape[0]:
            return None
        axis = (data.first_bin_s, data.bin_width_s, data.num_bins, data.irf)
        full = model_transients(result, *axis)
        free = model_transients(dataclasses.replace(result, facets=()), *axis)
        walls = model_transients(dataclasses.replace(result, ceiling=None), *axis)
        eff = data.tail_efficiency if data.tail_efficiency.shape[0] == data.num_bins else 1.0
        hidden = free - (full - walls)
        out += zeta[:, None] * data.gain * eff * hidden
    if "relay_band" in names and data.band_std:
        # N.7, following the facets: the column of the result's facets, as the likelihood's
        from erti.inference.levels import build_posterior
        from erti.inference.transforms import transformed_rows

        amp = np.asarray(means["relay_band"], dtype=float)
        if amp.shape[0] != out.shape[0]:
            return None
        post = build_posterior(data, settings)
        for k, w in enumerate(result.wedges):
            rows = transformed_rows(wedge_rows(result, w.index), post.grid)
            out[k] += amp[k] * post.band_column(k, rows, result.ceiling.height_m)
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
    """Per-wedge panels: the differenced data, its +-1 sigma band, the model, residuals.

    The data are ``y_k = m_{k+1} - m_k`` (rebinned as ``result.model["time_rebin"]``)
    with the band ``+- sqrt(variance)``; the model is ``gain * wedge_transient(...)``
    with the result's ceiling, facets, ``width_factor`` and IRF. If
    ``result.model["gain"]`` is missing or None, one global gain is fitted to all wedges
    by weighted least squares (weights 1/variance) and the figure says so. The model
    includes the nuisance terms at their posterior means (:func:`nuisance_part`) when
    the result has them. A strip at the foot of each panel (an inset axes) shows the
    normalised residuals ``(y - model) / sigma`` on a fixed +-5 scale, with the wedge's
    chi^2/dof from ``result.diagnostics["fit"]`` when present.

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
    nuisance = nuisance_part(result, measurement, expected) if gain_value is not None else None
    if nuisance is not None and nuisance.shape == expected.shape:
        expected = expected + nuisance
    sigma_all = np.sqrt(np.clip(var, 1.0, None))
    resid = np.where(var > 0, (y - expected) / sigma_all, 0.0)
    fit = result.diagnostics.get("fit") or {}
    wedge_chi2 = fit.get("wedge_chi2_per_dof")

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
        # residual strip: the lower 30 % of the panel, data pushed above it
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo - 0.45 * (hi - lo), hi)
        inset = ax.inset_axes([0.0, 0.0, 1.0, 0.3], sharex=ax)
        inset.plot(r[shown], resid[k][shown], color="tab:purple", lw=0.4)
        inset.axhline(0.0, color="0.4", lw=0.4)
        inset.set_ylim(-5.0, 5.0)
        inset.set_yticks([])
        inset.patch.set_alpha(0.0)
        inset.tick_params(labelbottom=False, bottom=False)
        for side in ("top", "right", "left"):
            inset.spines[side].set_visible(False)
        if wedge_chi2 is not None and k < len(wedge_chi2):
            inset.text(
                0.97,
                0.95,
                f"chi2/dof {wedge_chi2[k]:.2f}",
                transform=inset.transAxes,
                ha="right",
                va="top",
                fontsize=5,
                color="tab:purple",
            )
    # Panels above an empty grid slot are the lowest of their column: label their x axis.
    for k in range(max(0, num_wedges - ncols), num_wedges):
        if k + ncols >= num_wedges:
            axes.flat[k].xaxis.set_tick_params(labelbottom=True)
    fig.supxlabel("range c t / 2 (m)", fontsize=9)
    fig.supylabel("counts per bin (difference)", fontsize=9)
    overall = fit.get("chi2_per_dof")
    chi2_note = f"; chi2/dof {overall:.3f}" if overall is not None else ""
    nuis_note = " incl. nuisance terms" if nuisance is not None else ""
    fig.suptitle(
        f"fit: data (grey, +-1 sigma band), model{nuis_note} (red), normalised residuals "
        f"(purple, +-5), {num_wedges} wedges; {gain_note}{chi2_note}",
        fontsize=9,
    )
    return fig
