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


def _scalar(f, key: str):
    """A dataset's scalar value, or None for an empty / absent one."""
    h5py = _h5py()
    if key not in f:
        return None
    value = f[key][()]
    if isinstance(value, h5py.Empty):
        return None
    arr = np.asarray(value)
    return arr.reshape(-1)[0].item() if arr.size == 1 else arr


def read_tal(path: str | os.PathLike) -> Measurement:
    """Read a tal capture of an ERTI geometry as a :class:`Measurement`.

    Raises
    ------
    ErtiError
        Not a tal capture, an ``H_format`` other than ``T_Li_Si`` with one sensor point,
        times that include the first and last bounces, laser points not on an arc round
        the edge base, or data a Measurement refuses (negative or fractional counts...).
    """
    from erti.io.structured import parse_yaml

    h5py = _h5py()
    path = Path(path)
    if not path.is_file():
        raise ErtiError(f"{path}: no such file")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise ErtiError(f"{path}: cannot open HDF5 file ({exc})") from None
    with f:
        if "H" not in f:
            raise ErtiError(f"{path}: not a tal capture (no 'H' dataset)")
        fmt = _scalar(f, "H_format")
        if fmt != _HFORMAT["T_Li_Si"]:
            names = {v: k for k, v in _HFORMAT.items()}
            raise ErtiError(
                f"{path}: H_format {names.get(fmt, fmt)} is not an ERTI geometry "
                "(erti reads T_Li_Si: many laser spots, one sensor point)"
            )
        H = np.asarray(f["H"][()])
        if H.ndim != 3 or H.shape[2] != 1:
            raise ErtiError(f"{path}: H must have shape (T, spots, 1), got {H.shape}")
        if _scalar(f, "t_accounts_first_and_last_bounces"):
            raise ErtiError(
                f"{path}: times include the first and last bounces; erti needs them relative "
                "to the pulse's return from the edge base"
            )
        delta_t = _scalar(f, "delta_t")
        if delta_t is None:
            raise ErtiError(f"{path}: delta_t is missing")
        t_start = _scalar(f, "t_start")
        lasers = np.asarray(f["laser_grid_xyz"][()], dtype=float) if "laser_grid_xyz" in f else None
        info_raw = _scalar(f, "scene_info")
    info = {}
    if info_raw is not None:
        # the bounded parser (alias bombs, deep nesting); a malformed note is ignored
        text = info_raw.decode(errors="replace") if isinstance(info_raw, bytes) else info_raw
        try:
            info = parse_yaml(str(text), f"{path}: scene_info")
        except ErtiError:
            info = {}
    erti_info = (info or {}).get("erti") if isinstance(info, dict) else None
    erti_info = erti_info if isinstance(erti_info, dict) else {}
    c = SPEED_OF_LIGHT_M_PER_S
    counts = H[:, :, 0].T
    notes = []
    if erti_info.get("spot_angles_rad") is not None:
        angles = np.asarray(erti_info["spot_angles_rad"], dtype=float)
    else:
        angles = _arc_angles(lasers, erti_info.get("edge_xyz"), counts.shape[0], path)
        notes.append("spot angles from laser_grid_xyz about the edge base")
    bin_width_s = float(erti_info.get("bin_width_s") or float(delta_t) / c)
    if "first_bin_s" in erti_info:
        first_bin_s = erti_info["first_bin_s"]
    else:
        first_bin_s = None if t_start is None else float(t_start) / c
    dwell_s = erti_info.get("dwell_s")
    if dwell_s is None:
        dwell_s = 1.0
        notes.append("dwell unknown (tal stores none): taken as 1 s")
    irf = erti_info.get("irf")
    truth = Scene.from_dict(erti_info["truth"]) if erti_info.get("truth") else None
    prov = erti_info.get("provenance") or {}
    if prov.get("notes"):
        notes.insert(0, str(prov["notes"]))
    return Measurement(
        counts=counts,
        bin_width_s=bin_width_s,
        spot_angles_rad=angles,
        dwell_s=float(dwell_s),
        first_bin_s=first_bin_s,
        irf=None if irf is None else np.asarray(irf, dtype=float),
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
    e = np.zeros(3) if edge is None else np.asarray(edge, dtype=float)
    d = lasers - e
    radius = np.hypot(d[:, 0], d[:, 1])
    r0 = float(np.median(radius))
    if not r0 > 0 or np.any(np.abs(radius - r0) > 0.1 * r0) or np.ptp(d[:, 2]) > 0.1 * r0:
        raise ErtiError(
            f"{path}: the laser points do not lie on an arc round the edge base "
            "(erti's geometry: spots on a small floor arc centred on the edge)"
        )
    return np.arctan2(d[:, 1], d[:, 0])
