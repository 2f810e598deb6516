"""One entry point for reading a measurement, whatever its format.

The format is recognised from the file's first bytes, not its extension: the HDF5
signature (erti's native format, :mod:`erti.io.hdf5`) or the MATLAB v5 header (the 2020
files, :mod:`erti.io.mat`).
"""

from __future__ import annotations

import os
from pathlib import Path

from erti.errors import ErtiError
from erti.io.files import check_input_file
from erti.measurement import Measurement

__all__ = ["detect_format", "read_measurement"]

_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
_MAT5_HEADER = b"MATLAB 5.0 MAT-file"
_MAT73_HEADER = b"MATLAB 7.3 MAT-file"


def detect_format(path: str | os.PathLike) -> str:
    """``"hdf5"`` or ``"mat"``, from the file's leading bytes.

    Raises
    ------
    ErtiError
        If the file is missing, a directory or anything but a regular file (a FIFO
        would block), unreadable, a MATLAB v7.3 file, or neither format.
    """
    path = Path(path)
    check_input_file(path, "measurement file")
    try:
        with open(path, "rb") as fh:
            head = fh.read(128)
    except OSError as exc:
        raise ErtiError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if head.startswith(_HDF5_SIGNATURE):
        return "hdf5"
    if head.startswith(_MAT5_HEADER):
        return "mat"
    if head.startswith(_MAT73_HEADER):
        raise ErtiError(f"{path}: MATLAB v7.3 files are not supported; re-save with save -v7")
    raise ErtiError(f"{path}: not a .mat or HDF5 file")


def read_measurement(path: str | os.PathLike, *, spot_span_rad: float | None = None) -> Measurement:
    """Read a measurement from a 2020 ``.mat`` file or an erti HDF5 file.

    Parameters
    ----------
    path : path-like or str
        A file, or a dataset name such as ``"erti2020:staircase_30s"``
        (:func:`erti.datasets.resolve`: a checked local copy, else downloaded).
    spot_span_rad : float, optional
        Angular span (rad) of the spot arc for ``.mat`` files that store no spot
        angles (default ``0.95 pi``). Giving it for a file that stores its angles (HDF5,
        the synthetic ``.mat`` files) is an error rather than silently ignored.

    Returns
    -------
    Measurement

    Raises
    ------
    ErtiError
        One line naming the file and the problem.
    """
    from erti import datasets

    if datasets.is_dataset_name(path):
        path = datasets.resolve(path)
    if detect_format(path) == "hdf5":
        if spot_span_rad is not None:
            raise ErtiError(
                f"{path}: HDF5 measurements store their spot angles; "
                "a spot span applies only to 2020 .mat files without them"
            )
        from erti.io.hdf5 import read_hdf5

        return read_hdf5(path)
    from erti.io.mat import read_mat

    return read_mat(path, spot_span_rad=spot_span_rad)
