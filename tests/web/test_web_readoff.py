"""A map you can read off: cursor position, click to copy, distance and bearing, scales, north arrow,
ring sizes in the tooltip, a phone layout and a high-contrast palette.

Expected values come from outside the page's own code: Leaflet's projection for where a pixel is,
shapely for which rings hold a point, and a haversine written here for distances and bearings.
"""

from __future__ import annotations

import math
import re
from typing import Any

import pytest
from shapely.geometry import Point, Polygon
from web_support import LiveServer, PageRecord, SeededJobs, screenshot

from app.export.palette import altitude_colour

pytestmark = pytest.mark.timeout(120)
R_EARTH_M = 6371008.8


def open_job(pg: Any, server: LiveServer, job_id: str) -> None:
    pg.goto(f"{server.url}/#job={job_id}")
    pg.wait_for_selector("body[data-ready='1']")
    pg.wait_for_function("document.getElementById('message').textContent.includes('Showing job')")
    wait_map_still(pg)


# The view keeps moving for a while after "Showing job": fitBounds animates, and a loaded machine
# renders those frames late; the panel may still be sliding, which moves the map's container under
# Leaflet without it knowing. A pixel worked out meanwhile points elsewhere a frame later, so every
# read-off test first waits for a view that stays the same (centre, zoom, the container's place and
# size on the page) over a dozen frames with no zoom or pan animation running.
_STILL_JS = """() => new Promise((resolve) => {
  const m = TubesApp.state.map; let last = "", same = 0;
  const tick = () => {
    const c = m.getCenter(), r = m.getContainer().getBoundingClientRect();
    const key = [c.lat, c.lng, m.getZoom(), r.left, r.top, r.width, r.height].join(",");
    const moving = m._animatingZoom || (m._panAnim && m._panAnim._inProgress);
    if (key === last && !moving) { same += 1; } else { same = 0; last = key; }
    if (same >= 12) { resolve(true); } else { requestAnimationFrame(tick); }
  };
  tick();
})"""


def wait_map_still(pg: Any) -> None:
    pg.evaluate(_STILL_JS)


def rings(result: dict[str, Any]) -> list[dict[str, Any]]:
    return [f for f in result["features"] if f["properties"].get("kind") == "ring"]


def pixel_of(pg: Any, lat: float, lon: float) -> tuple[float, float]:
    """Page coordinates of a lat/lon, by Leaflet's own projection."""
    xy = pg.evaluate(
        """([lat, lon]) => { const m = TubesApp.state.map, p = m.latLngToContainerPoint([lat, lon]),
                              r = m.getContainer().getBoundingClientRect(); return [r.left + p.x, r.top + p.y]; }""",
        [lat, lon],
    )
    return float(xy[0]), float(xy[1])


def latlng_at(pg: Any, x: float, y: float) -> tuple[float, float]:
    ll = pg.evaluate(
        """([x, y]) => { const m = TubesApp.state.map, r = m.getContainer().getBoundingClientRect(),
                          l = m.containerPointToLatLng([x - r.left, y - r.top]); return [l.lat, l.lng]; }""",
        [x, y],
    )
    return float(ll[0]), float(ll[1])


def haversine(lat1: float, lon1: float, lat2: float, lon2: float) -> tuple[float, float]:
    f1, f2, dl = math.radians(lat1), math.radians(lat2), math.radians(lon2 - lon1)
    h = math.sin((f2 - f1) / 2) ** 2 + math.cos(f1) * math.cos(f2) * math.sin(dl / 2) ** 2
    d = 2 * R_EARTH_M * math.asin(math.sqrt(h))
    b = math.degrees(
        math.atan2(
            math.sin(dl) * math.cos(f2), math.cos(f1) * math.sin(f2) - math.sin(f1) * math.cos(f2) * math.cos(dl)
        )
    )
    return d, b % 360


def parse_dm(text: str) -> tuple[float, float]:
    (la_d, la_m, la_h), (lo_d, lo_m, lo_h) = re.findall(r"(\d+)° (\d+\.\d+)′ ([NSEW])", text)
    lat = (int(la_d) + float(la_m) / 60) * (1 if la_h == "N" else -1)
    lon = (int(lo_d) + float(lo_m) / 60) * (1 if lo_h == "E" else -1)
    return lat, lon


def test_cursor_position_in_decimal_degrees_and_degrees_minutes(
    page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, _ = page
    open_job(pg, live_server, seeded.finished)
    lon, lat = next(f for f in seeded.result["features"] if f["properties"]["kind"] == "landing")["geometry"][
        "coordinates"
    ]
    x, y = pixel_of(pg, lat, lon)
    pg.mouse.move(x, y)
    decimal = pg.inner_text("#cursor-readout .cursor-decimal")
    dm = pg.inner_text("#cursor-readout .cursor-dm")
    got = [float(v) for v in re.findall(r"(\d+\.\d+)°", decimal)]
    at_lat, at_lon = latlng_at(pg, round(x), round(y))  # the mouse sits on a whole pixel
    assert got[0] == pytest.approx(at_lat, abs=1e-5) and got[1] == pytest.approx(at_lon, abs=1e-5)
    # The landing itself, to within the pixel the mouse could sit on (half a pixel either way) at
    # the zoom the view fitted.
    px_lat, px_lon = (abs(a - b) for a, b in zip(latlng_at(pg, x + 1, y + 1), latlng_at(pg, x, y), strict=True))
    assert got[0] == pytest.approx(lat, abs=max(5e-4, px_lat))
    assert got[1] == pytest.approx(lon, abs=max(5e-4, px_lon))
    dm_lat, dm_lon = parse_dm(dm)
    assert dm_lat == pytest.approx(got[0], abs=1e-5) and dm_lon == pytest.approx(got[1], abs=1e-5)


def test_click_copies_the_point_and_says_which_rings_hold_it(
    browser: Any, live_server: LiveServer, seeded: SeededJobs
) -> None:
    from web_support import DESKTOP, PageRecord, block_network

    context = browser.new_context(viewport=DESKTOP)
    context.grant_permissions(["clipboard-read", "clipboard-write"], origin=live_server.url)
    block_network(context, PageRecord())
    pg = context.new_page()
    try:
        open_job(pg, live_server, seeded.finished)
        # The clipboard is the browser's, shared with every earlier test's page, and writeText needs
        # the document focused: without this, a page opened after others kept focus elsewhere, the
        # copy fell back to execCommand, and the test read an earlier test's point (deterministic in
        # the full suite, never alone).
        pg.bring_to_front()
        pg.evaluate("navigator.clipboard.writeText('nothing copied yet')")
        for toggle in ("#toggle-slider", "#toggle-nominal", "#toggle-landing"):
            pg.uncheck(toggle)
        ground = min(rings(seeded.result), key=lambda f: f["properties"]["altitude_m"])
        lon, lat = ground["properties"]["nominal_lonlat"]
        x, y = pixel_of(pg, lat, lon)
        pg.mouse.click(x, y)
        popup = pg.wait_for_selector(".copy-popup").inner_text()
        clip = pg.evaluate("navigator.clipboard.readText()")
        c_lat, c_lon = (float(v) for v in clip.split(","))
        # To within the pixel the click landed on, at the zoom the view fitted (as the cursor test).
        px_lat, px_lon = (abs(a - b) for a, b in zip(latlng_at(pg, x + 1, y + 1), latlng_at(pg, x, y), strict=True))
        assert c_lat == pytest.approx(lat, abs=max(5e-4, px_lat)) and c_lon == pytest.approx(lon, abs=max(5e-4, px_lon))
        assert popup.startswith("Copied")
        inside = sorted(
            f["properties"]["altitude_m"]
            for f in rings(seeded.result)
            if Polygon(f["geometry"]["coordinates"][0]).contains(Point(c_lon, c_lat))
        )
        assert ground["properties"]["altitude_m"] in inside
        assert "inside the rings at " + ", ".join(f"{a:,.0f} m" for a in inside) in popup
    finally:
        context.close()


def test_distance_and_bearing_tool(page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs) -> None:
    pg, _ = page
    open_job(pg, live_server, seeded.finished)
    top = max(rings(seeded.result), key=lambda f: f["properties"]["altitude_m"])
    ground = min(rings(seeded.result), key=lambda f: f["properties"]["altitude_m"])
    # Whole pixels: the points the page measures between are then the ones worked out here (a click
    # at x.5 lands on a neighbouring pixel, which turns a short bearing by tenths of a degree).
    (lon_a, lat_a), (lon_b, lat_b) = top["properties"]["nominal_lonlat"], ground["properties"]["nominal_lonlat"]
    a = tuple(float(round(v)) for v in pixel_of(pg, lat_a, lon_a))
    b = tuple(float(round(v)) for v in pixel_of(pg, lat_b, lon_b))
    pg.click("#measure-button")
    assert pg.get_attribute("#measure-button", "aria-pressed") == "true"
    pg.mouse.click(*a)
    pg.mouse.click(*b)
    text = pg.inner_text("#measure-result")
    km = float(re.search(r"([\d.]+) km", text).group(1))  # type: ignore[union-attr]
    nm = float(re.search(r"([\d.]+) NM", text).group(1))  # type: ignore[union-attr]
    bearing = float(re.search(r"bearing ([\d.]+)°", text).group(1))  # type: ignore[union-attr]
    la, lb = latlng_at(pg, round(a[0]), round(a[1])), latlng_at(pg, round(b[0]), round(b[1]))
    d, brg = haversine(*la, *lb)
    # A click is good to about a pixel: over a segment of n pixels that is 1/n of its length and
    # 1/n radians of its bearing (the fitted zoom decides n; at least the tool's own rounding).
    n_px = math.hypot(a[0] - b[0], a[1] - b[1])
    assert km * 1000 == pytest.approx(d, rel=max(0.01, 1.5 / n_px))
    assert nm * 1852 == pytest.approx(d, rel=max(0.01, 1.5 / n_px))
    assert bearing == pytest.approx(brg, abs=max(0.2, math.degrees(1.5 / n_px)))
    assert pg.locator(".measure-label").count() == 1
    screenshot(pg, "readoff-measure-1440.png")
    pg.keyboard.press("Escape")
    assert pg.get_attribute("#measure-button", "aria-pressed") == "false"
    assert pg.locator("path.measure-line").count() == 0


def test_scales_metric_and_nautical_and_north_arrow(
    page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, _ = page
    open_job(pg, live_server, seeded.finished)
    assert pg.locator(".tubes-north svg[aria-label='north arrow']").count() == 1

    # Read both bars and Leaflet's own metres per pixel at once, once the view has settled (a zoom
    # animation in between would compare two different scales).
    pg.wait_for_function("!TubesApp.state.map._animatingZoom && !TubesApp.state.map._panAnim?._inProgress")
    pg.wait_for_timeout(300)
    got = pg.evaluate(
        """() => { const m = TubesApp.state.map, y = m.getSize().y / 2;
                   const bar = s => { const e = document.querySelector(s);
                                      return [e.textContent, e.getBoundingClientRect().width]; };
                   return [bar('.scale-metric'), bar('.scale-nautical'),
                           m.distance(m.containerPointToLatLng([0, y]), m.containerPointToLatLng([100, y])) / 100]; }"""
    )
    units = {"km": 1000.0, "m": 1.0, "NM": 1852.0}

    def per_px(bar: list[Any]) -> float:
        value, unit = re.fullmatch(r"([\d.]+) (km|m|NM)", bar[0]).groups()  # type: ignore[union-attr]
        return float(value) * units[unit] / bar[1]  # border-box: the width is the bar drawn

    metric, nautical, leaflet = per_px(got[0]), per_px(got[1]), got[2]
    # Widths are whole pixels: a bar of about 100 px is exact to 1 %.
    assert metric == pytest.approx(leaflet, rel=0.015)
    assert nautical == pytest.approx(leaflet, rel=0.015)


def test_ring_tooltip_gives_area_radius_and_farthest_point(
    page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, _ = page
    open_job(pg, live_server, seeded.finished)
    tips = pg.evaluate(
        """() => TubesApp.state.result.entries.filter(e => e.group === 'ring')
                   .map(e => e.layer.getTooltip().getContent())"""
    )
    for ring in rings(seeded.result):
        p = ring["properties"]
        tip = next(t for t in tips if t.startswith(f"<b>{p['altitude_m']:,.0f} m"))
        radius_km = float(re.search(r"radius ≈ ([\d.]+) km", tip).group(1))  # type: ignore[union-attr]
        assert radius_km * 1000 == pytest.approx(math.sqrt(p["ring_area_m2"] / math.pi), rel=0.01)
        far_km = float(re.search(r"farthest ([\d.]+) km", tip).group(1))  # type: ignore[union-attr]
        assert far_km * 1000 == pytest.approx(p["max_radius_m"], rel=0.01)


def test_phone_panel_folds_away_legend_starts_folded_and_a_tap_shows_the_tooltip(
    phone: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, record = phone
    open_job(pg, live_server, seeded.finished)
    # Opening a result folds the sheet so the tube is on screen; the legend waits folded too.
    assert pg.evaluate("document.body.classList.contains('panel-folded')")
    assert pg.is_hidden("#panel")
    assert pg.get_attribute("#legend", "open") is None
    ground = min(rings(seeded.result), key=lambda f: f["properties"]["altitude_m"])
    box = pg.locator("path.tube-ring-ground").bounding_box()
    assert box is not None and box["y"] + box["height"] / 2 < 844, "the ground ring is on screen"
    # A point well inside the ground ring, away from the landing mark: the ground ring lies on top.
    landing = next(f for f in seeded.result["features"] if f["properties"]["kind"] == "landing")
    lx, ly = landing["geometry"]["coordinates"]
    ring = ground["geometry"]["coordinates"][0]
    far = max(ring, key=lambda v: (v[0] - lx) ** 2 + (v[1] - ly) ** 2)
    c = Polygon(ring).centroid
    lon, lat = c.x + 0.8 * (far[0] - c.x), c.y + 0.8 * (far[1] - c.y)
    assert Polygon(ring).contains(Point(lon, lat))
    pg.touchscreen.tap(*pixel_of(pg, lat, lon))
    tip = pg.wait_for_selector(".leaflet-tooltip").inner_text()
    assert "ground: landing footprint" in tip
    assert "°" in pg.inner_text("#cursor-readout"), "a tap shows where, as a hover does"
    screenshot(pg, "readoff-phone-tap-390.png")
    pg.click("#panel-toggle")
    assert pg.is_visible("#panel")
    assert pg.get_attribute("#panel-toggle", "aria-expanded") == "true"
    pg.click("#legend summary")
    assert pg.get_attribute("#legend", "open") is not None
    assert record.errors == [] and record.blocked == []


def test_high_contrast_palette(page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs) -> None:
    pg, _ = page
    open_job(pg, live_server, seeded.finished)
    alts = [f["properties"]["altitude_m"] for f in rings(seeded.result)]
    low, high = min(alts), max(alts)

    def strokes() -> dict[str, str]:
        return dict(
            pg.eval_on_selector_all(
                "path.tube-ring", "ps => ps.map(p => [p.getAttribute('stroke'), p.getAttribute('stroke-width')])"
            )
        )

    standard = strokes()
    assert set(standard) == {altitude_colour(a, low, high, "standard") for a in alts}
    assert "#fde725" not in standard, "no light yellow ring"
    pg.check("#toggle-contrast")
    contrast = strokes()
    assert set(contrast) == {altitude_colour(a, low, high, "contrast") for a in alts}
    assert altitude_colour(low, low, high, "contrast") == "#000000", "the ground ring is black"
    assert min(float(w) for w in contrast.values()) >= max(float(w) for w in standard.values())
    screenshot(pg, "readoff-contrast-1440.png")
    # The choice survives a reload.
    pg.reload()
    pg.wait_for_selector("body[data-ready='1']")
    pg.wait_for_selector("path.tube-ring")
    assert pg.is_checked("#toggle-contrast")
    assert set(strokes()) == set(contrast)
