"""``erti info FILE``: a short, readable summary of a measurement file."""

from __future__ import annotations

import math
import sys

import numpy as np

__all__ = ["fwhm_s", "register", "sparkline", "summarize"]

_BLOCKS = "▁▂▃▄▅▆▇█"
_ASCII_BLOCKS = "_.:-=+*#"


def register(subparsers) -> None:
    """Add the ``info`` subcommand."""
    p = subparsers.add_parser(
        "info",
        help="summarise a measurement file (.mat or erti HDF5)",
        description="Print a short summary of a measurement: geometry, timing, counts, "
        "instrument response, ground truth and per-wedge signal-to-noise.",
    )
    p.add_argument("file", metavar="FILE", help="a 2020 .mat file or an erti .h5 measurement")
    p.add_argument(
        "--spot-span-rad",
        type=float,
        default=None,
        metavar="X",
        help="angular span of the wedges (rad) for files without spot angles (default 0.95*pi)",
    )
    p.set_defaults(handler=_run)


def _run(args) -> int:
    from erti.io.read import read_measurement

    meas = read_measurement(args.file, spot_span_rad=args.spot_span_rad)
    try:
        _BLOCKS.encode(sys.stdout.encoding or "ascii")
        unicode = True
    except (LookupError, UnicodeEncodeError):
        unicode = False
    print(summarize(meas, str(args.file), unicode=unicode))
    return 0


def sparkline(values: np.ndarray, blocks: str = _BLOCKS) -> str:
    """One block character per value, scaled linearly from the minimum to the maximum."""
    values = np.asarray(values, dtype=float)
    lo, hi = float(values.min()), float(values.max())
    if hi - lo <= 0:
        return blocks[len(blocks) // 2] * values.size
    idx = np.round((values - lo) / (hi - lo) * (len(blocks) - 1)).astype(int)
    return "".join(blocks[i] for i in idx)


def fwhm_s(irf: np.ndarray, bin_width_s: float) -> float:
    """Full width at half maximum (s) of a sampled response, by linear interpolation."""
    irf = np.asarray(irf, dtype=float)
    half = 0.5 * irf.max()
    above = np.flatnonzero(irf >= half)
    i0, i1 = int(above[0]), int(above[-1])
    left = float(i0)
    if i0 > 0:
        left = i0 - (irf[i0] - half) / (irf[i0] - irf[i0 - 1])
    right = float(i1)
    if i1 < irf.size - 1:
        right = i1 + (irf[i1] - half) / (irf[i1] - irf[i1 + 1])
    return (right - left) * bin_width_s


def summarize(meas, filename: str, *, unicode: bool = True) -> str:
    """The ``erti info`` text for a measurement read from ``filename``.

    ``unicode=False`` draws the SNR sparkline in ASCII (for terminals that cannot
    encode the block characters).
    """
    from erti.constants import time_to_range_m
    from erti.preprocess import (
        CORRUPTED_FIRST_WEDGE_NEIGHBOURS,
        detect_corrupted_first_wedge,
        difference,
        wedge_snr,
    )

    prov = meas.provenance
    deg = np.degrees
    edges = meas.wedge_edges_rad
    widths = deg(edges[:, 1] - edges[:, 0])
    t = meas.bin_edges_s()
    total = int(meas.counts.sum())
    lines = [
        f"file        {filename}",
        f"format      {prov.format}"
        + (f" (read by erti {prov.reader_version})" if prov.reader_version else ""),
    ]
    if prov.source != filename:
        lines.append(f"source      {prov.source}")
    lines += [
        f"spots       {meas.num_spots}, polar angle {deg(meas.spot_angles_rad[0]):.1f} to "
        f"{deg(meas.spot_angles_rad[-1]):.1f} deg",
        f"wedges      {meas.num_wedges}, azimuth {deg(edges[0, 1]):.1f} down to "
        f"{deg(edges[-1, 0]):.1f} deg (width {widths.min():.2f}-{widths.max():.2f} deg)",
        f"bins        {meas.num_bins} x {meas.bin_width_s * 1e12:.4g} ps = "
        f"{meas.num_bins * meas.bin_width_s * 1e9:.2f} ns window",
        "first bin   "
        + (
            "unknown (times below taken from 0)"
            if meas.first_bin_s is None
            else f"{meas.first_bin_s * 1e9:.3f} ns"
        )
        + f"; range {time_to_range_m(t[0]):.2f}-{time_to_range_m(t[-1]):.2f} m",
        f"dwell       {meas.dwell_s:g} s per spot",
        f"counts      {total:.4g} total, {total / meas.num_spots:.4g} per spot, "
        f"{total / meas.num_spots / meas.dwell_s:.4g} per spot per second",
    ]
    if meas.irf is None:
        lines.append("irf         none")
    else:
        lines.append(
            f"irf         {meas.irf.size} samples, FWHM "
            f"{fwhm_s(meas.irf, meas.bin_width_s) * 1e12:.0f} ps"
        )
    if meas.truth is None:
        lines.append("truth       none")
    else:
        s = meas.truth
        ceiling = "no ceiling" if s.ceiling is None else f"ceiling at {s.ceiling.height_m:g} m"
        name = f" '{s.name}'" if s.name else ""
        lines.append(
            f"truth      {name} {len(s.walls)} walls, {len(s.cylinders)} cylinders, {ceiling}"
        )
    signals = difference(meas)
    snr = wedge_snr(signals)
    lines.append(
        f"wedge SNR   min {snr.min():.1f} / median {float(np.median(snr)):.1f} / "
        f"max {snr.max():.1f}"
    )
    lines.append(f"            {sparkline(snr, _BLOCKS if unicode else _ASCII_BLOCKS)}")
    for i, note in enumerate(n for n in prov.notes.splitlines() if n):
        lines.append(("notes       " if i == 0 else "            ") + note)
    if detect_corrupted_first_wedge(signals):
        totals = signals.y.sum(axis=1)
        n = CORRUPTED_FIRST_WEDGE_NEIGHBOURS
        ref = float(np.median(totals[1 : 1 + n]))
        factor = f"{totals[0] / ref:.1f}x" if ref > 0 and math.isfinite(ref) else "far above"
        lines.append(
            f"warning     first wedge looks corrupted by the wall edge: its total is {factor} "
            f"the median of the next {n}; consider dropping it"
        )
    return "\n".join(lines)
