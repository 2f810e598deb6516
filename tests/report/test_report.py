"""The HTML report: self-contained, complete, and working in a real (headless) browser."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from erti.cli import main
from erti.errors import ErtiError
from erti.io.read import read_measurement
from erti.io.reference2020 import read_reference_reconstruction
from erti.report import SCENE_DIV_ID, render_report, write_report


@pytest.fixture(scope="module")
def ref(data_dir):
    return read_reference_reconstruction(data_dir / "reference_out_staircase_30s.mat")


@pytest.fixture(scope="module")
def report_without_data(ref, tmp_path_factory):
    path = tmp_path_factory.mktemp("report") / "report.html"
    write_report(ref, None, path)
    return path


def test_self_contained_and_complete(ref, report_without_data):
    text = report_without_data.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    # No external resources: no <script src>, no <link href>, images only as data URIs.
    assert not re.search(r"<script[^>]+src=", text)
    assert not re.search(r"<link[^>]+href=", text)
    assert all(s.startswith("data:") for s in re.findall(r'<img[^>]+src="([^"]+)"', text))
    assert f'id="{SCENE_DIV_ID}"' in text and "Plotly.newPlot" in text
    table = text.split('id="facet-table"')[1].split("</table>")[0]
    assert table.count("<tr>") == len(ref.facets) + 1  # header + one row per facet
    for needle in ("57 <small>in 44 wedges", "3.89 m", "259.4 s", "staircase_30s.mat"):
        assert needle in text


def test_with_measurement_has_fit_and_data(ref, data_dir, tmp_path):
    meas = read_measurement(data_dir / "staircase_30s.mat")
    text = render_report(ref, meas)
    images = re.findall(r'<img[^>]+src="data:image/png;base64,', text)
    assert len(images) == 3  # plan view, fit, histograms
    assert "Fit to the data" in text and "The measurement" in text


def test_unknown_figure_and_missing_path(ref, tmp_path):
    with pytest.raises(ErtiError, match="unknown report figure"):
        render_report(ref, figures=("histogram",))
    with pytest.raises(ErtiError, match="output path"):
        write_report(ref, None)


def test_cli_report(ref, tmp_path, capsys):
    result = tmp_path / "result.json"
    data = ref.to_dict()
    data["input"] = "no-such-measurement.mat"  # not readable: the report goes without it
    result.write_text(json.dumps(data))
    out = tmp_path / "r.html"
    assert main(["report", str(result), "-o", str(out)]) == 0
    assert "report of 57 facets" in capsys.readouterr().out
    before = out.read_bytes()
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "erti-reconstruction", "version": 1, "wedges": 3}')
    for argv in ([str(tmp_path / "missing.json")], [str(bad)]):
        assert main(["report", *argv, "-o", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("erti: error: ") and err.count("\n") == 1, err
        assert out.read_bytes() == before


def _ink(png: bytes) -> float:
    import io

    import matplotlib.image

    rgb = matplotlib.image.imread(io.BytesIO(png), format="png")[..., :3]
    background = rgb[2, 2]
    return float(np.mean(np.any(np.abs(rgb - background) > 0.04, axis=-1)))


@pytest.mark.browser
@pytest.mark.slow
def test_report_in_headless_chromium(report_without_data, chromium):
    executable = chromium
    from playwright.sync_api import sync_playwright

    errors: list[str] = []
    external: list[str] = []

    def route(r):
        url = r.request.url
        if url.startswith(("file:", "data:", "blob:")):
            r.continue_()
        else:  # the report must need no network
            external.append(url)
            r.abort()

    eye_js = f"() => document.getElementById('{SCENE_DIV_ID}')._fullLayout.scene.camera.eye"
    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=executable,
            args=["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader"],
        )
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.route("**/*", route)
            page.goto(report_without_data.as_uri())
            page.wait_for_function(
                f"() => {{ const d = document.getElementById('{SCENE_DIV_ID}');"
                " return d && d._fullLayout && d.querySelector('canvas'); }",
                timeout=60_000,
            )
            page.wait_for_timeout(1000)
            plot = page.locator(f"#{SCENE_DIV_ID}")
            before = plot.screenshot()
            assert _ink(before) > 0.05, "the 3D view looks blank"
            eye0 = page.evaluate(eye_js)
            box = plot.bounding_box()
            cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
            # Hovering over the room reports a facet's numbers.
            page.evaluate(
                f"() => {{ window._hover = []; document.getElementById('{SCENE_DIV_ID}')"
                ".on('plotly_hover', e => e.points.forEach(q => window._hover.push("
                "String(q.text || ''))))}"
            )
            for dx in range(-200, 201, 50):
                for dy in range(-150, 151, 50):
                    page.mouse.move(cx + dx, cy + dy, steps=2)
                    page.wait_for_timeout(40)
            hovered = page.evaluate("() => window._hover")
            assert any("facet in wedge" in t and "height" in t for t in hovered), hovered[:3]
            page.mouse.move(cx, cy)
            page.mouse.down()
            for i in range(1, 11):
                page.mouse.move(cx + 12 * i, cy + 4 * i)
            page.mouse.up()
            page.wait_for_timeout(500)
            eye1 = page.evaluate(eye_js)
            after = plot.screenshot()
            # Negative control: the same listeners do catch a thrown error.
            probe: list[str] = []
            page2 = browser.new_page()
            page2.on("pageerror", lambda e: probe.append(str(e)))
            page2.set_content("<script>throw new Error('probe error')</script>")
            page2.wait_for_timeout(200)
            assert any("probe error" in e for e in probe)
        finally:
            browser.close()
    moved = max(abs(eye1[k] - eye0[k]) for k in "xyz")
    assert moved > 0.05, f"dragging did not rotate the camera: {eye0} -> {eye1}"
    assert after != before
    assert not errors, f"JavaScript errors: {errors}"
    assert not external, f"the report tried to load {external}"
