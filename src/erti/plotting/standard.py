"""The standard set of figures of a reconstruction, as ``erti plot`` and ``erti demo`` write it."""

from __future__ import annotations

import os
from pathlib import Path

from matplotlib.figure import Figure

from erti.errors import ErtiError
from erti.measurement import Measurement
from erti.reconstruction import Reconstruction

__all__ = ["standard_figures", "write_figures"]


def standard_figures(
    result: Reconstruction, measurement: Measurement | None = None
) -> dict[str, Figure]:
    """The figures of a reconstruction, by file stem.

    ``scene_3d`` and ``plan_view`` (with the measurement's ground truth overlaid, if it
    has one) always; ``fit`` and ``measurement`` when the measurement is given.
    """
    from erti.plotting.fit import plot_fit
    from erti.plotting.measurement import plot_measurement
    from erti.plotting.plan import plot_plan_view
    from erti.plotting.scene3d import plot_scene_3d

    truth = measurement.truth if measurement is not None else None
    figures = {
        "scene_3d": plot_scene_3d(result),
        "plan_view": plot_plan_view(result, truth=truth),
    }
    if measurement is not None:
        figures["fit"] = plot_fit(result, measurement)
        figures["measurement"] = plot_measurement(measurement)
    return figures


def write_figures(
    figures: dict[str, Figure],
    folder: str | os.PathLike,
    *,
    formats: tuple[str, ...] = ("png",),
) -> list[Path]:
    """Write each figure as ``folder/<stem>.<format>`` (atomically), creating ``folder``.

    Returns
    -------
    list of Path
        The files written, in order.

    Raises
    ------
    ErtiError
        ``folder`` exists and is not a folder, or cannot be created.
    """
    from erti.plotting.save import save_figure

    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise ErtiError(f"{out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ErtiError(f"{out}: cannot create the folder ({exc.strerror})") from None
    written = []
    for name, fig in figures.items():
        for ext in formats:
            path = out / f"{name}.{ext}"
            save_figure(fig, path)
            written.append(path)
    return written
