"""The raw histograms of every spot as one image."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
from matplotlib.colors import LogNorm, PowerNorm
from matplotlib.figure import Figure

from erti.errors import ErtiError
from erti.measurement import Measurement

__all__ = ["plot_measurement"]


def plot_measurement(measurement: Measurement, *, scale: Literal["log", "sqrt"] = "log") -> Figure:
    """Image of the photon-count histograms: range (x) by spot (y).

    Parameters
    ----------
    measurement : Measurement
    scale : {"log", "sqrt"}
        Colour scale: logarithmic in ``counts + 1``, or square root of the counts.

    Returns
    -------
    matplotlib.figure.Figure
        One image axes (x: one-way range ``c t / 2`` in metres at the bin centres;
        y: spot index in scan order) and one colour bar axes.
    """
    if scale not in ("log", "sqrt"):
        raise ErtiError(f"scale must be 'log' or 'sqrt', got {scale!r}")
    counts = np.asarray(measurement.counts, dtype=float)
    r = measurement.bin_centers_range_m()
    half = 0.5 * (r[1] - r[0]) if r.size > 1 else 0.5
    extent = (r[0] - half, r[-1] + half, measurement.num_spots - 0.5, -0.5)
    if scale == "log":
        data, norm, label = (
            counts + 1.0,
            LogNorm(vmin=1.0, vmax=max(counts.max() + 1, 2)),
            "counts + 1",
        )
    else:
        data, norm, label = counts, PowerNorm(0.5, vmin=0.0, vmax=max(counts.max(), 1)), "counts"
    fig = Figure(figsize=(8.0, 4.5), layout="constrained")
    ax = fig.add_subplot()
    im = ax.imshow(
        data, aspect="auto", extent=extent, norm=norm, cmap="magma", interpolation="nearest"
    )
    ax.set_xlabel("range c t / 2 (m)")
    ax.set_ylabel("spot (scan order)")
    name = Path(measurement.provenance.source).name or "measurement"
    ax.set_title(
        f"{name}: {measurement.num_spots} spots x {measurement.num_bins} bins of "
        f"{measurement.bin_width_s * 1e12:.0f} ps, dwell {measurement.dwell_s:g} s"
    )
    fig.colorbar(im, ax=ax, label=f"{label} ({scale} scale)")
    return fig
