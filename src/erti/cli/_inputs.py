"""Loading the inputs shared by ``erti plot``, ``erti report`` and ``erti export``."""

from __future__ import annotations

import sys
from pathlib import Path

from erti.errors import ErtiError
from erti.reconstruction import Reconstruction, load_reconstruction


def load_result(path: str) -> Reconstruction:
    """A reconstruction JSON file, or the authors' ``reference_out_*.mat`` (converted)."""
    p = Path(path)
    if p.suffix.lower() == ".mat":
        from erti.io.reference2020 import read_reference_reconstruction

        return read_reference_reconstruction(p)
    return load_reconstruction(p)


def load_measurement(result: Reconstruction, result_path: str, explicit: str | None):
    """The measurement named by ``--measurement``, else the result's ``input`` if readable.

    An explicit file that cannot be read is an error; an unreadable ``input`` is only
    noted on stderr (the figures that need data are then skipped).
    """
    from erti.io.read import read_measurement

    if explicit is not None:
        return read_measurement(explicit)
    if not result.input:
        return None
    candidates = [Path(result.input), Path(result_path).parent / result.input]
    for candidate in candidates:
        if candidate.is_file():
            try:
                return read_measurement(candidate)
            except ErtiError as exc:
                print(f"erti: note: not using the result's input ({exc})", file=sys.stderr)
                return None
    return None
