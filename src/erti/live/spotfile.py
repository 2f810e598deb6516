"""The per-spot file of ``erti live --watch``: one histogram per ``.npz`` file.

A spot file is a NumPy ``.npz`` archive (``numpy.savez``) holding

==================  =========================  =========================================
key                 shape, type                meaning
==================  =========================  =========================================
``counts``          (num_bins,), integer       photon counts of the spot's histogram
``dwell_s``         (), float                  acquisition time of the spot (s), > 0
``bin_width_s``     (), float                  histogram bin width (s), > 0
``first_bin_s``     (), float, optional        bin 0's leading edge after the pulse's
                                               return from the edge base (s); default 0
``spot_angle_rad``  (), float, optional        floor polar angle of the spot in [-pi, 0]
``irf``             (n,), float, optional      instrument response at ``bin_width_s``
==================  =========================  =========================================

Files are taken in the order of their names (``spot_0000.npz``, ``spot_0001.npz``, ...);
only names ending in ``.npz`` and not starting with ``.`` count. A writer must make each
file appear atomically: write it under a hidden temporary name in the same folder, then
rename it (:func:`write_spot_file` does this).
"""

from __future__ import annotations

import math
import os
import zipfile
from pathlib import Path
from typing import NamedTuple

import numpy as np

from erti.io.atomic import atomic_path
from erti.live.core import SpotError

__all__ = ["SpotFile", "read_spot_file", "spot_file_name", "write_spot_file"]


class SpotFile(NamedTuple):
    """The content of one spot file (see the module docstring)."""

    counts: np.ndarray
    dwell_s: float
    bin_width_s: float
    first_bin_s: float = 0.0
    spot_angle_rad: float | None = None
    irf: np.ndarray | None = None


def spot_file_name(index: int) -> str:
    """The conventional name of spot ``index``: ``spot_0007.npz``."""
    return f"spot_{index:04d}.npz"


def write_spot_file(
    path: str | os.PathLike,
    counts: np.ndarray,
    dwell_s: float,
    bin_width_s: float,
    *,
    first_bin_s: float = 0.0,
    spot_angle_rad: float | None = None,
    irf: np.ndarray | None = None,
) -> None:
    """Write one spot file atomically (hidden temporary file, then rename)."""
    arrays = {
        "counts": np.asarray(counts),
        "dwell_s": np.float64(dwell_s),
        "bin_width_s": np.float64(bin_width_s),
        "first_bin_s": np.float64(first_bin_s),
    }
    if spot_angle_rad is not None:
        arrays["spot_angle_rad"] = np.float64(spot_angle_rad)
    if irf is not None:
        arrays["irf"] = np.asarray(irf, dtype=float)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)


def _scalar(z, key: str, path: Path, required: bool = True) -> float | None:
    if key not in z.files:
        if required:
            raise SpotError(f"{path.name}: spot file lacks {key!r}")
        return None
    a = np.asarray(z[key])
    if a.size != 1 or a.dtype.kind not in "iuf":
        raise SpotError(f"{path.name}: {key} must be one number")
    value = float(a.reshape(()))
    if not math.isfinite(value):
        raise SpotError(f"{path.name}: {key} is not finite")
    return value


def read_spot_file(path: str | os.PathLike) -> SpotFile:
    """Read one spot file.

    Raises
    ------
    SpotError
        Unreadable file, missing key or a value of the wrong kind (one line naming the
        file); the counts' validity is checked when the spot is added.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            if "counts" not in z.files:
                raise SpotError(f"{path.name}: spot file lacks 'counts'")
            counts = np.asarray(z["counts"])
            dwell = _scalar(z, "dwell_s", path)
            bw = _scalar(z, "bin_width_s", path)
            t0 = _scalar(z, "first_bin_s", path, required=False)
            angle = _scalar(z, "spot_angle_rad", path, required=False)
            irf = np.asarray(z["irf"], dtype=float) if "irf" in z.files else None
    except SpotError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise SpotError(f"{path.name}: cannot read the spot file ({exc})") from None
    if bw <= 0:
        raise SpotError(f"{path.name}: bin_width_s must be positive, got {bw}")
    return SpotFile(counts, dwell, bw, 0.0 if t0 is None else t0, angle, irf)
