"""The plan view: wedges from the edge, facets as floor segments, uncertainty, truth."""

from __future__ import annotations

import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from erti.reconstruction import Reconstruction
from erti.scene import Scene

__all__ = ["plot_plan_view", "range_band_polygon"]


def range_band_polygon(p0, p1, distance_m: float, distance_std_m: float) -> np.ndarray:
    """The plan-view band swept by a facet when its range moves by +-1 std.

    A facet's end points lie on its wedge's two rays at distances proportional to its
    range ``u`` (``v = u cos(...)`` and the ray hits scale with ``v``; erti.geometry), so
    the facet at range ``u +- s`` has end points ``p * (1 +- s/u)``.

    Returns
    -------
    ndarray of shape (4, 2)
        Corners (x, y) in metres.
    """
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    if distance_m <= 0:
        return np.array([p0, p1, p1, p0])
    lo = max(0.0, 1.0 - distance_std_m / distance_m)
    hi = 1.0 + distance_std_m / distance_m
    return np.array([p0 * lo, p1 * lo, p1 * hi, p0 * hi])


def plot_plan_view(result: Reconstruction, *, truth: Scene | None = None) -> Figure:
    """Draw the reconstruction seen from above.

    Thin grey rays from the edge bound the wedges; each facet is a floor segment from
    ``p0`` to ``p1`` coloured by its height (colour bar), drawn with opacity equal to
    its existence probability, over a band showing +-1 posterior std of its range. The
    occluding wall is the thick black line along +x at y = 0 and the edge the black dot
    at the origin. Facets seen only by their shadow (:attr:`FacetEstimate.shadow_only`,
    docs/open-side.md) get a dotted black line on top. A ground-truth scene, if given, is
    overlaid in red (walls as dashed segments, cylinders as circles).

    Parameters
    ----------
    result : Reconstruction
    truth : Scene, optional

    Returns
    -------
    matplotlib.figure.Figure
        One plan axes and one colour bar axes.
    """
    fig = Figure(figsize=(7.5, 5.0), layout="constrained")
    ax = fig.add_subplot()
    facets = result.facets
    ends = np.array([p for f in facets for p in (f.p0, f.p1)]).reshape(-1, 2)
    extra = []
    if truth is not None:
        extra += [p for w in truth.walls for p in (w.p0, w.p1)]
        extra += [
            (c.center[0] + s * c.radius_m, c.center[1] + s * c.radius_m)
            for c in truth.cylinders
            for s in (-1, 1)
        ]
    allpts = np.vstack([np.zeros((1, 2)), ends, np.asarray(extra, float).reshape(-1, 2)])
    reach = max(1.0, 1.1 * float(np.hypot(allpts[:, 0], allpts[:, 1]).max()))

    rays = [
        [(0.0, 0.0), (reach * np.cos(t), reach * np.sin(t))]
        for w in result.wedges
        for t in (w.theta_min_rad, w.theta_max_rad)
    ]
    ax.add_collection(LineCollection(rays, colors="0.8", linewidths=0.5, zorder=1))

    heights = np.array([f.height_m for f in facets])
    hmax = float(heights.max()) if heights.size else 1.0
    ceiling_h = result.ceiling.height_m if result.ceiling is not None else None
    norm = Normalize(vmin=0.0, vmax=max(hmax, ceiling_h or 0.0, 1e-3))
    mappable = ScalarMappable(norm=norm, cmap="viridis")
    if facets:
        colors = mappable.to_rgba(heights)
        alpha = np.clip([f.existence_probability for f in facets], 0.1, 1.0)
        bands = [
            range_band_polygon(f.p0, f.p1, f.distance_m, f.std.get("distance_m", 0.0))
            for f in facets
        ]
        band_colors = colors.copy()
        band_colors[:, 3] = 0.3 * alpha
        ax.add_collection(
            PolyCollection(bands, facecolors=band_colors, edgecolors="none", zorder=2)
        )
        seg_colors = colors.copy()
        seg_colors[:, 3] = alpha
        segments = [[f.p0, f.p1] for f in facets]
        ax.add_collection(LineCollection(segments, colors=seg_colors, linewidths=2.5, zorder=3))
        shadows = [[f.p0, f.p1] for f in facets if f.shadow_only]
        if shadows:  # facets seen only by what they hide (docs/open-side.md)
            ax.add_collection(
                LineCollection(shadows, colors="k", linewidths=1.0, linestyles=":", zorder=3.5)
            )

    if truth is not None:
        for w in truth.walls:
            ax.plot(*zip(w.p0, w.p1, strict=True), color="tab:red", ls="--", lw=1.2, zorder=4)
        for c in truth.cylinders:
            ax.add_patch(Circle(c.center, c.radius_m, fill=False, ec="tab:red", lw=1.2, zorder=4))

    ax.plot([0.0, reach], [0.0, 0.0], color="k", lw=4, solid_capstyle="butt", zorder=5)
    ax.plot([0.0], [0.0], "o", color="k", ms=6, zorder=6)
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-0.05 * reach, reach)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    handles = [
        Line2D([], [], color="k", lw=4, label="occluding wall"),
        Line2D([], [], color="k", marker="o", ls="none", label="edge"),
        Line2D([], [], color="0.8", lw=0.8, label="wedge rays"),
        Line2D(
            [], [], color=mappable.to_rgba(0.5 * norm.vmax), lw=2.5, label="facet (+-1 std band)"
        ),
    ]
    if any(f.shadow_only for f in facets):
        handles.append(Line2D([], [], color="k", ls=":", lw=1.0, label="seen only by its shadow"))
    if truth is not None:
        handles.append(Line2D([], [], color="tab:red", ls="--", label="ground truth"))
    ax.legend(handles=handles, loc="upper right", fontsize="small", framealpha=0.9)
    title = f"plan view: {len(facets)} facets in {len(result.wedges)} wedges"
    if ceiling_h is not None:
        title += f"; ceiling {ceiling_h:.2f} m"
    ax.set_title(title)
    fig.colorbar(mappable, ax=ax, label="facet height (m)", shrink=0.8)
    return fig
