"""Saving figures: atomically to a file, or to PNG bytes for the HTML report."""

from __future__ import annotations

import io
import os
from pathlib import Path

from matplotlib.figure import Figure

from erti.io.atomic import atomic_path

__all__ = ["figure_png_bytes", "save_figure"]


def save_figure(fig: Figure, path: str | os.PathLike, *, dpi: int = 120) -> None:
    """Write ``fig`` to ``path`` (format from the extension: png, svg, pdf) atomically."""
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi)


def figure_png_bytes(fig: Figure, *, dpi: int = 110) -> bytes:
    """The figure rendered as PNG bytes."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()
