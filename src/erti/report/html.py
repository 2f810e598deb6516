"""One self-contained HTML file describing a reconstruction.

Everything is inlined (CSS, plotly.js for the interactive 3D view, figures as base64 PNG
data URIs), so the file opens offline and can be mailed or archived as one file.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
from collections.abc import Iterable
from datetime import UTC, datetime
from typing import Any

import numpy as np

from erti._version import __version__
from erti.errors import ErtiError
from erti.io.atomic import atomic_path
from erti.measurement import Measurement
from erti.reconstruction import Reconstruction
from erti.report.scene_plotly import scene_html

__all__ = ["DEFAULT_FIGURES", "render_report", "write_report"]

#: Static figures embedded by default (those needing a measurement are skipped without).
DEFAULT_FIGURES = ("plan_view", "fit", "measurement")
_KNOWN_FIGURES = ("plan_view", "fit", "measurement", "scene_3d")

_CSS = """
:root { --fg:#1d2430; --muted:#5b6473; --line:#dde2ea; --bg:#f6f8fb; --accent:#2f6fdd; }
* { box-sizing: border-box; }
body { margin:0; font:15px/1.5 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;
       color:var(--fg); background:var(--bg); }
header { background:#16233b; color:#fff; padding:22px 32px 18px; }
header h1 { margin:0 0 4px; font-size:22px; font-weight:600; }
header .sub { color:#b9c6dd; font-size:13px; word-break:break-all; }
.cards { display:flex; flex-wrap:wrap; gap:12px; margin-top:16px; }
.card { background:rgba(255,255,255,.08); border:1px solid rgba(255,255,255,.15);
        border-radius:8px; padding:8px 14px; min-width:130px; }
.card .k { font-size:11px; text-transform:uppercase; letter-spacing:.06em; color:#b9c6dd; }
.card .v { font-size:20px; font-weight:600; }
.card .v small { font-size:12px; font-weight:400; color:#b9c6dd; }
main { max-width:1200px; margin:0 auto; padding:8px 24px 40px; }
section { background:#fff; border:1px solid var(--line); border-radius:10px;
          margin:18px 0; padding:16px 20px; }
section h2 { margin:0 0 10px; font-size:17px; }
section p.note { color:var(--muted); font-size:13px; margin:4px 0 10px; }
img.fig { max-width:100%; height:auto; display:block; margin:0 auto; }
table { border-collapse:collapse; width:100%; font-size:13px; }
th, td { padding:4px 8px; border-bottom:1px solid var(--line); text-align:right; }
th { background:#eef2f8; position:sticky; top:0; }
td.l, th.l { text-align:left; }
.scroll { max-height:460px; overflow:auto; border:1px solid var(--line); border-radius:6px; }
.kv td:first-child { text-align:left; color:var(--muted); width:35%; }
.kv td { text-align:left; font-family:ui-monospace,Menlo,Consolas,monospace; font-size:12px; }
.grid2 { display:grid; grid-template-columns:1fr 1fr; gap:18px; }
@media (max-width: 900px) { .grid2 { grid-template-columns:1fr; } }
footer { color:var(--muted); font-size:12px; text-align:center; padding:10px; }
"""


def _e(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(value, default=str)
    return str(value)


def _max_rhat(diagnostics: dict[str, Any]) -> float | None:
    """The largest finite R-hat found anywhere under ``diagnostics["rhat"]``."""
    found: list[float] = []

    def walk(v: Any) -> None:
        if isinstance(v, dict):
            for x in v.values():
                walk(x)
        elif isinstance(v, (list, tuple)):
            for x in v:
                walk(x)
        elif isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
            found.append(float(v))

    if "rhat" in diagnostics:
        walk(diagnostics["rhat"])
    return max(found) if found else None


def _kv_table(d: dict[str, Any]) -> str:
    if not d:
        return '<p class="note">(none recorded)</p>'
    rows = "".join(f"<tr><td>{_e(k)}</td><td>{_e(_fmt(v))}</td></tr>" for k, v in d.items())
    return f'<table class="kv">{rows}</table>'


def _facet_table(result: Reconstruction) -> str:
    head = (
        "<tr><th>#</th><th>wedge</th><th>range (m)</th><th>&plusmn;</th><th>height (m)</th>"
        "<th>&plusmn;</th><th>albedo</th><th>&plusmn;</th><th>orientation (deg)</th>"
        "<th>&plusmn;</th><th>existence p</th><th>p0 (x, y) m</th><th>p1 (x, y) m</th>"
        "<th>ESS (range)</th><th>p per chain</th><th>p reaches ceiling</th><th>note</th></tr>"
    )
    rows = []
    for n, f in enumerate(result.facets):
        ess = (f.diagnostics.get("ess_bulk") or {}).get("distance_m")
        ess_cell = "&ndash;" if ess is None or ess != ess else f"{ess:.0f}"
        by_chain = [v for v in (f.diagnostics.get("existence") or {}).values() if v is not None]
        chains_cell = " / ".join(f"{v:.2f}" for v in by_chain) or "&ndash;"
        reach = f.reaches_ceiling_probability
        reach_cell = "&ndash;" if reach != reach else f"{reach:.2f}"
        flags = [
            *(["one chain only"] if f.existence_split else []),
            *(["seen only by its shadow"] if f.shadow_only else []),
        ]
        s = f.std
        rows.append(
            f"<tr><td>{n}</td><td>{f.wedge}</td><td>{f.distance_m:.3f}</td>"
            f"<td>{s.get('distance_m', 0.0):.3f}</td><td>{f.height_m:.3f}</td>"
            f"<td>{s.get('height_m', 0.0):.3f}</td><td>{f.albedo:.3g}</td>"
            f"<td>{s.get('albedo', 0.0):.2g}</td><td>{math.degrees(f.orientation_rad):.1f}</td>"
            f"<td>{math.degrees(s.get('orientation_rad', 0.0)):.1f}</td>"
            f"<td>{f.existence_probability:.2f}</td>"
            f"<td>({f.p0[0]:.2f}, {f.p0[1]:.2f})</td><td>({f.p1[0]:.2f}, {f.p1[1]:.2f})</td>"
            f"<td>{ess_cell}</td><td>{chains_cell}</td><td>{reach_cell}</td>"
            f"<td>{_e(', '.join(flags))}</td></tr>"
        )
    return f'<div class="scroll"><table id="facet-table">{head}{"".join(rows)}</table></div>'


def _fit_note(result: Reconstruction) -> str:
    """One sentence on the goodness of fit: chi^2/dof overall and the worst wedges."""
    fit = result.diagnostics.get("fit") or {}
    per = fit.get("wedge_chi2_per_dof")
    if "chi2_per_dof" not in fit or not per:
        return ""
    worst = sorted(range(len(per)), key=lambda k: -per[k])[:3]
    names = ", ".join(f"{result.wedges[k].index} ({per[k]:.2f})" for k in worst)
    return (
        f" Goodness of fit: chi<sup>2</sup>/dof {fit['chi2_per_dof']:.3f} overall "
        f"(1 = the noise alone); worst wedges {_e(names)}."
    )


def _convergence_section(result: Reconstruction) -> str:
    """Rank-normalised R-hat and bulk/tail ESS of the scalar summaries (Vehtari et al. 2021)."""
    d = result.diagnostics
    rhat, bulk, tail = (d.get(k) or {} for k in ("rhat", "ess_bulk", "ess_tail"))
    if not bulk:
        return ""

    def num(v: Any, fmt: str) -> str:
        return "&ndash;" if v is None or v != v else format(float(v), fmt)

    rows = "".join(
        f"<tr><td>{_e(name)}</td><td>{num(rhat.get(name), '.3f')}</td>"
        f"<td>{num(bulk.get(name), '.0f')}</td><td>{num(tail.get(name), '.0f')}</td></tr>"
        for name in bulk
    )
    return (
        "<section><h2>Chain convergence</h2>"
        '<p class="note">Rank-normalised split R&#770; (1 = the chains agree; &le; 1.05 is '
        "the usual bar) and bulk / tail effective sample sizes over all chains (Vehtari et "
        "al. 2021). Each facet's own ESS is in the facet table.</p>"
        '<table class="kv" id="convergence"><tr><th>quantity</th><th>R&#770;</th>'
        f"<th>bulk ESS</th><th>tail ESS</th></tr>{rows}</table></section>"
    )


def _figure_img(fig, alt: str) -> str:
    from erti.plotting import figure_png_bytes

    data = base64.b64encode(figure_png_bytes(fig)).decode("ascii")
    return f'<img class="fig" alt="{_e(alt)}" src="data:image/png;base64,{data}">'


def _figures(result, measurement, names) -> dict[str, str]:
    from erti import plotting

    out: dict[str, str] = {}
    if "scene_3d" in names:
        out["scene_3d"] = _figure_img(plotting.plot_scene_3d(result), "3D scene (static)")
    if "plan_view" in names:
        truth = measurement.truth if measurement is not None else None
        out["plan_view"] = _figure_img(plotting.plot_plan_view(result, truth=truth), "plan view")
    if measurement is not None and "fit" in names:
        out["fit"] = _figure_img(plotting.plot_fit(result, measurement), "fit per wedge")
    if measurement is not None and "measurement" in names:
        out["measurement"] = _figure_img(plotting.plot_measurement(measurement), "histograms")
    return out


def render_report(
    result: Reconstruction,
    measurement: Measurement | None = None,
    *,
    figures: Iterable[str] = DEFAULT_FIGURES,
) -> str:
    """The report as one HTML string (see :func:`write_report`)."""
    names = tuple(figures)
    unknown = sorted(set(names) - set(_KNOWN_FIGURES))
    if unknown:
        raise ErtiError(f"unknown report figure {unknown[0]!r} (known: {list(_KNOWN_FIGURES)})")
    figs = _figures(result, measurement, names)
    c = result.ceiling
    rhat = _max_rhat(result.diagnostics)
    chains = result.settings.get("chains")
    heights = np.array([f.height_m for f in result.facets])
    cards = [
        ("facets", f"{len(result.facets)} <small>in {len(result.wedges)} wedges</small>"),
        (
            "ceiling",
            "none"
            if c is None
            else f"{c.height_m:.2f} m <small>&plusmn; {c.height_std_m:.2f}</small>",
        ),
        ("runtime", f"{result.runtime_s:.1f} s"),
        (
            "chain agreement",
            "n/a <small>(no R-hat)</small>"
            if rhat is None
            else f"R&#770; &le; {rhat:.3f}"
            + (f" <small>{_e(chains)} chains</small>" if chains else ""),
        ),
        (
            "median facet height",
            f"{float(np.median(heights)):.2f} m" if heights.size else "&ndash;",
        ),
    ]
    cards_html = "".join(
        f'<div class="card"><div class="k">{_e(k)}</div><div class="v">{v}</div></div>'
        for k, v in cards
    )
    source = result.model.get("source")
    subtitle = f"input: {_e(result.input or '(not recorded)')}"
    if source:
        subtitle += f" &middot; computed by: {_e(source)}"

    sections = [
        '<section><h2>The hidden room in 3D</h2><p class="note">Drag to rotate, scroll to '
        "zoom, hover a facet for its numbers. Facets are coloured by albedo; fainter "
        "facets have lower existence probability. Grey: the occluding wall (y = 0); "
        "black: the edge; light blue: the ceiling over the reconstructed extent.</p>"
        f"{scene_html(result)}</section>"
    ]
    if "plan_view" in figs:
        sections.append(
            '<section><h2>Plan view</h2><p class="note">Facets coloured by height over a '
            "band of &plusmn;1 posterior std in range; opacity = existence probability."
            f"</p>{figs['plan_view']}</section>"
        )
    if "fit" in figs:
        sections.append(
            '<section><h2>Fit to the data, wedge by wedge</h2><p class="note">Differenced '
            "histograms (grey, &plusmn;1 sigma band) and the reconstruction's model "
            "transient with the nuisance terms (red); dotted lines mark facet ranges; the "
            "purple strip at the foot of each panel is the normalised residual "
            f"(&plusmn;5 sigma).{_fit_note(result)}</p>{figs['fit']}</section>"
        )
    if "measurement" in figs:
        sections.append(f"<section><h2>The measurement</h2>{figs['measurement']}</section>")
    if "scene_3d" in figs:
        sections.append(f"<section><h2>3D scene (static)</h2>{figs['scene_3d']}</section>")
    sections.append(
        f"<section><h2>Facets ({len(result.facets)})</h2>"
        '<p class="note">Range is the distance from the edge base to the facet\'s nearest '
        "point in its wedge; orientation is the signed rotation of the facet normal from "
        f"the wedge bisector.</p>{_facet_table(result)}</section>"
    )
    ceiling_d = (
        {}
        if c is None
        else {
            "height_m": c.height_m,
            "height_std_m": c.height_std_m,
            "albedo": c.albedo,
            "albedo_std": c.albedo_std,
        }
    )
    meas_d: dict[str, Any] = {}
    if measurement is not None:
        meas_d = {
            "source": measurement.provenance.source,
            "format": measurement.provenance.format,
            "spots": measurement.num_spots,
            "bins": measurement.num_bins,
            "bin_width_s": measurement.bin_width_s,
            "dwell_s": measurement.dwell_s,
            "notes": measurement.provenance.notes,
        }
    sections.append(
        '<div class="grid2">'
        f"<section><h2>Ceiling</h2>{_kv_table(ceiling_d)}</section>"
        f"<section><h2>Input</h2>{_kv_table({'result input': result.input, **meas_d})}</section>"
        f"<section><h2>Settings</h2>{_kv_table(result.settings)}</section>"
        f"<section><h2>Forward model</h2>{_kv_table(result.model)}</section>"
        "</div>"
        f"{_convergence_section(result)}"
        f"<section><h2>Diagnostics</h2>{_kv_table(result.diagnostics)}</section>"
    )
    stamp = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>erti report: {_e(os.path.basename(result.input) or 'reconstruction')}</title>"
        f"<style>{_CSS}</style></head><body>"
        f'<header><h1>erti reconstruction</h1><div class="sub">{subtitle}</div>'
        f'<div class="cards">{cards_html}</div></header>'
        f"<main>{''.join(sections)}</main>"
        f"<footer>erti {_e(__version__)} &middot; {stamp} &middot; frame: origin at the edge "
        "base, occluding wall along +x at y = 0, hidden scene y &gt; 0, z up, metres</footer>"
        "</body></html>\n"
    )


def write_report(
    result: Reconstruction,
    measurement: Measurement | None = None,
    path: str | os.PathLike | None = None,
    *,
    figures: Iterable[str] = DEFAULT_FIGURES,
) -> None:
    """Write the self-contained HTML report of ``result`` to ``path`` (atomically).

    Parameters
    ----------
    result : Reconstruction
    measurement : Measurement, optional
        The data it was computed from; adds the fit panels and the histogram image.
    path : path-like
        The ``.html`` file to write (required; keyword or third positional argument).
    figures : iterable of str
        Static figures to embed, from ``"plan_view"``, ``"fit"``, ``"measurement"``,
        ``"scene_3d"``; the interactive 3D view is always included.

    Raises
    ------
    ErtiError
        Unknown figure name, data inconsistent with the result, or unwritable ``path``.
    """
    if path is None:
        raise ErtiError("write_report needs an output path")
    text = render_report(result, measurement, figures=figures)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
