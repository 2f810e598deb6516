"""Figures of measurements and reconstructions (matplotlib, no display needed).

Every function returns a :class:`matplotlib.figure.Figure` built without pyplot's global
state, so it renders with the Agg backend anywhere (servers, CI, tests). Save it with
``fig.savefig(path)`` or :func:`save_figure` (atomic).
"""

from erti.plotting.fit import plot_fit
from erti.plotting.measurement import plot_measurement
from erti.plotting.plan import plot_plan_view
from erti.plotting.save import figure_png_bytes, save_figure
from erti.plotting.scene3d import plot_scene_3d
from erti.plotting.standard import standard_figures, write_figures

__all__ = [
    "figure_png_bytes",
    "plot_fit",
    "plot_measurement",
    "plot_plan_view",
    "plot_scene_3d",
    "save_figure",
    "standard_figures",
    "write_figures",
]
