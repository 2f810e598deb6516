"""The live view: a page on 127.0.0.1 that grows with the map, in headless Chromium."""

from __future__ import annotations

import json
import urllib.request

import pytest
from live_helpers import small_settings

from erti.live import LiveReconstruction
from erti.live.serve import PLAN_DIV_ID, SCENE_DIV_ID, STATUS_ID, LiveServer


def test_server_serves_page_and_current_map(box_measurement):
    meas = box_measurement
    live = LiveReconstruction(small_settings(meas), seed=0)
    server = LiveServer(0, title="box")
    try:
        page = urllib.request.urlopen(server.url, timeout=10).read().decode()
        assert f'id="{PLAN_DIV_ID}"' in page and f'id="{SCENE_DIV_ID}"' in page
        assert "EventSource" in page and "<script src=" not in page  # plotly.js inlined
        assert json.load(urllib.request.urlopen(server.url + "map.json", timeout=10)) is None
        for j in range(3):
            live.add_spot(meas.counts[j], meas.dwell_s, float(meas.spot_angles_rad[j]))
        server.publish(live.snapshot())
        current = json.load(urllib.request.urlopen(server.url + "map.json", timeout=10))
        assert [w["index"] for w in current["wedges"]] == [0, 1]
    finally:
        server.close()


@pytest.mark.browser
@pytest.mark.slow
def test_page_grows_wedge_by_wedge_in_headless_chromium(box_measurement, chromium):
    executable = chromium
    from playwright.sync_api import sync_playwright

    meas = box_measurement
    live = LiveReconstruction(small_settings(meas), seed=0)
    server = LiveServer(0, title="box")
    errors: list[str] = []
    external: list[str] = []
    origin = f"http://127.0.0.1:{server.port}/"

    def route(r):
        if r.request.url.startswith(origin):
            r.continue_()
        else:  # the page must need nothing beyond 127.0.0.1
            external.append(r.request.url)
            r.abort()

    def shown():
        return json.loads(page.evaluate("() => document.body.dataset.wedges"))

    try:
        for j in range(2):
            live.add_spot(meas.counts[j], meas.dwell_s, float(meas.spot_angles_rad[j]))
        server.publish(live.snapshot())
        with sync_playwright() as p:
            browser = p.chromium.launch(
                executable_path=executable,
                args=["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader"],
            )
            try:
                page = browser.new_page(viewport={"width": 1280, "height": 800})
                page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
                page.on("pageerror", lambda e: errors.append(str(e)))
                page.route("**/*", route)
                page.goto(server.url)
                page.wait_for_function(
                    "() => JSON.parse(document.body.dataset.wedges).length === 1", timeout=60_000
                )
                assert shown() == [0]
                for j in range(2, 5):  # spot j -> wedge j - 1 appears, without a reload
                    live.add_spot(meas.counts[j], meas.dwell_s, float(meas.spot_angles_rad[j]))
                    server.publish(live.snapshot())
                    page.wait_for_function(
                        f"() => JSON.parse(document.body.dataset.wedges).includes({j - 1})",
                        timeout=60_000,
                    )
                    assert shown() == list(range(j))
                    pending = int(page.evaluate("() => document.body.dataset.pending"))
                    assert pending == meas.num_spots - 1 - j
                    status = page.locator(f"#{STATUS_ID}").inner_text()
                    assert status.startswith(f"spot {j + 1} of {meas.num_spots}")
                # the plan view draws the wedges done and those to come; the 3D view renders
                names = page.evaluate(
                    f"() => document.getElementById('{PLAN_DIV_ID}').data.map(t => t.name)"
                )
                assert "wedges done" in names and "wedges to come" in names
                assert any(n.startswith("wedge ") for n in names)
                page.wait_for_function(
                    f"() => document.getElementById('{SCENE_DIV_ID}').querySelector('canvas')",
                    timeout=60_000,
                )
                assert page.evaluate("() => performance.navigation.type") == 0  # no reload
            finally:
                browser.close()
    finally:
        server.close()
    assert external == []
    assert errors == []
