"""tal's HDF5 capture format (``HDF5_TAL``): an ERTI measurement as a tal capture, and back.

tal (``pip install y-tal``; the Python toolkit for non-line-of-sight and transient
data) stores a capture as an HDF5 file with one dataset per field of its
``tal.io.NLOSCaptureData``, written by ``tal.io.capture_data.write_hdf5``: arrays as
datasets, ``None`` as an empty dataset, enums as a one-element dataset of an HDF5 enum
type, and ``scene_info`` (a dict) as a YAML string. ``tal.io.read_capture`` refuses any
other key. An ERTI measurement maps onto it as follows (times and lengths in tal are
optical path lengths in metres):

=====================================  ==================================================
tal field                              ERTI
=====================================  ==================================================
``H`` (T, Li, Si), float32             counts, ``H[i, k, 0]`` = spot ``k``, bin ``i``
``H_format``                           ``HFormat.T_Li_Si`` (4): many lasers, one sensor
``laser_grid_xyz`` (Li, 3)             the spots on the floor arc,
                                       ``r (cos phi_k, sin phi_k, 0)`` (erti's frame)
``laser_grid_normals`` (Li, 3)         the floor normal ``(0, 0, 1)``
``laser_grid_format``                  ``GridFormat.N_3`` (1)
``sensor_grid_xyz`` (1, 3)             the edge base ``(0, 0, 0)``: erti's ranges are
                                       from there (``t = 2 r / c``)
``sensor_grid_normals`` (1, 3)         ``(0, 0, 1)``
``sensor_grid_format``                 ``GridFormat.N_3`` (1)
``laser_xyz``, ``sensor_xyz``          unknown in the 2020 files: empty (``None``)
``delta_t``                            ``c * bin_width_s`` (m)
``t_start``                            ``c * first_bin_s`` (m), empty if unknown
``t_accounts_first_and_last_bounces``  ``False``: times are relative to the pulse's
                                       return from the edge base
``volume_format``                      ``VolumeFormat.UNKNOWN`` (0; deprecated in tal)
``scene_info``                         ``{"original_format": "erti", "erti": {...}}``:
                                       exact spot angles, dwell, IRF, truth, provenance
=====================================  ==================================================

erti reads a tal capture of an ERTI geometry (``T_Li_Si`` with one sensor point,
spots on an arc round the edge): with erti's ``scene_info`` every field comes back
exactly; without it the spot angles are ``atan2(y, x)`` of the laser points about the
edge base, the dwell is taken as 1 s and the provenance says so.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from erti import __version__
from erti.constants import SPEED_OF_LIGHT_M_PER_S
from erti.errors import ErtiError
from erti.io.atomic import atomic_path
from erti.limits import check_memory, short_repr
from erti.measurement import Measurement, Provenance
from erti.scene import Scene

__all__ = ["DEFAULT_SPOT_ARC_RADIUS_M", "is_tal_capture", "read_tal", "write_tal"]

#: Radius of the spot arc written when a measurement does not know its own (m): the
#: 2020 hardware's semicircle of about 1.5 cm (docs/data-format.md).
DEFAULT_SPOT_ARC_RADIUS_M = 0.015

# tal.enums values (tal/enums.py), so that writing needs no tal install
_HFORMAT = {"UNKNOWN": 0, "T_Sx_Sy": 1, "T_Lx_Ly_Sx_Sy": 2, "T_Si": 3, "T_Li_Si": 4}
_GRIDFORMAT = {"UNKNOWN": 0, "N_3": 1, "X_Y_3": 2}
_VOLUMEFORMAT = {"UNKNOWN": 0, "N_3": 1, "X_Y_Z_3": 2, "X_Y_3": 3}
#: Every field of tal's NLOSCaptureData, in its order (tal/io/capture_data.py).
TAL_KEYS = (
    "H",
    "H_format",
    "sensor_xyz",
    "sensor_grid_xyz",
    "sensor_grid_normals",
    "sensor_grid_format",
    "laser_xyz",
    "laser_grid_xyz",
    "laser_grid_normals",
    "laser_grid_format",
    "volume_format",
    "delta_t",
    "t_start",
    "t_accounts_first_and_last_bounces",
    "scene_info",
)


def _h5py():
    import h5py

    return h5py


def _write_enum(f, key: str, members: dict[str, int], value: str) -> None:
    h5py = _h5py()
    dt = h5py.enum_dtype(dict(members), basetype="i")
    ds = f.create_dataset(key, (1,), dtype=dt)
    ds[0] = members[value]


def write_tal(
    meas: Measurement,
    path: str | os.PathLike,
    *,
    spot_arc_radius_m: float = DEFAULT_SPOT_ARC_RADIUS_M,
) -> None:
    """Write a measurement as a tal capture (``HDF5_TAL``), atomically.

    Parameters
    ----------
    meas : Measurement
    path : path-like
        Output ``.hdf5`` file.
    spot_arc_radius_m : float
        Radius of the spot arc round the edge base (m), for ``laser_grid_xyz``.

    Raises
    ------
    ErtiError
        Impossible radius or an unwritable destination.
    """
    import yaml

    if not (math.isfinite(spot_arc_radius_m) and spot_arc_radius_m > 0):
        raise ErtiError(
            f"spot arc radius must be a positive number of metres, got {spot_arc_radius_m}"
        )
    h5py = _h5py()
    c = SPEED_OF_LIGHT_M_PER_S
    counts = meas.counts
    dtype = np.float32 if counts.max(initial=0) < 2**24 else np.float64  # exact either way
    H = counts.T.astype(dtype)[:, :, None]  # (T, Li, Si=1)
    phi = meas.spot_angles_rad
    lasers = np.stack(
        [spot_arc_radius_m * np.cos(phi), spot_arc_radius_m * np.sin(phi), np.zeros_like(phi)],
        axis=1,
    )
    up = np.array([0.0, 0.0, 1.0])
    erti_info = {
        "format_version": 1,
        "erti_version": __version__,
        "frame": (
            "erti's: origin at the edge base, occluding wall along +x at y=0, hidden scene "
            "y>0, z up (floor z=0); metres, radians"
        ),
        "time_origin": "the laser pulse's return from the edge base (t = 2 r / c)",
        "spot_angles_rad": [float(a) for a in phi],
        "spot_arc_radius_m": float(spot_arc_radius_m),
        "edge_xyz": [0.0, 0.0, 0.0],
        "bin_width_s": float(meas.bin_width_s),
        "first_bin_s": None if meas.first_bin_s is None else float(meas.first_bin_s),
        "dwell_s": float(meas.dwell_s),
        "irf": None if meas.irf is None else [float(v) for v in meas.irf],
        "truth": None if meas.truth is None else meas.truth.to_dict(),
        "provenance": {
            "source": meas.provenance.source,
            "format": meas.provenance.format,
            "reader_version": meas.provenance.reader_version,
            "notes": meas.provenance.notes,
        },
    }
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f["H"] = H
        _write_enum(f, "H_format", _HFORMAT, "T_Li_Si")
        f["sensor_xyz"] = h5py.Empty(float)
        f["sensor_grid_xyz"] = np.zeros((1, 3))
        f["sensor_grid_normals"] = up[None, :]
        _write_enum(f, "sensor_grid_format", _GRIDFORMAT, "N_3")
        f["laser_xyz"] = h5py.Empty(float)
        f["laser_grid_xyz"] = lasers
        f["laser_grid_normals"] = np.tile(up, (len(phi), 1))
        _write_enum(f, "laser_grid_format", _GRIDFORMAT, "N_3")
        _write_enum(f, "volume_format", _VOLUMEFORMAT, "UNKNOWN")
        f["delta_t"] = c * meas.bin_width_s
        f["t_start"] = h5py.Empty(float) if meas.first_bin_s is None else c * meas.first_bin_s
        f["t_accounts_first_and_last_bounces"] = False
        f["scene_info"] = yaml.safe_dump({"original_format": "erti", "erti": erti_info})


def is_tal_capture(path: str | os.PathLike) -> bool:
    """Whether ``path`` is an HDF5 file laid out as a tal capture (an ``H`` dataset and no
    erti ``format`` attribute)."""
    h5py = _h5py()
    try:
        with h5py.File(path, "r") as f:
            return "H" in f and "format" not in f.attrs
    except (OSError, ValueError):
        return False


def _dataset(f, key: str, path: Path):
    """Dataset ``key`` read whole, or None if absent or empty (``h5py.Empty``).

    Refused in one line: a group or a link where a dataset should be, data kept outside
    the file, a dataset larger than the memory budget.
    """
    h5py = _h5py()
    link = f.get(key, getlink=True)
    if link is None:
        return None
    if isinstance(link, (h5py.ExternalLink, h5py.SoftLink)):
        raise ErtiError(f"{path}: {key!r} is a link; erti reads only plain datasets")
    ds = f[key]
    if not isinstance(ds, h5py.Dataset):
        raise ErtiError(f"{path}: {key!r} must be a dataset, got a group")
    if ds.shape is None:
        return None
    if ds.is_virtual or ds.external:
        raise ErtiError(f"{path}: dataset {key!r} keeps its data outside the file; not read")
    # H becomes int64 counts once read: count those 8 bytes per element as well
    extra = 8 if key == "H" else 0
    nbytes = float(np.prod([float(n) for n in ds.shape])) * (ds.dtype.itemsize + extra)
    check_memory(
        nbytes, f"dataset {key!r} ({' x '.join(map(str, ds.shape))} {ds.dtype})", str(path)
    )
    return ds[()]


def _scalar(f, key: str, path: Path) -> float | int | bool | None:
    """A dataset's single number (tal's enums are integers), or None if absent or empty."""
    value = _dataset(f, key, path)
    if value is None:
        return None
    arr = np.asarray(value)
    if arr.dtype.kind not in "biuf" or arr.size != 1:
        raise ErtiError(
            f"{path}: {key} must be a single number, got {arr.dtype} of shape {arr.shape}"
        )
    return arr.reshape(-1)[0].item()


def _note_text(value) -> str | None:
    """scene_info as text, or None if it is not a string (a free note: then ignored)."""
    if isinstance(value, np.ndarray) and value.size == 1:
        value = value.reshape(-1)[0]
    if isinstance(value, bytes):
        return value.decode(errors="replace")
    return value if isinstance(value, str) else None


def _info_number(info: dict, key: str, path: Path) -> float | None:
    """``scene_info`` ``erti.<key>``: a finite number, or None if absent or null."""
    value = info.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ErtiError(f"{path}: scene_info erti.{key} must be a number, got {short_repr(value)}")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        raise ErtiError(f"{path}: scene_info erti.{key} must be finite, got {short_repr(value)}")
    return number


def _info_numbers(info: dict, key: str, path: Path) -> np.ndarray | None:
    """``scene_info`` ``erti.<key>``: a list of numbers, or None if absent or null."""
    value = info.get(key)
    if value is None:
        return None
    if not isinstance(value, list) or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
    ):
        raise ErtiError(
            f"{path}: scene_info erti.{key} must be a list of numbers, got {short_repr(value)}"
        )
    try:
        return np.asarray(value, dtype=float)
    except OverflowError:
        raise ErtiError(f"{path}: scene_info erti.{key} holds a huge integer") from None


def read_tal(path: str | os.PathLike) -> Measurement:
    """Read a tal capture of an ERTI geometry as a :class:`Measurement`.

    Raises
    ------
    ErtiError
        One line naming the file and the problem: not a regular file or not a tal
        capture, truncated or corrupt, an ``H_format`` other than ``T_Li_Si`` with one
        sensor point, times that include the first and last bounces, laser points not on
        an arc round the edge base, a field of the wrong type (a group for a dataset, text
        for a number; in erti's ``scene_info`` too), data beyond the memory budget, or
        data a Measurement refuses (negative or fractional counts...).
    """
    from erti.io.files import check_input_file, read_errors
    from erti.io.structured import parse_yaml

    h5py = _h5py()
    path = Path(path)
    check_input_file(path, "tal capture")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise ErtiError(f"{path}: cannot open HDF5 file ({exc})") from None
    with read_errors(path, "HDF5 file"), f:  # a damaged file: one line
        if "H" not in f:
            raise ErtiError(f"{path}: not a tal capture (no 'H' dataset)")
        fmt = _scalar(f, "H_format", path)
        if fmt != _HFORMAT["T_Li_Si"]:
            names = {v: k for k, v in _HFORMAT.items()}
            raise ErtiError(
                f"{path}: H_format {names.get(fmt, fmt)} is not an ERTI geometry "
                "(erti reads T_Li_Si: many laser spots, one sensor point)"
            )
        H = np.asarray(_dataset(f, "H", path))
        if H.ndim != 3 or H.shape[2] != 1:
            raise ErtiError(f"{path}: H must have shape (T, spots, 1), got {H.shape}")
        if _scalar(f, "t_accounts_first_and_last_bounces", path):
            raise ErtiError(
                f"{path}: times include the first and last bounces; erti needs them "
                "relative to the pulse's return from the edge base"
            )
        delta_t = _scalar(f, "delta_t", path)
        if delta_t is None:
            raise ErtiError(f"{path}: delta_t is missing")
        t_start = _scalar(f, "t_start", path)
        lasers = _dataset(f, "laser_grid_xyz", path)
        if lasers is not None:
            lasers = np.asarray(lasers)
            if lasers.dtype.kind not in "iuf":
                raise ErtiError(f"{path}: laser_grid_xyz must be numeric, got {lasers.dtype}")
            lasers = lasers.astype(float)
        info_raw = _note_text(_dataset(f, "scene_info", path))
    info = {}
    if info_raw is not None:
        # the bounded parser (alias bombs, deep nesting); a malformed note is ignored
        try:
            info = parse_yaml(info_raw, f"{path}: scene_info")
        except ErtiError:
            info = {}
    erti_info = (info or {}).get("erti") if isinstance(info, dict) else None
    erti_info = erti_info if isinstance(erti_info, dict) else {}
    c = SPEED_OF_LIGHT_M_PER_S
    counts = H[:, :, 0].T
    notes = []
    angles = _info_numbers(erti_info, "spot_angles_rad", path)
    if angles is None:
        edge = _info_numbers(erti_info, "edge_xyz", path)
        angles = _arc_angles(lasers, edge, counts.shape[0], path)
        notes.append("spot angles from laser_grid_xyz about the edge base")
    bin_width_s = _info_number(erti_info, "bin_width_s", path)
    if bin_width_s is None:
        bin_width_s = float(delta_t) / c
    if "first_bin_s" in erti_info:
        first_bin_s = _info_number(erti_info, "first_bin_s", path)
    else:
        first_bin_s = None if t_start is None else float(t_start) / c
    dwell_s = _info_number(erti_info, "dwell_s", path)
    if dwell_s is None:
        dwell_s = 1.0
        notes.append("dwell unknown (tal stores none): taken as 1 s")
    irf = _info_numbers(erti_info, "irf", path)
    truth = (
        Scene.from_dict(erti_info["truth"], source=f"{path}: scene_info erti.truth")
        if erti_info.get("truth")
        else None
    )
    prov = erti_info.get("provenance") or {}
    if not isinstance(prov, dict):
        raise ErtiError(
            f"{path}: scene_info erti.provenance must be a mapping, got {short_repr(prov)}"
        )
    if prov.get("notes"):
        notes.insert(0, str(prov["notes"]))
    return Measurement(
        counts=counts,
        bin_width_s=bin_width_s,
        spot_angles_rad=angles,
        dwell_s=dwell_s,
        first_bin_s=first_bin_s,
        irf=irf,
        truth=truth,
        provenance=Provenance(
            source=str(path),
            format="tal-hdf5",
            reader_version=__version__,
            notes="; ".join(notes),
        ),
    )


def _arc_angles(lasers, edge, num_spots: int, path: Path) -> np.ndarray:
    """Polar angles of the laser points about the edge base; they must lie on an arc."""
    if lasers is None or lasers.shape != (num_spots, 3):
        raise ErtiError(f"{path}: laser_grid_xyz must have shape ({num_spots}, 3)")
    if edge is not None and edge.shape != (3,):
        raise ErtiError(f"{path}: scene_info erti.edge_xyz must be 3 numbers [x, y, z]")
    e = np.zeros(3) if edge is None else edge
    d = lasers - e
    radius = np.hypot(d[:, 0], d[:, 1])
    r0 = float(np.median(radius))
    if not r0 > 0 or np.any(np.abs(radius - r0) > 0.1 * r0) or np.ptp(d[:, 2]) > 0.1 * r0:
        raise ErtiError(
            f"{path}: the laser points do not lie on an arc round the edge base "
            "(erti's geometry: spots on a small floor arc centred on the edge)"
        )
    return np.arctan2(d[:, 1], d[:, 0])
