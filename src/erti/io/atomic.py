"""Atomic file output: write to a temporary file beside the target, then rename.

An interrupted or failed write never damages an existing output file, and replacing
one keeps what a user would expect of ``cp``:

* the new file keeps the old file's permission bits (a private 0600 file stays private);
  a new file gets ``0666 & ~umask``;
* an output path that is a symbolic link is written *through*: the file the link points
  to is replaced, the link stays;
* a read-only target (no write permission bit, or not writable by this user) is
  refused, as is a directory or anything that is not a regular file (a FIFO, a device).
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

from erti.errors import ErtiError

__all__ = ["atomic_path", "check_output_path"]


def _resolve(path: Path) -> Path:
    """The file actually written: the final target of a symlink, else ``path``."""
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def check_output_path(path: str | os.PathLike) -> Path:
    """Check that ``path`` can be (re)written, without touching it.

    Parameters
    ----------
    path : path-like
        The output file.

    Returns
    -------
    Path
        The file that will actually be written (a symlink's target, else ``path``).

    Raises
    ------
    ErtiError
        The folder does not exist or is not writable; ``path`` is a directory, not a
        regular file, or read-only.
    """
    path = Path(path)
    target = _resolve(path)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise ErtiError(f"{path}: output folder {folder} does not exist")
    try:
        st = target.stat()
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise ErtiError(f"{path}: cannot write: {exc.strerror or exc}") from None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise ErtiError(f"{path}: is a directory, not an output file")
        if not stat.S_ISREG(st.st_mode):
            raise ErtiError(f"{path}: exists and is not a regular file; not replaced")
        if (st.st_mode & 0o222) == 0 or not os.access(target, os.W_OK):
            raise ErtiError(f"{path}: is read-only; not replaced")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ErtiError(f"{path}: cannot write to {folder}: permission denied")
    return target


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it onto ``path`` on success.

    Parameters
    ----------
    path : path-like
        Final destination. Its folder must exist. A symlink is written through to its
        target; an existing file's permission bits are kept.

    Yields
    ------
    Path
        Where to write. On an exception it is deleted and ``path`` is left untouched.

    Raises
    ------
    ErtiError
        As :func:`check_output_path`, or if the temporary file cannot be created.
    """
    path = Path(path)
    target = check_output_path(path)
    folder = target.parent if str(target.parent) else Path(".")
    try:
        mode = stat.S_IMODE(target.stat().st_mode)
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask  # mkstemp's 0600 would make new outputs private
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise ErtiError(f"{path}: cannot write to {folder}: {exc.strerror}") from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        os.chmod(tmp_path, mode)
        yield tmp_path
        os.replace(tmp_path, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise
