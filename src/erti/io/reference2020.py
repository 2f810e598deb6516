"""Former home of :mod:`erti.reference2020` (the authors' 2020 reconstruction as an erti
result); kept so that ``from erti.io.reference2020 import ...`` still works.

The conversion builds a :class:`erti.reconstruction.Reconstruction`, a layer above
``erti.io``; the names are looked up lazily so that importing ``erti.io`` never imports
the result layer (no package cycle).
"""

from __future__ import annotations

from typing import Any


def __getattr__(name: str) -> Any:
    import erti.reference2020 as implementation

    return getattr(implementation, name)
