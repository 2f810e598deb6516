"""Reader for the 2020 ERTI ``.mat`` files (Rapp et al., Nat. Commun. 11, 5929, 2020).

Two families of MATLAB v5 files (described in ``docs/data-format.md``):

* **Experimental** (``<scene>_<dwell>s.mat``): ``Y`` (spots x bins, uint16) or, in the
  ``mannequins_*`` files, ``histData`` (bins x spots); ``binRes`` (s); ``dwellSeconds``
  (s). Spot angles are not stored: the 2020 convention
  (:func:`erti.measurement.default_spot_angles_rad`, span 0.95 pi) is used.
* **Synthetic** (``synthetic_*.mat``): ``histData`` (2000 bins x 49 spots), the noiseless
  ``measurement`` (4170 x 49), ``binRes`` and a ``params`` struct whose ``laser_pos``
  (49 x 3, m) gives the spot positions, hence their polar angles.

Time origin (``first_bin_s``)
-----------------------------
Experimental files: bin 0 starts at the return from the edge base, the authors' own
convention (their ranges are ``t_bin * c * Tbin / 2``, see
``reference_out_staircase_30s.mat``), so ``first_bin_s = 0.0``.

Synthetic files, what the data show (erti 0.1, all five files agree):

* ``histData[:, k]`` is a Poisson draw of ``5.0e5 * measurement[:2000, 48 - k] + 99``
  (reduced chi-square 1.01 per bin; 125 with the columns in the same order). So
  ``histData`` is the first 2000 bins of ``measurement`` with no time shift and no extra
  blur, and ``measurement`` stores the spots in *reverse* order. ``histData`` column
  ``k`` matches ``laser_pos`` row ``k``: its total grows with ``k`` as the spot swings
  from -5.7 deg (seeing a sliver of the hidden scene) to -174.3 deg (seeing nearly all).
* ``measurement`` has 4170 bins = ceil(20 m / (c * 16 ps)): a time axis covering 0 to
  20 m of path length from time zero. Bin 0 therefore starts at t = 0 of the authors'
  simulator and ``first_bin_s = 0.0``.
* The earliest return moves from bin 510 (spot 48) to bin 515 (spot 0): 5 bins, about
  the 2 cm of the laser arc. The simulator's time of flight thus depends on the spot
  position (and probably runs to ``params.FOV_center``, 0.2 m from the edge), not the
  confocal ``2R/c`` from the edge base that erti's model assumes; expect offsets of a
  few centimetres of range, up to about +-0.2 m depending on azimuth if the return leg
  goes to ``FOV_center``. This is recorded in ``Provenance.notes``.
* Pulse shape: the sharpest features of ``measurement`` have a Gaussian-like slope of
  sigma 0.14 ns (median over 60 edges; derivative FWHM 0.34 ns) with a support of
  about 0.7 ns. ``laser_pulse_width`` (0.7 ns) is therefore the full width (about
  +-2.5 sigma) of a pulse already convolved into the data. The reader stores that
  instrument response as a Gaussian IRF with ``sigma = laser_pulse_width / 5``.
* No dwell time is stored: ``dwell_s = 1.0`` (a placeholder), said in the notes.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from erti.constants import (
    DEFAULT_SPOT_SPAN_RAD,
    MAX_BIN_WIDTH_S,
    MAX_WINDOW_S,
    MIN_BIN_WIDTH_S,
    MIN_SPOT_SPAN_RAD,
    MIN_WINDOW_S,
)
from erti.errors import ErtiError
from erti.io.files import read_errors
from erti.irf import fwhm_from_sigma, gaussian_irf
from erti.limits import check_memory, memory_budget_bytes
from erti.measurement import Measurement, Provenance, default_spot_angles_rad

__all__ = ["read_mat"]

#: Ratio of the synthetic files' ``laser_pulse_width`` to the Gaussian sigma of the
#: pulse measured in their noiseless ``measurement`` (0.7 ns / 0.14 ns).
PULSE_WIDTH_PER_SIGMA = 5.0

#: Synthetic files carry no dwell time; this placeholder is used instead (s).
SYNTHETIC_DWELL_S = 1.0


#: Variables erti reads; everything else in a file is ignored (never loaded).
_VARIABLES = ("Y", "histData", "binRes", "dwellSeconds", "params", "point_cloud")

#: Bytes per element of each MATLAB class, as ``scipy.io.whosmat`` names them.
_CLASS_BYTES = {
    "double": 8, "single": 4, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2,
    "int32": 4, "uint32": 4, "int64": 8, "uint64": 8, "logical": 1, "char": 2,
}  # fmt: skip


def _decompressed_bytes(path: Path, limit: float) -> float:
    """Bytes the file's variables take once decompressed, counted up to ``limit``.

    A MATLAB v5 file is a 128-byte header and a sequence of data elements, each with an
    8-byte tag (data type, byte count; MAT-File Format, The MathWorks, sections 1-2).
    Compressed elements (type 15, miCOMPRESSED) are inflated here in 1 MiB pieces and
    only counted, so a small file whose struct fields (whose sizes the headers that
    ``scipy.io.whosmat`` reads do not give) inflate to gigabytes is refused before
    ``loadmat`` allocates them. Uncompressed elements count their byte count.
    """
    import zlib

    total = 0.0
    with open(path, "rb") as fh:
        header = fh.read(128)
        if len(header) < 128 or header[126:128] not in (b"IM", b"MI"):
            return 0.0  # not v5 (v4, or damaged): loadmat reports it
        order = "<" if header[126:128] == b"IM" else ">"
        while total <= limit:
            tag = fh.read(8)
            if len(tag) < 8:
                break
            dtype, nbytes = np.frombuffer(tag, dtype=f"{order}u4")
            if dtype != 15:
                total += float(nbytes)
                fh.seek(int(nbytes) + (-int(nbytes)) % 8, os.SEEK_CUR)
                continue
            inflate = zlib.decompressobj()
            left = int(nbytes)
            while left > 0 and total <= limit:
                chunk = fh.read(min(left, 2**20))
                if not chunk:
                    break
                left -= len(chunk)
                try:
                    while chunk and total <= limit:
                        total += len(inflate.decompress(chunk, 2**20))
                        chunk = inflate.unconsumed_tail
                except zlib.error:
                    return total  # damaged: loadmat reports it
            fh.seek(left, os.SEEK_CUR)
    return total


def _load(path: Path) -> dict:
    """The variables erti needs, after checking their declared sizes against the budget.

    ``scipy.io.whosmat`` reads only the variables' headers (names, shapes, classes), so a
    small file declaring a huge array is refused before anything is allocated.
    """
    import scipy.io

    with read_errors(path, "MATLAB file"):  # ValueError, TypeError, OSError, zlib.error...
        declared = scipy.io.whosmat(str(path))
    wanted = []
    total = 0.0
    for name, shape, cls in declared:
        if name not in _VARIABLES or name in wanted:
            continue
        wanted.append(name)
        if name in ("Y", "histData") and cls == "logical":
            raise ErtiError(
                f"{path}: variable {name!r} is a logical (true/false) array, not photon counts"
            )
        elements = float(np.prod([float(n) for n in shape])) if shape else 1.0
        # the counts are converted to int64 once read: count those 8 bytes as well
        nbytes = elements * (_CLASS_BYTES.get(cls, 8) + (8 if name in ("Y", "histData") else 0))
        check_memory(nbytes, f"variable {name!r} ({' x '.join(map(str, shape))} {cls})", str(path))
        total += nbytes
    check_memory(total, f"the variables {', '.join(wanted)}", str(path))
    # struct fields are not in the headers: count what the compressed variables inflate to
    budget = memory_budget_bytes()
    check_memory(_decompressed_bytes(path, budget), "the file's variables, decompressed", str(path))
    if not wanted:
        return {}
    with read_errors(path, "MATLAB file"):
        return scipy.io.loadmat(
            str(path), squeeze_me=False, struct_as_record=False, variable_names=wanted
        )


def _scalar(d: dict, key: str, path: Path) -> float:
    if key not in d:
        raise ErtiError(f"{path}: missing variable {key!r}")
    value = np.asarray(d[key])
    if value.dtype.kind not in "iuf" or value.size != 1:
        raise ErtiError(
            f"{path}: variable {key!r} must be a single number, "
            f"got {value.dtype} array of shape {value.shape}"
        )
    return float(value.reshape(()))


def _positive(value: float, key: str, path: Path) -> float:
    if not math.isfinite(value) or value <= 0:
        raise ErtiError(f"{path}: {key} must be a positive number of seconds, got {value}")
    return value


def _fits(num_spots: int, num_bins: int, bin_width_s: float) -> bool:
    """Whether (spots, bins) looks like an ERTI histogram array: bins >> spots, and the
    window ``bins x bin width`` between MIN_WINDOW_S and MAX_WINDOW_S."""
    return (
        num_spots >= 2
        and num_bins >= 4 * num_spots
        and MIN_WINDOW_S <= num_bins * bin_width_s <= MAX_WINDOW_S
    )


def _counts(d: dict, bin_width_s: float, path: Path) -> tuple[np.ndarray, str]:
    """The histograms as (spots, bins) and a note on where they came from.

    ``Y`` is stored spots x bins and ``histData`` bins x spots; which axis is which is
    decided by the file's own evidence (an ERTI histogram has many more bins than spots,
    and its window, bins x ``binRes``, is 1 ns to 10 us): an array stored the other way
    round is transposed (and said so in the notes), one that fits neither way is refused.
    """
    if "Y" in d and "histData" in d:
        raise ErtiError(f"{path}: holds both 'Y' and 'histData'; which are the counts is ambiguous")
    if "Y" in d:
        key, transpose = "Y", False
    elif "histData" in d:
        key, transpose = "histData", True
    else:
        raise ErtiError(f"{path}: missing variable 'Y' or 'histData' (the photon counts)")
    value = np.asarray(d[key])
    layout = "bins x spots" if transpose else "spots x bins"
    if value.dtype.kind == "b":
        raise ErtiError(
            f"{path}: variable {key!r} is a logical (true/false) array, not photon counts"
        )
    if value.ndim != 2 or value.dtype.kind not in "iuf":
        raise ErtiError(
            f"{path}: variable {key!r} must be a 2-D numeric array ({layout}), "
            f"got {value.dtype} array of shape {value.shape}"
        )
    declared = value.T if transpose else value
    if _fits(*declared.shape, bin_width_s):
        return declared, f"counts from {key!r}" + (
            " (bins x spots, transposed)" if transpose else ""
        )
    if _fits(*declared.T.shape, bin_width_s):
        spots, bins = declared.T.shape
        return declared.T, (
            f"counts from {key!r}, stored the other way round ({bins} bins x {spots} spots "
            f"instead of {layout}): transposed"
        )
    if min(value.shape) < 2:
        raise ErtiError(f"{path}: need at least 2 spots, got {min(value.shape)}")
    rows, cols = value.shape
    raise ErtiError(
        f"{path}: cannot tell spots from bins in {key!r} ({rows} x {cols}, binRes "
        f"{bin_width_s:g} s): expected many more bins than spots (>= 4x) and a window "
        f"of {MIN_WINDOW_S:g} to {MAX_WINDOW_S:g} s"
    )


def _struct_field(struct, name: str, path: Path):
    arr = np.asarray(struct)
    if arr.size != 1 or not hasattr(arr.flat[0], "_fieldnames"):
        raise ErtiError(f"{path}: variable 'params' must be a MATLAB struct")
    s = arr.flat[0]
    if name not in s._fieldnames:
        raise ErtiError(f"{path}: missing field params.{name}")
    return getattr(s, name)


def _synthetic_angles(params, num_spots: int, path: Path) -> np.ndarray:
    pos = np.asarray(_struct_field(params, "laser_pos", path))
    if pos.dtype.kind not in "iuf" or pos.shape != (num_spots, 3):
        raise ErtiError(
            f"{path}: params.laser_pos must be a ({num_spots}, 3) array of spot positions, "
            f"got shape {pos.shape}"
        )
    angles = np.arctan2(pos[:, 1], pos[:, 0])
    if not np.all(np.isfinite(angles)) or np.any(angles > 0) or np.any(angles < -np.pi):
        raise ErtiError(f"{path}: params.laser_pos spots must lie on the visible side (y <= 0)")
    if np.any(np.diff(angles) >= 0):
        raise ErtiError(
            f"{path}: params.laser_pos polar angles must be strictly decreasing (scan order)"
        )
    return angles


def _synthetic_irf(params, bin_width_s: float, path: Path) -> tuple[np.ndarray | None, str]:
    try:
        width = np.asarray(_struct_field(params, "laser_pulse_width", path), dtype=float)
    except (ErtiError, TypeError, ValueError):
        return None, "no usable params.laser_pulse_width: no IRF stored"
    if width.size != 1 or not np.isfinite(width).all() or float(width.flat[0]) <= 0:
        return None, "no usable params.laser_pulse_width: no IRF stored"
    width_s = float(width.flat[0])
    sigma_s = width_s / PULSE_WIDTH_PER_SIGMA
    note = (
        f"IRF: Gaussian, sigma = laser_pulse_width / {PULSE_WIDTH_PER_SIGMA:g} = "
        f"{sigma_s * 1e12:.0f} ps (FWHM {fwhm_from_sigma(sigma_s) * 1e12:.0f} ps), matching the "
        "pulse blur measured in the file's noiseless 'measurement'; the blur is already "
        "in the counts"
    )
    return gaussian_irf(fwhm_from_sigma(sigma_s), bin_width_s), note


def read_mat(path: str | os.PathLike, *, spot_span_rad: float | None = None) -> Measurement:
    """Read a 2020 ERTI measurement file (MATLAB v5).

    Parameters
    ----------
    path : path-like
        One of the 2020 experimental or synthetic ``.mat`` files.
    spot_span_rad : float or None
        Angular span of the spot arc for files that store no spot angles (the
        experimental ones); default ``DEFAULT_SPOT_SPAN_RAD`` (0.95 pi). Giving it for a
        file that stores its angles (the synthetic ones) is an error.

    Returns
    -------
    Measurement
        ``counts`` of shape (num_spots, num_bins); see the module docstring for the
        time origin, spot order and IRF of the synthetic files.

    Raises
    ------
    ErtiError
        One line naming the file and the problem: unreadable or truncated file, the
        authors' reconstruction result instead of a measurement, missing or wrongly
        shaped variables, invalid counts, fewer than 2 spots, non-positive bin width.
    """
    from erti._version import __version__

    path = Path(path)
    d = _load(path)
    if "point_cloud" in d:
        raise ErtiError(
            f"{path}: this is an erti2020 reconstruction result (point_cloud), not a measurement"
        )
    bin_width_s = _positive(_scalar(d, "binRes", path), "binRes (bin width)", path)
    if not MIN_BIN_WIDTH_S <= bin_width_s <= MAX_BIN_WIDTH_S:
        raise ErtiError(
            f"{path}: binRes {bin_width_s:g} s is not a histogram bin width (expected "
            f"{MIN_BIN_WIDTH_S:g} to {MAX_BIN_WIDTH_S:g} s; the 2020 files use 16 ps)"
        )
    counts, counts_note = _counts(d, bin_width_s, path)
    notes: list[str] = [counts_note]
    irf = None

    if "params" in d:  # synthetic: spot positions stored, no dwell
        angles = _synthetic_angles(d["params"], counts.shape[0], path)
        if spot_span_rad is not None:
            raise ErtiError(
                f"{path}: the file stores its spot positions (params.laser_pos); "
                "a spot span applies only to files without them"
            )
        notes.append("spot angles from params.laser_pos: atan2(y, x)")
        dwell_s = SYNTHETIC_DWELL_S
        notes.append(f"no dwell time stored: dwell_s = {SYNTHETIC_DWELL_S:g} s (placeholder)")
        notes.append(
            "time origin: bin 0 starts at t = 0 of the authors' simulator (its 4170-bin "
            "noiseless 'measurement' spans 0-20 m of path; histData is its first bins, "
            "unshifted); that simulator's time of flight depends on the spot position "
            "(onset moves 5 bins across the arc) and likely ends at params.FOV_center, "
            "so it is not exactly the confocal 2R/c from the edge base"
        )
        notes.append("the file's 'measurement' field stores the spots in reverse order; unused")
        irf, irf_note = _synthetic_irf(d["params"], bin_width_s, path)
        notes.append(irf_note)
    else:  # experimental
        dwell_s = _positive(_scalar(d, "dwellSeconds", path), "dwellSeconds (dwell)", path)
        span = DEFAULT_SPOT_SPAN_RAD if spot_span_rad is None else float(spot_span_rad)
        if not MIN_SPOT_SPAN_RAD <= span <= math.pi:
            raise ErtiError(
                f"{path}: spot span must lie in [{MIN_SPOT_SPAN_RAD:.4f}, pi] rad "
                f"(5 to 180 deg), got {span:g}"
            )
        try:
            angles = default_spot_angles_rad(counts.shape[0], span)
        except ErtiError as exc:
            raise ErtiError(f"{path}: {exc}") from None
        source = "default" if spot_span_rad is None else "given"
        notes.append(
            f"spot angles not stored: evenly spaced over a {source} span of "
            f"{math.degrees(span):.2f} deg (docs/data-format.md, Spot angles)"
        )
        notes.append(
            "time origin: bin 0 starts at the return from the edge base "
            "(the authors' convention, range = t_bin * c * Tbin / 2)"
        )

    provenance = Provenance(source=str(path), format="erti2020-mat", reader_version="")
    meas = Measurement(
        counts=counts,
        bin_width_s=bin_width_s,
        spot_angles_rad=angles,
        dwell_s=dwell_s,
        first_bin_s=0.0,
        irf=irf,
        provenance=provenance,
    )
    provenance = Provenance(
        source=str(path),
        format="erti2020-mat",
        reader_version=__version__,
        notes="\n".join(notes),
    )
    return meas.replace(provenance=provenance)
