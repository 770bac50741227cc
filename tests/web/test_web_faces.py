"""A faces-method tube on the map (docs/tube.md "The faces method"): rings with holes and parts, and
the slider on the engine's level grid (``kind: "ring_level"``).

The result is made up (tests/web/web_synthetic.py ``faces_tube``): a disc at 9 km, an annulus at
5 km (a Polygon with a hole), two parts at 1 km (a MultiPolygon), and 17 levels 500 m apart whose
topology changes (disc, annulus, two parts one with a hole, two parts). Expected areas, parts and
holes are the features' own properties; which pixel is inside what comes from Leaflet's projection
and the browser's own hit testing of the drawn SVG.
"""

from __future__ import annotations

import json
import math
import statistics
import uuid
from typing import Any

import pytest
from web_support import ARTIFACTS, SETTLE_MAP_JS, LiveServer, PageRecord, screenshot
from web_synthetic import M_PER_DEG_LAT, ORIGIN_LAT, ORIGIN_LON, faces_tube

pytestmark = pytest.mark.timeout(120)


def fmt_area(m2: float) -> str:
    """The page's fmtArea (web/js/util.js): km² as JavaScript's toPrecision(3) writes it (0.100 to 999)."""
    if m2 < 1e5:
        return f"{round(m2):,} m²"
    km2 = m2 / 1e6
    return f"{km2:.{max(0, 2 - math.floor(math.log10(km2)))}f} km²"


def fmt_shape(parts: int, holes: int) -> str:
    """The page's fmtShape (web/js/util.js)."""
    return f"{parts} part{'s' if parts != 1 else ''}, " + (
        "no holes" if holes == 0 else f"{holes} hole{'s' if holes != 1 else ''}"
    )


def lonlat(east_m: float, north_m: float) -> tuple[float, float]:
    """web_synthetic's position (east, north metres from its origin) as (lon, lat)."""
    return (
        ORIGIN_LON + east_m / (M_PER_DEG_LAT * math.cos(math.radians(ORIGIN_LAT))),
        ORIGIN_LAT + north_m / M_PER_DEG_LAT,
    )


@pytest.fixture(scope="module")
def faces_job(live_server: LiveServer) -> tuple[str, dict[str, Any]]:
    """The synthetic faces tube as a succeeded job in the service's store."""
    from app.store import JobStore

    tube = faces_tube()
    store = JobStore(live_server.store_url)
    job_id = str(uuid.uuid4())  # job ids are UUIDs: anything else is a 404
    store.create_job(job_id, "tube", {"name": "ce5"})
    store.claim(job_id, "web-tests", stale_after_s=3600, max_attempts=3)
    assert store.succeed(job_id, tube)
    store.dispose()
    return job_id, tube


def open_faces(pg: Any, server: LiveServer, job_id: str) -> None:
    pg.goto(f"{server.url}/#job={job_id}")
    pg.wait_for_selector("body[data-ready='1']")
    pg.wait_for_selector("path.tube-slider-ring")


def of_kind(tube: dict[str, Any], kind: str) -> list[dict[str, Any]]:
    return [f for f in tube["features"] if f["properties"].get("kind") == kind]


# The element the browser hits at a lat/lon once the map is centred there (the SVG's own fill rule:
# a point in a hole hits what is under the ring, not the ring).
HIT_JS = """async ([lat, lon, zoom]) => {
  const m = TubesApp.state.map, frame = () => new Promise(r => requestAnimationFrame(r));
  m.stop();
  m.setView([lat, lon], zoom, { animate: false });
  // Until the container stays put over three frames (a phone's panel sheet may still be folding,
  // which moves the map under Leaflet) and the renderer has drawn the new view.
  let last = "", same = 0;
  for (let i = 0; i < 60 && same < 3; i++) {
    await frame();
    const q = m.getContainer().getBoundingClientRect();
    const key = [q.left, q.top, q.width, q.height, m.getCenter().lat, m.getZoom()].join();
    same = key === last ? same + 1 : 0; last = key;
  }
  m.invalidateSize({ pan: false });
  m.setView([lat, lon], zoom, { animate: false });
  await frame(); await frame();
  const p = m.latLngToContainerPoint([lat, lon]), r = m.getContainer().getBoundingClientRect();
  const hit = document.elementFromPoint(r.left + p.x, r.top + p.y);
  const layer = TubesApp.state.result.entries.find(e => e.layer._path === hit);
  return { cls: hit ? String(hit.getAttribute('class') || hit.tagName) : null,
           alt: layer ? layer.alt : null, group: layer ? layer.group : null };
}"""


def test_faces_rings_draw_their_holes_and_parts_and_levels_are_not_layers(
    any_page: tuple[Any, PageRecord], live_server: LiveServer, faces_job: tuple[str, dict[str, Any]]
) -> None:
    pg, record = any_page
    job_id, tube = faces_job
    open_faces(pg, live_server, job_id)
    rings = of_kind(tube, "ring")
    # One path per ring; the 17 ring_level features are slider data: no layer, no toggle, no legend row.
    assert pg.locator("path.tube-ring").count() == len(rings) == 3
    assert pg.locator("#altitude-toggles input").count() == 3
    paths = pg.locator(".leaflet-overlay-pane path:not(.graticule-line)").count()
    known = sum(
        pg.locator(f"path.{c}").count() for c in ("tube-ring", "tube-slider-ring", "tube-nominal", "tube-landing")
    )
    assert paths == known == 6, "a ring_level feature was drawn"
    groups = pg.evaluate("TubesApp.state.result.entries.map(e => e.group)")
    assert groups.count("ring") == 3 and "ring_level" not in groups and "other" not in groups
    assert pg.locator("#legend [data-kind='ring']").count() == 3

    # Leaflet's nesting: the annulus is one polygon of two rings, the 1 km ring two polygons of one.
    shapes = pg.evaluate(
        """() => TubesApp.state.result.entries.filter(e => e.group === 'ring').map(e => {
             const ll = e.layer.getLatLngs(), multi = Array.isArray(ll[0][0]);
             return [e.alt, multi ? ll.map(p => p.length) : [ll.length]]; })"""
    )
    assert sorted(map(tuple, [(a, tuple(s)) for a, s in shapes])) == [(1000, (1, 1)), (5000, (2,)), (9000, (1,))]

    # The hole is a hole: a point in it hits nothing of the ring; a point in the annulus hits the ring.
    assert rings[1]["properties"]["n_holes"] == 1
    for toggle in ("#toggle-slider", "#toggle-nominal", "#toggle-landing"):
        pg.evaluate(f"document.querySelector('{toggle}').click()")
    in_hole = lonlat(10_000.0, 900.0)  # the annulus at 5 km: centre 10 km east, hole 1,875 m, exterior 4,375 m
    in_ring = lonlat(10_000.0, 3_000.0)
    hole_hit = pg.evaluate(HIT_JS, [in_hole[1], in_hole[0], 12])
    ring_hit = pg.evaluate(HIT_JS, [in_ring[1], in_ring[0], 12])
    assert ring_hit["group"] == "ring" and ring_hit["alt"] == 5000, ring_hit
    assert hole_hit["group"] != "ring", f"the hole is filled: {hole_hit}"
    screenshot(pg, f"faces-hole-{pg.viewport_size['width']}.png")

    # Click-to-copy says a point in the hole is outside every ring, one in the annulus inside 5 km's.
    def popup_at(lat: float, lon: float) -> str:
        pg.evaluate(
            # The closed popup fades out for 200 ms: removed here at once, so the one waited for is new.
            """([lat, lon]) => { const m = TubesApp.state.map; m.closePopup();
                 document.querySelectorAll('.tubes-copy').forEach(e => e.remove());
                 m.fire('click', { latlng: L.latLng(lat, lon) }); }""",
            [lat, lon],
        )
        pg.wait_for_selector(".copy-popup")
        return str(pg.inner_text(".copy-popup"))

    assert "outside every ring" in popup_at(in_hole[1], in_hole[0])
    assert "inside the rings at 5,000 m" in popup_at(in_ring[1], in_ring[0])
    in_second_part = lonlat(20_000.0, -5_250.0)  # the 1 km ring's southern part
    assert "inside the rings at 1,000 m" in popup_at(in_second_part[1], in_second_part[0])

    # What the page says of each ring is the engine's area (parts less holes), parts and holes.
    toggles = pg.inner_text("#altitude-toggles")
    for f in rings:
        p = f["properties"]
        assert fmt_area(p["ring_area_m2"]) in toggles
    assert fmt_shape(2, 0) in toggles and fmt_shape(1, 1) in toggles
    tooltip = pg.evaluate(
        """() => TubesApp.state.result.entries.filter(e => e.group === 'ring' && e.alt === 5000)[0]
                   .layer.getTooltip().getContent()"""
    )
    assert fmt_area(rings[1]["properties"]["ring_area_m2"]) in tooltip and "1 part, 1 hole" in tooltip
    summary = pg.inner_text("#result-summary")
    assert f"Ground ring (landing footprint) {fmt_area(rings[2]['properties']['ring_area_m2'])}" in summary
    assert record.errors == []


def test_slider_shows_the_engines_level_and_its_shape(
    any_page: tuple[Any, PageRecord], live_server: LiveServer, faces_job: tuple[str, dict[str, Any]]
) -> None:
    pg, record = any_page
    job_id, tube = faces_job
    open_faces(pg, live_server, job_id)
    levels = sorted(of_kind(tube, "ring_level"), key=lambda f: f["properties"]["altitude_m"])
    slider = pg.evaluate(
        "() => { const s = document.getElementById('altitude-slider'); return [s.min, s.max, s.step, s.disabled]; }"
    )
    assert slider == ["1000", "9000", "500", False], "the slider's positions are the 17 levels"
    seen = set()
    for f in levels:
        p = f["properties"]
        got = pg.evaluate(
            """(alt) => { const s = document.getElementById('altitude-slider'); s.value = String(alt);
                 s.dispatchEvent(new Event('input'));
                 const ll = TubesApp.state.result.slider.getLatLngs();
                 return [document.getElementById('slider-info').textContent,
                         document.getElementById('altitude-value').textContent, ll.map(poly => poly.length)]; }""",
            p["altitude_m"],
        )
        info, value, drawn = got
        alt = f"{p['altitude_m']:,.0f} m"
        assert value == alt
        assert f"Ring area {fmt_area(p['area_m2'])}" in info, info
        assert fmt_shape(p["n_parts"], p["n_holes"]) in info, info
        assert f"traced at {alt}" in info and "500 m apart" in info, info
        assert ("a job altitude" in info) == p["computed"], info
        # The slider's own outline is the level's shape: one polygon per part, each with its holes.
        geom = f["geometry"]
        polys = geom["coordinates"] if geom["type"] == "MultiPolygon" else [geom["coordinates"]]
        assert drawn == [len(poly) for poly in polys], (alt, drawn)
        seen.add((p["n_parts"], p["n_holes"]))
    assert seen == {(1, 0), (1, 1), (2, 1), (2, 0)}, "the levels' topology changes across the slider"
    # Nominal crossing times come from the rings (the levels carry none), linear in altitude.
    pg.evaluate(
        "() => { const s = document.getElementById('altitude-slider'); s.value = '7000';"
        " s.dispatchEvent(new Event('input')); }"
    )
    t9, t5 = (of_kind(tube, "ring")[k]["properties"]["time_nominal_s"] for k in (0, 1))
    t7 = round(t9 + 0.5 * (t5 - t9))
    assert f"Nominal crossing T+{t7 // 60}:{t7 % 60:02d}." in pg.inner_text("#slider-info")
    assert record.errors == []


# A slider step on the level path: the input handler (pick the level, setLatLngs of its prebuilt
# LatLngs on the one layer) plus the style and layout it forces. Each step goes to another level
# (7 and 17 are coprime), so every step redraws.
LEVEL_STEPS_JS = """async (n) => {
  const s = document.getElementById('altitude-slider'), lo = Number(s.min), step = Number(s.step);
  const k = Math.round((Number(s.max) - lo) / step) + 1, path = document.querySelector('path.tube-slider-ring');
  const drawn = () => document.querySelectorAll('.leaflet-overlay-pane path:not(.graticule-line)').length;
  const layers = drawn(), times = [];
  for (let i = 0; i < n; i++) {
    const t0 = performance.now();
    s.value = String(lo + step * ((i * 7) % k));
    s.dispatchEvent(new Event('input'));
    path.getBoundingClientRect();
    times.push(performance.now() - t0);
    if (i % 20 === 0) await new Promise(r => requestAnimationFrame(r));
  }
  return { times: times, layersBefore: layers, layersAfter: drawn(),
           samePath: path === document.querySelector('path.tube-slider-ring') };
}"""


def test_level_slider_step_stays_cheap(
    any_page: tuple[Any, PageRecord], live_server: LiveServer, faces_job: tuple[str, dict[str, Any]]
) -> None:
    pg, record = any_page
    job_id, _ = faces_job
    open_faces(pg, live_server, job_id)
    out = pg.evaluate(LEVEL_STEPS_JS, 170)
    times = sorted(out["times"])
    assert out["samePath"] and out["layersAfter"] == out["layersBefore"], "a step must reuse the one layer"
    median, p95 = statistics.median(times), times[int(0.95 * len(times))]
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    (ARTIFACTS / f"numbers-faces-slider-{pg.viewport_size['width']}.json").write_text(
        json.dumps({"steps": len(times), "median_ms": median, "p95_ms": p95, "max_ms": times[-1]}, indent=1)
    )
    # The target (16 ms) is bench/web_map.py's; this only says a step is not redrawing everything.
    assert median < 50.0, times
    assert record.errors == []


# Every level at each of several views (the first; zoomed in, at once and after the levels'
# projection; panned; zoomed out; far away, the ring out of view; back; during an animated zoom and
# after it; after the slider's toggle took it off the map and back): the slider's path against a
# reference layer given the same LatLngs by Leaflet's own setLatLngs (what a step did before the
# levels' paths were kept), and the slider's LatLngs for the level.
LEVEL_VIEWS_JS = """async () => {
  const m = TubesApp.state.map, layer = TubesApp.state.result.slider, s = document.getElementById('altitude-slider');
  const frame = () => new Promise(r => requestAnimationFrame(r));
  const idle = async () => {
    for (let i = 0; i < 5; i++) await new Promise(r => requestIdleCallback(r, { timeout: 500 }));
  };
  const options = Object.assign({}, layer.options, { className: 'slider-reference' });
  const ref = L.polygon([[[[0, 0], [0, 1], [1, 1]]]], options).addTo(m);
""" + SETTLE_MAP_JS + """
  const lo = Number(s.min), step = Number(s.step), k = Math.round((Number(s.max) - lo) / step) + 1;
  const home = m.getCenter(), out = { views: [], latlngs: {} };
  function walk(label) {
    const view = { label: label, zoom: m.getZoom(), mismatches: [], empty: 0 };
    for (let i = 0; i < k; i++) {
      const alt = lo + step * ((i * 7) % k);
      s.value = String(alt);
      s.dispatchEvent(new Event('input'));
      ref.setLatLngs(layer.getLatLngs());
      const d = layer._path.getAttribute('d');
      if (d !== ref._path.getAttribute('d')) view.mismatches.push(alt);
      if (d === 'M0 0') view.empty++;
      out.latlngs[alt] = layer.getLatLngs().map(poly => poly.map(ring => ring.map(q => [q.lng, q.lat])));
    }
    out.views.push(view);
  }
  walk('first');
  await idle(); walk('first, projected');
  m.setView(m.getCenter(), m.getZoom() + 2, { animate: false }); await frame(); walk('zoomed in');
  await idle(); walk('zoomed in, projected');
  m.panBy([160, -120], { animate: false }); await frame(); walk('panned');
  m.setView(m.getCenter(), m.getZoom() - 3, { animate: false }); await idle(); walk('zoomed out');
  m.setView([home.lat + 20, home.lng + 40], m.getZoom(), { animate: false }); await frame(); walk('far away');
  m.setView(home, m.getZoom(), { animate: false }); await frame(); walk('back');
  // A step during an animated zoom (drawn at the zoom it started from), then after it.
  const zoomed = new Promise(r => m.once('zoomend', r));
  m.setView(m.getCenter(), m.getZoom() + 1); walk('zooming');
  await zoomed; await frame(); walk('zoomed, animated');
  // Off the map (its toggle) while the view changes and the slider moves, then on again.
  const toggle = document.getElementById('toggle-slider');
  toggle.click();
  m.setView(m.getCenter(), m.getZoom() - 1, { animate: false });
  s.value = String(lo + step * 3);
  s.dispatchEvent(new Event('input'));
  toggle.click();
  await frame(); walk('toggled');
  ref.remove();
  return out;
}"""


def test_level_slider_draws_what_setlatlngs_draws_at_every_view(
    any_page: tuple[Any, PageRecord], live_server: LiveServer, faces_job: tuple[str, dict[str, Any]]
) -> None:
    """The level's outline is projected once per view and kept: after zooms and pans, and for a
    ring out of view, the path is the one Leaflet's setLatLngs draws, and the LatLngs are the level's."""
    pg, record = any_page
    job_id, tube = faces_job
    open_faces(pg, live_server, job_id)
    out = pg.evaluate(LEVEL_VIEWS_JS)
    assert [v["label"] for v in out["views"]][-4:] == ["back", "zooming", "zoomed, animated", "toggled"]
    assert len({v["zoom"] for v in out["views"]}) == 3, [(v["label"], v["zoom"]) for v in out["views"]]
    for view in out["views"]:
        assert view["mismatches"] == [], view
    # Drawn where it is in view (zoomed in on a phone some levels are not), nothing when none is.
    assert {v["label"]: v["empty"] for v in out["views"]}.get("first") == 0
    assert {v["label"]: v["empty"] for v in out["views"]}.get("far away") == 17
    for f in of_kind(tube, "ring_level"):
        geom = f["geometry"]
        polys = geom["coordinates"] if geom["type"] == "MultiPolygon" else [geom["coordinates"]]
        want = [[[list(q) for q in ring[:-1]] for ring in poly] for poly in polys]  # open, as Leaflet keeps them
        got = out["latlngs"][str(int(f["properties"]["altitude_m"]))]
        assert got == want, f["properties"]["altitude_m"]
    assert record.errors == []


def test_slider_on_uneven_levels_shows_the_nearest_and_says_so(
    page: tuple[Any, PageRecord], live_server: LiveServer
) -> None:
    """Levels not evenly spaced (a level missing, as when the region is empty there, or job altitudes
    off the engine's linspace): 200 positions, each showing the level nearest it, the text saying so."""
    from app.store import JobStore

    tube = faces_tube()
    tube["features"] = [
        f
        for f in tube["features"]
        if not (f["properties"]["kind"] == "ring_level" and f["properties"]["altitude_m"] == 6500.0)
    ]
    store = JobStore(live_server.store_url)
    job_id = str(uuid.uuid4())
    store.create_job(job_id, "tube", {"name": "ce5"})
    store.claim(job_id, "web-tests", stale_after_s=3600, max_attempts=3)
    assert store.succeed(job_id, tube)
    store.dispose()
    pg, record = page
    open_faces(pg, live_server, job_id)
    assert pg.evaluate("document.getElementById('altitude-slider').step") == "40"
    info, value = pg.evaluate(
        """() => { const s = document.getElementById('altitude-slider'); s.value = '6600';
             s.dispatchEvent(new Event('input'));
             return [document.getElementById('slider-info').textContent,
                     document.getElementById('altitude-value').textContent]; }"""
    )
    level = next(
        f["properties"]
        for f in tube["features"]
        if f["properties"]["kind"] == "ring_level" and f["properties"]["altitude_m"] == 7000.0
    )
    assert value == "7,000 m"
    assert "the level nearest 6,600 m, traced at 7,000 m" in info, info
    assert "16 levels 500–1,000 m apart" in info and f"Ring area {fmt_area(level['area_m2'])}" in info, info
    assert record.errors == []
