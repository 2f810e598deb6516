"""The live view: a page on 127.0.0.1 that grows with the map (server-sent events).

``GET /`` is one self-contained page (plotly.js inlined, no other request but its own
event stream); ``GET /events`` is a ``text/event-stream`` that sends an ``event: map``
with the current plan view, 3D view (the report's figure,
:func:`erti.report.scene_plotly.scene_figure`) and status whenever a new map is
published, so the page updates without reloading. ``GET /map.json`` is the current map.
Wedges still to come are drawn as grey sectors in the plan view.
"""

from __future__ import annotations

import errno
import html
import json
import math
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from erti.errors import ErtiError
from erti.reconstruction import Reconstruction

__all__ = ["PLAN_DIV_ID", "SCENE_DIV_ID", "LiveServer", "live_payload", "plan_figure"]

PLAN_DIV_ID = "erti-live-plan"
SCENE_DIV_ID = "erti-live-3d"
STATUS_ID = "erti-live-status"


def _sector(lo: float, hi: float, reach: float, num: int = 12) -> tuple[list, list]:
    t = [lo + (hi - lo) * i / (num - 1) for i in range(num)]
    xs = [0.0] + [reach * math.cos(a) for a in t] + [0.0, None]
    ys = [0.0] + [reach * math.sin(a) for a in t] + [0.0, None]
    return xs, ys


def plan_figure(result: Reconstruction):
    """The plan view as a plotly figure: wedges done (light), to come (grey), facets.

    Facets are floor segments ``p0 -> p1`` coloured by existence probability; hovering
    one shows its wedge, range and uncertainty.
    """
    import plotly.graph_objects as go

    pending = result.diagnostics.get("live", {}).get("pending_wedges_rad", [])
    dist = [f.distance_m for f in result.facets]
    reach = max([2.0] + [1.15 * d for d in dist])
    traces = []
    xs, ys = [], []
    for w in result.wedges:
        x, y = _sector(w.theta_min_rad, w.theta_max_rad, reach)
        xs += x
        ys += y
    traces.append(
        go.Scatter(
            x=xs,
            y=ys,
            fill="toself",
            mode="lines",
            line={"color": "rgba(47,111,221,0.35)", "width": 0.5},
            fillcolor="rgba(47,111,221,0.08)",
            hoverinfo="skip",
            name="wedges done",
            customdata=[w.index for w in result.wedges],
        )
    )
    xs, ys = [], []
    for lo, hi in pending:
        x, y = _sector(lo, hi, reach)
        xs += x
        ys += y
    traces.append(
        go.Scatter(
            x=xs or [None],
            y=ys or [None],
            fill="toself",
            mode="lines",
            line={"color": "rgba(120,120,120,0.5)", "width": 0.5},
            fillcolor="rgba(120,120,120,0.25)",
            hoverinfo="skip",
            name="wedges to come",
        )
    )
    for f in result.facets:
        traces.append(
            go.Scatter(
                x=[f.p0[0], f.p1[0]],
                y=[f.p0[1], f.p1[1]],
                mode="lines",
                line={
                    "color": f"rgba(200,40,40,{0.25 + 0.75 * f.existence_probability:.3f})",
                    "width": 4,
                },
                name=f"wedge {f.wedge}",
                showlegend=False,
                hovertemplate=(
                    f"<b>facet in wedge {f.wedge}</b><br>range {f.distance_m:.3f} ± "
                    f"{f.std.get('distance_m', 0.0):.3f} m<br>height {f.height_m:.2f} m<br>"
                    f"existence probability {f.existence_probability:.2f}<extra></extra>"
                ),
            )
        )
    traces.append(
        go.Scatter(
            x=[0.0, reach],
            y=[0.0, 0.0],
            mode="lines",
            line={"color": "black", "width": 3},
            name="occluding wall",
            hoverinfo="skip",
        )
    )
    fig = go.Figure(data=traces)
    fig.update_layout(
        xaxis={"title": {"text": "x (m)"}, "scaleanchor": "y", "range": [-reach, reach]},
        yaxis={"title": {"text": "y (m)"}, "range": [-0.1, reach]},
        margin={"l": 50, "r": 10, "t": 10, "b": 40},
        height=480,
        showlegend=True,
        legend={"x": 0, "y": 1},
        paper_bgcolor="white",
    )
    return fig


def live_payload(result: Reconstruction) -> str:
    """The JSON of one ``map`` event: plan and 3D figures, status, wedges done and to come."""
    from erti.report.scene_plotly import scene_figure

    live = result.diagnostics.get("live", {})
    expected = live.get("spots_expected")
    received = live.get("spots_received", 0)
    c = result.ceiling
    status = (
        f"spot {received}"
        + (f" of {expected}" if expected else "")
        + f" - {len(result.wedges)} wedges, {len(result.facets)} facets"
        + (f", ceiling {c.height_m:.2f} m" if c else "")
        + (" - final map" if live.get("finished") else "")
    )
    payload = {
        "status": status,
        "wedges": [w.index for w in result.wedges],
        "pending": len(live.get("pending_wedges_rad", [])),
        "plan": json.loads(plan_figure(result).to_json()),
        "scene": json.loads(scene_figure(result).to_json()) if result.wedges else None,
    }
    return json.dumps(payload, separators=(",", ":"))


_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>erti live</title>
<style>
body {{ margin:0; font:15px/1.5 system-ui,sans-serif; color:#1d2430; background:#f6f8fb; }}
header {{ background:#16233b; color:#fff; padding:14px 24px; }}
header h1 {{ margin:0; font-size:20px; }}
#{status} {{ color:#b9c6dd; }}
main {{ display:grid; grid-template-columns:1fr 1fr; gap:14px; padding:14px; }}
section {{ background:#fff; border:1px solid #dde2ea; border-radius:8px; padding:8px; }}
</style>
<script>{plotly}</script></head>
<body data-wedges="[]" data-pending="0">
<header><h1>erti live: {title}</h1><div id="{status}">waiting for the first wedge</div></header>
<main><section><div id="{plan}"></div></section><section><div id="{scene}"></div></section></main>
<script>
const cfg = {{displaylogo: false, responsive: true}};
const events = new EventSource("/events");
events.addEventListener("map", (ev) => {{
  const m = JSON.parse(ev.data);
  Plotly.react("{plan}", m.plan.data, m.plan.layout, cfg);
  if (m.scene) {{
    const cam = document.getElementById("{scene}")._fullLayout;
    if (cam && cam.scene) {{ m.scene.layout.scene.camera = cam.scene.camera; }}
    Plotly.react("{scene}", m.scene.data, m.scene.layout, cfg);
  }}
  document.getElementById("{status}").textContent = m.status;
  document.body.dataset.wedges = JSON.stringify(m.wedges);
  document.body.dataset.pending = String(m.pending);
}});
</script></body></html>
"""


class LiveServer:
    """Serve the live view on ``127.0.0.1:port`` from a background thread.

    Parameters
    ----------
    port : int
        0 picks a free port (see :attr:`port`).
    title : str
        Shown in the page header.

    Raises
    ------
    ErtiError
        The port is in use or cannot be bound.
    """

    def __init__(self, port: int, *, title: str = "") -> None:
        self._cond = threading.Condition()
        self._version = 0
        self._result: Reconstruction | None = None
        self._payload: tuple[int, str] | None = None
        self._closed = False
        self._title = title
        self._page: bytes | None = None
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:  # quiet
                pass

            def do_GET(self) -> None:
                path = self.path.split("?")[0]
                if path == "/":
                    self._send(200, "text/html; charset=utf-8", server.page())
                elif path == "/map.json":
                    r = server._result
                    body = json.dumps(r.to_dict() if r else None).encode()
                    self._send(200, "application/json", body)
                elif path == "/events":
                    server._stream(self)
                else:
                    self._send(404, "text/plain", b"not found")

            def _send(self, code: int, kind: str, body: bytes) -> None:
                self.send_response(code)
                self.send_header("Content-Type", kind)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

        try:
            self._httpd = ThreadingHTTPServer(("127.0.0.1", int(port)), Handler)
        except OverflowError:
            raise ErtiError(f"port {port} is not a valid port number") from None
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise ErtiError(f"port {port} on 127.0.0.1 is already in use") from None
            raise ErtiError(f"cannot serve on 127.0.0.1:{port}: {exc.strerror}") from None
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(target=self._httpd.serve_forever, daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        """The port served."""
        return int(self._httpd.server_address[1])

    @property
    def url(self) -> str:
        """``http://127.0.0.1:PORT/``."""
        return f"http://127.0.0.1:{self.port}/"

    def page(self) -> bytes:
        """The page (plotly.js inlined)."""
        if self._page is None:
            import plotly.offline

            self._page = _PAGE.format(
                plotly=plotly.offline.get_plotlyjs(),
                title=html.escape(self._title),
                plan=PLAN_DIV_ID,
                scene=SCENE_DIV_ID,
                status=STATUS_ID,
            ).encode("utf-8")
        return self._page

    def publish(self, result: Reconstruction) -> None:
        """Make ``result`` the current map; connected pages update."""
        with self._cond:
            self._result = result
            self._version += 1
            self._cond.notify_all()

    def _current_payload(self) -> tuple[int, str | None]:
        with self._cond:
            version, result = self._version, self._result
            cached = self._payload
        if result is None:
            return version, None
        if cached is not None and cached[0] == version:
            return cached
        text = live_payload(result)
        with self._cond:
            self._payload = (version, text)
        return version, text

    def _stream(self, handler: BaseHTTPRequestHandler) -> None:
        handler.send_response(200)
        handler.send_header("Content-Type", "text/event-stream")
        handler.send_header("Cache-Control", "no-cache")
        handler.end_headers()
        sent = 0
        try:
            while not self._closed:
                with self._cond:
                    if self._version == sent:
                        self._cond.wait(timeout=10.0)
                    changed = self._version != sent
                if self._closed:
                    break
                if not changed:
                    handler.wfile.write(b": keep-alive\n\n")
                    handler.wfile.flush()
                    continue
                version, text = self._current_payload()
                sent = version
                if text is not None:
                    handler.wfile.write(f"event: map\ndata: {text}\n\n".encode())
                    handler.wfile.flush()
        except (BrokenPipeError, ConnectionResetError):
            pass

    def close(self) -> None:
        """Stop serving."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._httpd.shutdown()
        self._httpd.server_close()
