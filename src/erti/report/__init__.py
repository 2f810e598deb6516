"""The self-contained HTML report of a reconstruction (``erti report``)."""

from erti.report.html import DEFAULT_FIGURES, render_report, write_report
from erti.report.scene_plotly import SCENE_DIV_ID

__all__ = ["DEFAULT_FIGURES", "SCENE_DIV_ID", "render_report", "write_report"]
