"""The file side of the ``erti-reconstruction`` JSON format.

Reading is bounded (a regular file of at most 256 MiB, strict JSON without ``NaN``,
no nesting deep enough to exhaust the parser's recursion) and returns plain data; the
schema and its validation live with the result (:mod:`erti.reconstruction`), which
builds on this module. Writing is strict JSON (no ``NaN``/``Infinity``), atomic.
"""

from __future__ import annotations

import json
import os
from typing import Any

from erti.errors import ErtiError
from erti.io.atomic import atomic_path
from erti.io.files import read_text
from erti.io.structured import parse_json

__all__ = ["read_result_json", "write_result_json"]


def read_result_json(path: str | os.PathLike) -> Any:
    """The parsed JSON of a result file.

    Raises
    ------
    ErtiError
        Missing, not a regular file, too large, not UTF-8, or not valid JSON.
    """
    return parse_json(read_text(path, "reconstruction file"), str(path))


def write_result_json(data: dict, path: str | os.PathLike) -> None:
    """Write ``data`` as indented strict JSON, atomically.

    Raises
    ------
    ErtiError
        A non-finite number in ``data``, or an unwritable destination.
    """
    try:
        text = json.dumps(data, indent=2, allow_nan=False)
    except ValueError as exc:
        raise ErtiError(f"{path}: cannot write the result as JSON: {exc}") from None
    with atomic_path(path) as tmp:
        tmp.write_text(text + "\n", encoding="utf-8")
