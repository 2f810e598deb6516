"""The interactive 3D view of the room for the HTML report (plotly.js, inlined)."""

from __future__ import annotations

import math

import numpy as np

from erti.mesh import ceiling_outline_xy, facet_quads
from erti.reconstruction import Reconstruction

__all__ = ["SCENE_DIV_ID", "facet_hover_text", "scene_figure", "scene_html"]

#: The id of the report's 3D plot <div> (the browser test drives it).
SCENE_DIV_ID = "erti-scene-3d"

#: Existence-probability levels: facets are grouped into one trace per level so that
#: their opacity can show how sure the posterior is (a plotly mesh has one opacity).
_EXISTENCE_LEVELS = (0.25, 0.5, 0.75, 1.0)


def facet_hover_text(result: Reconstruction) -> list[str]:
    """One hover label per facet: wedge, range, height (+- std), albedo, orientation, p."""
    out = []
    for f in result.facets:
        s = f.std
        out.append(
            f"<b>facet in wedge {f.wedge}</b><br>"
            f"range {f.distance_m:.3f} ± {s.get('distance_m', 0.0):.3f} m<br>"
            f"height {f.height_m:.3f} ± {s.get('height_m', 0.0):.3f} m<br>"
            f"albedo {f.albedo:.3g} ± {s.get('albedo', 0.0):.2g}<br>"
            f"orientation {math.degrees(f.orientation_rad):.1f} ± "
            f"{math.degrees(s.get('orientation_rad', 0.0)):.1f} deg<br>"
            f"existence probability {f.existence_probability:.2f}"
        )
    return out


def scene_figure(result: Reconstruction):
    """A :class:`plotly.graph_objects.Figure` of the room: facets, ceiling, wall, edge.

    Facets are coloured by albedo (one shared colour bar) and grouped by existence
    probability into translucent levels; hovering a facet shows its numbers.
    """
    import plotly.graph_objects as go

    quads = facet_quads(result)
    albedo = np.array([f.albedo for f in result.facets])
    cmin = float(albedo.min()) if albedo.size else 0.0
    cmax = float(np.percentile(albedo, 95)) if albedo.size else 1.0
    cmax = cmax if cmax > cmin else cmin + 1.0
    texts = facet_hover_text(result)
    prob = np.array([f.existence_probability for f in result.facets])
    level = np.searchsorted(_EXISTENCE_LEVELS, np.clip(prob, 0.0, 1.0) - 1e-12)
    traces = []
    shown_colorbar = False
    for li, opacity in enumerate(_EXISTENCE_LEVELS):
        idx = np.flatnonzero(level == li)
        if idx.size == 0:
            continue
        v = quads[idx].reshape(-1, 3)
        base = 4 * np.arange(idx.size)
        i = np.concatenate([base, base])
        j = np.concatenate([base + 1, base + 2])
        k = np.concatenate([base + 2, base + 3])
        traces.append(
            go.Mesh3d(
                x=v[:, 0],
                y=v[:, 1],
                z=v[:, 2],
                i=i,
                j=j,
                k=k,
                intensity=np.repeat(albedo[idx], 4),
                intensitymode="vertex",
                colorscale="Viridis",
                cmin=cmin,
                cmax=cmax,
                showscale=not shown_colorbar,
                colorbar={"title": {"text": "albedo"}, "len": 0.6},
                opacity=max(0.2, opacity),
                flatshading=True,
                text=np.repeat(np.array(texts, dtype=object)[idx], 4),
                hovertemplate="%{text}<extra></extra>",
                name=f"facets (p <= {opacity:.2f})",
                showlegend=False,
            )
        )
        shown_colorbar = True

    pts = np.vstack([np.zeros((1, 2)), quads[:, :2, :2].reshape(-1, 2)])
    reach = max(1.0, float(np.abs(pts).max()))
    ceiling = result.detected_ceiling
    top = max([ceiling.height_m if ceiling else 0.0] + [f.height_m for f in result.facets] + [1.0])
    if ceiling is not None:
        ring = ceiling_outline_xy(result)
        if len(ring) >= 3:
            n = len(ring)
            c = result.ceiling
            traces.append(
                go.Mesh3d(
                    x=ring[:, 0],
                    y=ring[:, 1],
                    z=np.full(n, c.height_m),
                    i=np.zeros(n - 2, dtype=int),
                    j=np.arange(1, n - 1),
                    k=np.arange(2, n),
                    color="lightsteelblue",
                    opacity=0.18,
                    hovertemplate=(
                        f"<b>ceiling</b><br>height {c.height_m:.3f} ± "
                        f"{c.height_std_m:.3f} m<br>albedo {c.albedo:.3g} ± "
                        f"{c.albedo_std:.2g}<extra></extra>"
                    ),
                    name="ceiling",
                )
            )
    traces.append(
        go.Mesh3d(
            x=[0, reach, reach, 0],
            y=[0, 0, 0, 0],
            z=[0, 0, top, top],
            i=[0, 0],
            j=[1, 2],
            k=[2, 3],
            color="gray",
            opacity=0.25,
            hovertemplate="occluding wall (y = 0)<extra></extra>",
            name="occluding wall",
        )
    )
    traces.append(
        go.Scatter3d(
            x=[0, 0],
            y=[0, 0],
            z=[0, top],
            mode="lines",
            line={"color": "black", "width": 8},
            hovertemplate="edge (z axis)<extra></extra>",
            name="edge",
            showlegend=False,
        )
    )
    rx, ry = [], []
    for w in result.wedges:
        for t in (w.theta_min_rad, w.theta_max_rad):
            rx += [0.0, reach * math.cos(t), None]
            ry += [0.0, reach * math.sin(t), None]
    if rx:
        traces.append(
            go.Scatter3d(
                x=rx,
                y=ry,
                z=[0.0 if v is not None else None for v in rx],
                mode="lines",
                line={"color": "lightgray", "width": 1},
                hoverinfo="skip",
                name="wedge rays",
                showlegend=False,
            )
        )
    fig = go.Figure(data=traces)
    fig.update_layout(
        scene={
            "aspectmode": "data",
            "xaxis": {"title": {"text": "x (m)"}},
            "yaxis": {"title": {"text": "y (m)"}},
            "zaxis": {"title": {"text": "z (m)"}},
            "camera": {"eye": {"x": -0.35, "y": -1.55, "z": 1.05}, "up": {"x": 0, "y": 0, "z": 1}},
        },
        margin={"l": 0, "r": 0, "t": 10, "b": 0},
        height=560,
        paper_bgcolor="white",
    )
    return fig


def scene_html(result: Reconstruction) -> str:
    """The 3D view as an HTML fragment with plotly.js inlined (works offline)."""
    fig = scene_figure(result)
    return fig.to_html(
        full_html=False,
        include_plotlyjs=True,
        div_id=SCENE_DIV_ID,
        config={"displaylogo": False, "responsive": True},
    )
