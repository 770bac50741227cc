"""The day's places and states in the form: hazard zones uploaded or drawn on the map, and a tracked
state pasted as JSON, sent as `spec.job.zones` and `spec.state` (issue 15 point 4, issue 14's shapes).

Where a drawn zone's corners are is worked out by Leaflet's own projection of the clicked pixels (not
by the page's code under test); what is sent is read off the real request to the real server, and
whatever that server answers (202, or a 422 about these fields) must show where it belongs. Both
window sizes of the issue: on the phone the corners are tapped, on a map the panel sheet must not cover.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from web_support import API_KEY, LiveServer, PageRecord, screenshot

pytestmark = pytest.mark.timeout(120)

ZONES = {
    "type": "FeatureCollection",
    "features": [
        {
            "type": "Feature",
            "properties": {"name": "Siziwang village"},
            # An open ring (no closing position): the page closes it.
            "geometry": {"type": "Polygon", "coordinates": [[[111.40, 42.00], [111.45, 42.00], [111.45, 42.04]]]},
        },
        {
            "type": "Feature",
            "properties": {},
            "geometry": {
                "type": "Polygon",
                "coordinates": [[[111.6, 42.1], [111.7, 42.1], [111.7, 42.2], [111.6, 42.2], [111.6, 42.1]]],
            },
        },
        {"type": "Feature", "properties": {"name": "a road"}, "geometry": {"type": "LineString", "coordinates": []}},
    ],
}
STATE = {
    "time_s": 300,
    "latitude_deg": 42.1,
    "longitude_deg": 111.4,
    "altitude_m": 5000,
    "velocity_enu_mps": [3, -1, -11.8],
    "stage": "main",
    "time_in_stage_s": 120,
    "half_widths": {"position_m": 50, "velocity_mps": 1},
}


def fresh(pg: Any, url: str) -> None:
    pg.goto(url + "/")
    pg.wait_for_selector("body[data-ready='1']")


def latlng_at(pg: Any, x: float, y: float) -> tuple[float, float]:
    ll = pg.evaluate(
        """([x, y]) => { const m = TubesApp.state.map, r = m.getContainer().getBoundingClientRect(),
                          l = m.containerPointToLatLng([x - r.left, y - r.top]); return [l.lat, l.lng]; }""",
        [x, y],
    )
    return float(ll[0]), float(ll[1])


def map_box(pg: Any) -> dict[str, float]:
    return dict(
        pg.eval_on_selector(
            "#map",
            "e => { const r = e.getBoundingClientRect(); return {x: r.left, y: r.top, w: r.width, h: r.height}; }",
        )
    )


def on_map(pg: Any, x: float, y: float) -> bool:
    """Is the topmost element at this pixel part of the map (not the panel sheet or a control over it)?"""
    return bool(
        pg.evaluate(
            """([x, y]) => { const e = document.elementFromPoint(x, y);
                          return !!e && !!e.closest('#map') && !e.closest('.leaflet-control'); }""",
            [x, y],
        )
    )


def test_zones_uploaded_and_drawn_and_a_state_go_into_the_spec(
    any_page: tuple[Any, PageRecord], live_server: LiveServer, tmp_path: Path
) -> None:
    pg, record = any_page
    touch = bool(pg.evaluate("navigator.maxTouchPoints > 0"))
    fresh(pg, live_server.url)
    upload = tmp_path / "villages.geojson"
    upload.write_text(json.dumps(ZONES))
    pg.set_input_files("#zone-file", str(upload))
    pg.wait_for_function("document.getElementById('zone-count').textContent === '2 zones'")
    note = pg.inner_text("#zone-note")
    assert "features[2]" in note and "LineString" in note, "the feature that is not a polygon is named"
    assert "Siziwang village" in pg.inner_text("#zone-list")
    assert "villages 2" in pg.inner_text("#zone-list"), "an unnamed zone takes the file's name and its number"

    # Draw a triangle: three clicks (taps) on the map, then Finish. The click does not copy a point meanwhile.
    pg.fill("#zone-name", "the lake")
    pg.click("#zone-draw")
    pg.wait_for_selector("#draw-bar", state="visible")
    box = map_box(pg)
    # Whole pixels: a touch lands on one (a tap at x.5 went to the next pixel, 0.0014° of longitude away).
    clicks = [
        (round(box["x"] + box["w"] * fx), round(box["y"] + box["h"] * fy))
        for fx, fy in ((0.6, 0.4), (0.75, 0.45), (0.65, 0.6))
    ]
    corners = []
    for x, y in clicks:
        assert on_map(pg, x, y), f"the corner at ({x}, {y}) is covered, the tap would miss the map"
        corners.append(latlng_at(pg, x, y))
        if touch:
            pg.touchscreen.tap(x, y)
        else:
            pg.mouse.click(x, y)
    assert pg.query_selector(".copy-popup") is None, "drawing a zone is not a click-to-copy"
    assert "3 corners" in pg.inner_text("#draw-hint")
    screenshot(pg, f"form-zone-drawing-{pg.viewport_size['width']}.png")
    pg.click("#zone-finish")
    assert pg.is_hidden("#draw-bar")
    assert pg.is_visible("#zone-count"), "after drawing, the panel (on a phone, its sheet) is back"
    assert pg.inner_text("#zone-count") == "3 zones"
    assert pg.locator("path.zone-input").count() == 3, "every zone to check is outlined on the map"

    pg.fill("#state-json", json.dumps(STATE))
    pg.select_option("#job-kind", "montecarlo")
    pg.fill("#job-n", "20")
    pg.fill("#api-key", API_KEY)
    with pg.expect_response(lambda r: r.url.endswith("/api/v1/jobs") and r.request.method == "POST") as info:
        pg.click("#submit-job")
    response = info.value
    spec = response.request.post_data_json["spec"]
    zones = spec["job"]["zones"]
    assert zones["type"] == "FeatureCollection"
    assert [f["properties"]["name"] for f in zones["features"]] == ["Siziwang village", "villages 2", "the lake"]
    for f in zones["features"]:
        ring = f["geometry"]["coordinates"][0]
        assert ring[0] == ring[-1] and len(ring) >= 4, "rings are closed"
    drawn = zones["features"][2]["geometry"]["coordinates"][0]
    for (lat, lon), (x_lon, x_lat) in zip(corners, drawn[:3], strict=True):
        assert x_lat == pytest.approx(lat, abs=1e-6) and x_lon == pytest.approx(lon, abs=1e-6)
    assert spec["state"] == STATE

    # Whatever the server says of these fields shows at them.
    if response.status == 422:
        locs = [
            tuple(x for i, x in enumerate(p["loc"]) if not (i == 0 and x == "body")) for p in response.json()["detail"]
        ]
        if any(loc[:3] == ("spec", "job", "zones") for loc in locs):
            pg.wait_for_selector("#zone-file[aria-invalid='true']")
        if any(loc[:2] == ("spec", "state") for loc in locs):
            pg.wait_for_selector("#state-json[aria-invalid='true']")
    else:
        assert response.status == 202, response.text()
    screenshot(pg, f"form-zones-state-{pg.viewport_size['width']}.png")
    assert record.blocked == []


def test_a_state_that_is_not_json_is_marked_before_sending(
    any_page: tuple[Any, PageRecord], live_server: LiveServer
) -> None:
    pg, _ = any_page
    fresh(pg, live_server.url)
    pg.fill("#api-key", API_KEY)
    pg.fill("#state-json", '{"altitude_m": 5000, "velocity_enu_mps": [1, 2]')
    sent: list[str] = []
    pg.on("request", lambda r: sent.append(r.url) if r.method == "POST" and r.url.endswith("/api/v1/jobs") else None)
    pg.click("#submit-job")
    pg.wait_for_selector("#state-json[aria-invalid='true']")
    assert "not JSON" in pg.inner_text("#submit-problems")
    pg.fill("#state-json", '{"altitude_m": 5000, "velocity_enu_mps": [1, 2]}')
    pg.click("#submit-job")
    pg.wait_for_function("document.getElementById('submit-problems').textContent.includes('three numbers')")
    assert sent == [], "nothing is sent while the page itself sees a problem"
