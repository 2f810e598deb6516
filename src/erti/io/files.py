"""Input files: refuse what is not a readable regular file before opening it.

Opening a FIFO blocks until a writer appears, and a character device can be read
forever, so every reader of erti checks first that its input is a regular file
(:func:`check_input_file`). Text inputs (configs, scenes, results) are read whole, so
:func:`read_text` also refuses files larger than :data:`MAX_TEXT_FILE_BYTES`.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import stat
from collections.abc import Iterator
from pathlib import Path

from erti.errors import ErtiError
from erti.limits import format_bytes

__all__ = ["MAX_TEXT_FILE_BYTES", "check_input_file", "file_sha256", "read_text"]

#: Largest text input erti reads (configs, scene files, result JSON): 256 MiB.
MAX_TEXT_FILE_BYTES = 256 * 2**20


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def check_input_file(path: str | os.PathLike, what: str = "file") -> os.stat_result:
    """The ``stat`` of ``path`` if it is an existing regular file (symlinks followed).

    Parameters
    ----------
    path : path-like
    what : str
        What the file should be (``"measurement file"``, ``"config file"``), for the
        message.

    Raises
    ------
    ErtiError
        ``"<path>: no such file (expected a <what>)"``, ``"<path>: is a directory, not a <what>"``,
        ``"<path>: is a FIFO (named pipe), not a <what>"``, or unreadable.
    """
    path = Path(path)
    try:
        st = path.stat()
    except FileNotFoundError:
        raise ErtiError(f"{path}: no such file (expected a {what})") from None
    except OSError as exc:
        raise ErtiError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ErtiError(f"{path}: is {_kind(st.st_mode)}, not a {what}")
    if not os.access(path, os.R_OK):
        raise ErtiError(f"{path}: cannot read: permission denied")
    return st


def read_text(path: str | os.PathLike, what: str = "file") -> str:
    """The UTF-8 text of a regular file of at most :data:`MAX_TEXT_FILE_BYTES`.

    Raises
    ------
    ErtiError
        Not a regular file (:func:`check_input_file`), too large, unreadable or not
        UTF-8 text.
    """
    path = Path(path)
    st = check_input_file(path, what)
    if st.st_size > MAX_TEXT_FILE_BYTES:
        raise ErtiError(
            f"{path}: {format_bytes(st.st_size)} is too large for a {what} "
            f"(at most {format_bytes(MAX_TEXT_FILE_BYTES)})"
        )
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_TEXT_FILE_BYTES + 1)
    except OSError as exc:
        raise ErtiError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if len(data) > MAX_TEXT_FILE_BYTES:
        raise ErtiError(f"{path}: too large for a {what}")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ErtiError(
            f"{path}: not UTF-8 text (byte {exc.start}); is it really a {what}?"
        ) from None


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 (hex) of a file's bytes, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@contextlib.contextmanager
def read_errors(path: str | os.PathLike, kind: str) -> Iterator[None]:
    """Make whatever a reading library raises inside the block one :class:`ErtiError` line.

    h5py and scipy raise ``OSError``, ``KeyError``, ``ValueError``, ``zlib.error``... on
    a damaged file; each becomes ``PATH: cannot read KIND (truncated or corrupt?):
    DETAIL`` (the first line of its message, at most 200 characters), a ``MemoryError``
    ``PATH: out of memory while reading the KIND``. An :class:`ErtiError` passes as it is.
    ``kind`` names the format, e.g. ``"HDF5 file"``.
    """
    try:
        yield
    except ErtiError:
        raise
    except MemoryError:
        raise ErtiError(f"{path}: out of memory while reading the {kind}") from None
    except Exception as exc:
        detail = str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__
        raise ErtiError(f"{path}: cannot read {kind} (truncated or corrupt?): {detail}") from None
