"""The 2.5D scene in 3D: vertical facets from the floor, the ceiling, the wall and the edge."""

from __future__ import annotations

from typing import Literal

import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from erti.errors import ErtiError
from erti.mesh import ceiling_outline_xy, facet_quads
from erti.reconstruction import Reconstruction

__all__ = ["plot_scene_3d"]


def plot_scene_3d(
    result: Reconstruction,
    *,
    color_by: Literal["albedo", "range"] = "albedo",
    elevation_deg: float = 42.0,
    azimuth_deg: float = -98.0,
) -> Figure:
    """Draw the reconstructed room in 3D.

    Each facet is a vertical quadrilateral from the floor up to its height between its
    floor end points ``p0`` and ``p1``, coloured by albedo or by range (colour bar), with
    opacity given by its existence probability. The ceiling is a translucent polygon over
    the reconstructed extent (:func:`erti.export.ceiling_outline_xy`); the occluding wall
    (along +x at y = 0) is a grey translucent plane and the edge (the z axis) a thick
    black line. The default view looks into the hidden room from behind and above the
    edge, as in the 2020 paper's figures.

    Parameters
    ----------
    result : Reconstruction
    color_by : {"albedo", "range"}
        Facet colour: albedo (relative) or ``distance_m`` (m).
    elevation_deg, azimuth_deg : float
        Matplotlib 3D view angles (degrees).

    Returns
    -------
    matplotlib.figure.Figure
        One 3D axes and one colour bar axes.
    """
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    if color_by not in ("albedo", "range"):
        raise ErtiError(f"color_by must be 'albedo' or 'range', got {color_by!r}")
    fig = Figure(figsize=(8.0, 6.0), layout="constrained")
    ax = fig.add_subplot(projection="3d")

    quads = facet_quads(result)
    if color_by == "albedo":
        values = np.array([f.albedo for f in result.facets])
        label, cmap = "albedo (relative)", "viridis"
    else:
        values = np.array([f.distance_m for f in result.facets])
        label, cmap = "range (m)", "plasma"
    # Colour scale up to the 95th percentile, so that a few very bright facets do not
    # wash out the rest (the colour bar shows the clipping).
    lo, hi = (values.min(), np.percentile(values, 95)) if values.size else (0.0, 1.0)
    clipped = bool(values.size and values.max() > hi)
    norm = Normalize(vmin=lo, vmax=hi if hi > lo else lo + 1.0)
    mappable = ScalarMappable(norm=norm, cmap=cmap)

    ceiling = result.detected_ceiling
    ceiling_h = ceiling.height_m if ceiling is not None else None
    top = max([ceiling_h or 0.0] + [f.height_m for f in result.facets] + [1.0])
    pts = np.vstack([np.zeros((1, 2)), quads[:, :2, :2].reshape(-1, 2)])  # origin + ends
    reach = max(1.0, float(np.abs(pts).max()))

    # The occluding wall: the plane y = 0, x in [0, reach], floor to the top.
    wall = [[(0, 0, 0), (reach, 0, 0), (reach, 0, top), (0, 0, top)]]
    ax.add_collection3d(Poly3DCollection(wall, facecolor="0.6", edgecolor="0.35", alpha=0.18))
    ax.plot([0, 0], [0, 0], [0, top], color="k", lw=3.0, label="edge")

    if len(quads):
        colors = mappable.to_rgba(values)
        colors[:, 3] = np.clip([f.existence_probability for f in result.facets], 0.15, 1.0)
        ax.add_collection3d(
            Poly3DCollection(list(quads), facecolors=colors, edgecolors="k", linewidths=0.3)
        )
    if ceiling_h is not None:
        outline = ceiling_outline_xy(result)
        if len(outline) >= 3:
            ring = np.column_stack([outline, np.full(len(outline), ceiling_h)])
            ax.add_collection3d(
                Poly3DCollection([ring], facecolor="tab:blue", edgecolor="tab:blue", alpha=0.12)
            )
    # Wedge rays on the floor, to show the angular sampling.
    rays = [
        [(0, 0, 0), (reach * np.cos(t), reach * np.sin(t), 0)]
        for w in result.wedges
        for t in (w.theta_min_rad, w.theta_max_rad)
    ]
    if rays:
        ax.add_collection3d(Line3DCollection(rays, colors="0.75", linewidths=0.4))

    xs = np.concatenate([pts[:, 0], [0.0, reach]])
    x_lo, x_hi = float(xs.min()) - 0.2, float(xs.max()) + 0.2
    y_hi = float(max(pts[:, 1].max(), 1.0)) + 0.2
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(-0.2, y_hi)
    ax.set_zlim(0, top * 1.05)
    ax.set_box_aspect((x_hi - x_lo, y_hi + 0.2, top * 1.05))
    ax.view_init(elev=elevation_deg, azim=azimuth_deg)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    title = f"{len(result.facets)} facets"
    if ceiling_h is not None:
        title += f", ceiling {ceiling_h:.2f} m"
    ax.set_title(title)
    fig.colorbar(mappable, ax=ax, shrink=0.6, label=label, extend="max" if clipped else "neither")
    return fig
