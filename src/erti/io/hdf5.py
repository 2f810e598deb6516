"""erti's native measurement format: a self-describing, versioned HDF5 file.

Layout (``format_version = 1``)::

    /                        attrs: format = "erti-measurement", format_version = 1,
                                    erti_version, bin_width_s, dwell_s,
                                    first_bin_known (bool), first_bin_s (only if known)
    /counts                  int (num_spots, num_bins), gzip; attr axes = "spot, time_bin"
    /spot_angles_rad         float64 (num_spots,)
    /irf                     float64 (num_irf_bins,), optional; attr bin_width_s
    /truth                   group, optional: attr scene_json (Scene.to_dict() as JSON,
                             the authoritative copy), attr name, datasets
                             walls (n, 6)      [x0, y0, x1, y1, height_m, albedo],
                             cylinders (n, 5)  [x, y, radius_m, height_m, albedo],
                             attrs ceiling_height_m, ceiling_albedo (if a ceiling)
    /provenance              group; attrs source, format, reader_version, notes

Writing then reading gives back every field exactly (floats are stored as float64,
the scene through ``repr``-exact JSON).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from erti.errors import ErtiError
from erti.io.atomic import atomic_path
from erti.io.files import check_input_file, read_errors
from erti.io.structured import parse_json
from erti.limits import check_memory, short_repr
from erti.measurement import Measurement, Provenance
from erti.scene import Scene

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "read_hdf5", "write_measurement"]

#: Value of the root ``format`` attribute.
FORMAT_NAME = "erti-measurement"

#: Current layout version (root ``format_version`` attribute).
FORMAT_VERSION = 1


def _h5py():
    try:
        import h5py
    except ImportError:  # pragma: no cover - h5py is a core dependency
        raise ErtiError("reading/writing HDF5 needs h5py: pip install h5py") from None
    return h5py


def _count_dtype(counts: np.ndarray) -> np.dtype:
    """The smallest unsigned integer type holding every count (uint16 for 2020 data)."""
    top = int(counts.max()) if counts.size else 0
    for dt in (np.uint8, np.uint16, np.uint32):
        if top <= np.iinfo(dt).max:
            return np.dtype(dt)
    return np.dtype(np.int64)


def _write_truth(group, scene: Scene) -> None:
    group.attrs["scene_json"] = json.dumps(scene.to_dict())
    group.attrs["name"] = scene.name
    walls = np.array(
        [[*w.p0, *w.p1, w.height_m, w.albedo] for w in scene.walls], dtype=float
    ).reshape(-1, 6)
    ds = group.create_dataset("walls", data=walls)
    ds.attrs["columns"] = "x0_m, y0_m, x1_m, y1_m, height_m, albedo"
    cyls = np.array(
        [[*c.center, c.radius_m, c.height_m, c.albedo] for c in scene.cylinders], dtype=float
    ).reshape(-1, 5)
    ds = group.create_dataset("cylinders", data=cyls)
    ds.attrs["columns"] = "x_m, y_m, radius_m, height_m, albedo"
    if scene.ceiling is not None:
        group.attrs["ceiling_height_m"] = float(scene.ceiling.height_m)
        group.attrs["ceiling_albedo"] = float(scene.ceiling.albedo)


def write_measurement(meas: Measurement, path: str | os.PathLike) -> None:
    """Write a measurement to erti's HDF5 format, atomically.

    Parameters
    ----------
    meas : Measurement
    path : path-like
        Destination (conventionally ``*.h5``). Its folder must exist; an existing file
        is replaced only once the new one is complete.

    Raises
    ------
    ErtiError
        If the destination cannot be written.
    """
    from erti._version import __version__

    h5py = _h5py()
    path = Path(path)
    with atomic_path(path) as tmp:
        try:
            with h5py.File(tmp, "w") as f:
                f.attrs["format"] = FORMAT_NAME
                f.attrs["format_version"] = FORMAT_VERSION
                f.attrs["erti_version"] = __version__
                f.attrs["bin_width_s"] = float(meas.bin_width_s)
                f.attrs["dwell_s"] = float(meas.dwell_s)
                f.attrs["first_bin_known"] = meas.first_bin_s is not None
                if meas.first_bin_s is not None:
                    f.attrs["first_bin_s"] = float(meas.first_bin_s)
                ds = f.create_dataset(
                    "counts",
                    data=meas.counts.astype(_count_dtype(meas.counts)),
                    compression="gzip",
                    shuffle=True,
                )
                ds.attrs["axes"] = "spot, time_bin"
                ds = f.create_dataset("spot_angles_rad", data=np.asarray(meas.spot_angles_rad))
                ds.attrs["units"] = "rad"
                if meas.irf is not None:
                    ds = f.create_dataset("irf", data=np.asarray(meas.irf, dtype=float))
                    ds.attrs["bin_width_s"] = float(meas.bin_width_s)
                if meas.truth is not None:
                    _write_truth(f.create_group("truth"), meas.truth)
                prov = f.create_group("provenance")
                for key in ("source", "format", "reader_version", "notes"):
                    prov.attrs[key] = str(getattr(meas.provenance, key))
        except OSError as exc:
            raise ErtiError(f"{path}: cannot write HDF5 file: {exc}") from None


#: Largest attribute erti reads (elements); provenance notes and the scene JSON are
#: strings, every other attribute a single number.
_MAX_ATTR_ELEMENTS = 1


def _attr(obj, key: str, path: Path, where: str = ""):
    if key not in obj.attrs:
        raise ErtiError(f"{path}: missing attribute {where}{key!r}")
    shape = obj.attrs.get_id(key).shape
    if shape and int(np.prod(shape)) > _MAX_ATTR_ELEMENTS:
        raise ErtiError(
            f"{path}: attribute {where}{key!r} must be a single value, got shape {shape}"
        )
    value = obj.attrs[key]
    return value.decode("utf-8", errors="replace") if isinstance(value, bytes) else value


def _str_attr(obj, key: str, path: Path, where: str = "") -> str:
    value = _attr(obj, key, path, where)
    if not isinstance(value, str):
        raise ErtiError(
            f"{path}: attribute {where}{key!r} must be a string, got {short_repr(value)}"
        )
    return value


def _float_attr(obj, key: str, path: Path) -> float:
    value = np.asarray(_attr(obj, key, path))
    if value.dtype.kind not in "iuf" or value.size != 1:
        raise ErtiError(f"{path}: attribute {key!r} must be a number, got {short_repr(value)}")
    return float(value.reshape(()))


def _bool_attr(obj, key: str, path: Path) -> bool:
    value = _attr(obj, key, path)
    if not isinstance(value, (bool, np.bool_)):
        raise ErtiError(
            f"{path}: attribute {key!r} must be a boolean (true/false), got {short_repr(value)}"
        )
    return bool(value)


def _check_links(group, path: Path, where: str = "") -> None:
    """Refuse links out of the file (external links) and soft links (possible cycles)."""
    h5py = _h5py()
    for name in group:
        link = group.get(name, getlink=True)
        if isinstance(link, h5py.ExternalLink):
            raise ErtiError(
                f"{path}: {where}{name} is a link to another file ({link.filename}); "
                "erti reads only what is in the file"
            )
        if isinstance(link, h5py.SoftLink):
            raise ErtiError(f"{path}: {where}{name} is a soft link; erti reads only plain datasets")


def _dataset(f, key: str, path: Path, ndim: int) -> np.ndarray:
    h5py = _h5py()
    if key not in f or not isinstance(f[key], h5py.Dataset):
        raise ErtiError(f"{path}: missing dataset {key!r}")
    ds = f[key]
    if ds.is_virtual or ds.external:
        raise ErtiError(f"{path}: dataset {key!r} keeps its data outside the file; not read")
    if len(ds.shape) != ndim or ds.dtype.kind not in "iufb":
        raise ErtiError(
            f"{path}: dataset {key!r} must be a {ndim}-D numeric array, "
            f"got {ds.dtype} of shape {ds.shape}"
        )
    # the counts are converted to int64 once read: count those 8 bytes as well
    nbytes = float(np.prod([float(n) for n in ds.shape])) * (ds.dtype.itemsize + 8)
    check_memory(
        nbytes, f"dataset {key!r} ({' x '.join(map(str, ds.shape))} {ds.dtype})", str(path)
    )
    return np.asarray(ds[()])


def _group(f, key: str, path: Path):
    """The group ``key`` (a dataset of that name is refused, naming it)."""
    obj = f[key]
    if not isinstance(obj, _h5py().Group):
        raise ErtiError(f"{path}: {key!r} must be a group, got a dataset")
    return obj


def _read_truth(group, path: Path) -> Scene:
    _check_links(group, path, "truth/")
    text = _str_attr(group, "scene_json", path, "truth/")
    d = parse_json(text, f"{path}: truth/scene_json")
    return Scene.from_dict(d, source=f"{path}: truth")


def _check_format(f, path: Path) -> None:
    fmt = f.attrs.get("format")
    fmt = fmt.decode("utf-8", errors="replace") if isinstance(fmt, bytes) else fmt
    if fmt is None and "H" in f:  # what erti convert --to tal writes (tal's HDF5_TAL)
        raise ErtiError(
            f"{path}: a tal capture (HDF5_TAL), not an erti measurement file; convert it "
            f"first: erti convert {path} --to erti -o OUT.h5"
        )
    if not isinstance(fmt, str) or fmt != FORMAT_NAME:
        raise ErtiError(
            f"{path}: not an erti measurement file (format attribute {short_repr(fmt)}, "
            f"expected {FORMAT_NAME!r})"
        )
    version = np.asarray(f.attrs.get("format_version"))
    if version.dtype.kind not in "iu" or version.size != 1:
        raise ErtiError(
            f"{path}: format_version attribute must be an integer, got {short_repr(version)}"
        )
    version = int(version.reshape(()))
    if version != FORMAT_VERSION:
        raise ErtiError(
            f"{path}: measurement format version {version} is not supported by this erti "
            f"(reads version {FORMAT_VERSION}); upgrade erti or re-export the file"
        )


def read_hdf5(path: str | os.PathLike) -> Measurement:
    """Read a measurement written by :func:`write_measurement`.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    Measurement
        Exactly the measurement that was written, provenance included.

    Raises
    ------
    ErtiError
        One line naming the file and the problem: not HDF5 or truncated, wrong
        ``format`` or unsupported ``format_version``, missing or malformed datasets,
        invalid contents.
    """
    h5py = _h5py()
    path = Path(path)
    check_input_file(path, "measurement file")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise ErtiError(f"{path}: cannot open HDF5 file (truncated or corrupt?): {exc}") from None
    with read_errors(path, "HDF5 file"), f:  # a damaged file: one line
        _check_format(f, path)
        _check_links(f, path)
        counts = _dataset(f, "counts", path, 2)
        angles = _dataset(f, "spot_angles_rad", path, 1)
        bin_width_s = _float_attr(f, "bin_width_s", path)
        dwell_s = _float_attr(f, "dwell_s", path)
        first_known = _bool_attr(f, "first_bin_known", path)
        first_bin_s = _float_attr(f, "first_bin_s", path) if first_known else None
        irf = _dataset(f, "irf", path, 1) if "irf" in f else None
        truth = _read_truth(_group(f, "truth", path), path) if "truth" in f else None
        if "provenance" not in f:
            raise ErtiError(f"{path}: missing group 'provenance'")
        prov = _group(f, "provenance", path)
        provenance = Provenance(
            **{
                k: _str_attr(prov, k, path, "provenance/")
                for k in ("source", "format", "reader_version", "notes")
            }
        )

    # Validate with this file named in any error, then restore the stored provenance.
    meas = Measurement(
        counts=counts,
        bin_width_s=bin_width_s,
        spot_angles_rad=angles,
        dwell_s=dwell_s,
        first_bin_s=first_bin_s,
        irf=irf,
        truth=truth,
        provenance=Provenance(source=str(path), format="erti-hdf5"),
    )
    return meas.replace(provenance=provenance)
