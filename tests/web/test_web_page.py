"""The map page in a real browser against the real server: draw, explore, submit, and say what's wrong."""

from __future__ import annotations

import json
import re
import uuid
from pathlib import Path
from typing import Any

import httpx
import pytest
from web_support import API_KEY, SETTLE_MAP_JS, LiveServer, PageRecord, SeededJobs, screenshot

pytestmark = pytest.mark.timeout(120)


def rings_of(result: dict[str, Any]) -> list[dict[str, Any]]:
    return [f for f in result["features"] if (f.get("properties") or {}).get("kind") == "ring"]


def open_job(pg: Any, server: LiveServer, job_id: str) -> None:
    pg.goto(f"{server.url}/#job={job_id}")
    pg.wait_for_selector("body[data-ready='1']")


def in_viewport(pg: Any, selector: str) -> bool:
    """Is the element's box at least partly inside the window (not scrolled away)?"""
    return bool(
        pg.eval_on_selector(
            selector,
            "e => { const r = e.getBoundingClientRect(); return r.bottom > 0 && r.top < window.innerHeight; }",
        )
    )


def wait_for_message(pg: Any, pattern: str) -> str:
    """Wait until the message box says something matching `pattern`; return its text."""
    pg.wait_for_function("p => new RegExp(p).test(document.getElementById('message').textContent)", arg=pattern)
    return str(pg.inner_text("#message"))


def test_page_draws_a_ring_per_altitude_with_no_foreign_request(
    page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, record = page
    open_job(pg, live_server, seeded.finished)
    rings = rings_of(seeded.result)
    pg.wait_for_function(f"document.querySelectorAll('path.tube-ring').length === {len(rings)}")
    # Let idle polls and any lazy loads happen before judging the traffic.
    pg.wait_for_timeout(500)
    path = screenshot(pg, "tube-page.png")

    assert record.foreign() == [], f"requests off 127.0.0.1: {record.foreign()}"
    assert record.failed == []
    assert record.errors == []
    assert record.blocked == []
    assert path.stat().st_size > 10_000
    # Offline furniture: metric and nautical scale bars, a coordinate grid with labels, a legend row
    # per ring and one per other kind of line or mark on the map.
    assert pg.locator(".leaflet-control-scale-line").count() == 2
    assert pg.locator("path.graticule-line").count() >= 4
    assert pg.locator(".graticule-label").count() >= 2
    assert pg.locator(".tubes-legend .legend-ring").count() == len(rings)
    kinds = pg.eval_on_selector_all(".tubes-legend .legend-line", "ds => ds.map(d => d.dataset.kind)")
    # A tube's result has probability regions from its Monte Carlo cloud (issue 14): one legend row.
    assert set(kinds) == {"slider", "track", "landing", "cloud", "probability"}
    assert pg.locator("path.tube-nominal").count() == 1
    assert pg.locator("path.tube-landing").count() == 1
    # Each ring is drawn in its own altitude colour.
    strokes = set(pg.eval_on_selector_all("path.tube-ring", "ps => ps.map(p => p.getAttribute('stroke'))"))
    assert len(strokes) == len(rings)


def test_ring_tooltip_gives_altitude_area_and_monte_carlo_share(
    page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, _ = page
    open_job(pg, live_server, seeded.finished)
    top = max(rings_of(seeded.result), key=lambda f: f["properties"]["altitude_m"])
    pg.wait_for_selector("path.tube-ring")
    # Leave only the top ring on the map (through the page's own toggles), then hover its middle.
    for toggle in ("#toggle-slider", "#toggle-nominal", "#toggle-landing"):
        pg.uncheck(toggle)
    toggles = pg.locator("#altitude-toggles input[type=checkbox]")
    for i in range(toggles.count()):
        if float(toggles.nth(i).get_attribute("data-altitude") or "nan") != top["properties"]["altitude_m"]:
            toggles.nth(i).uncheck()
    assert pg.locator("path.tube-ring").count() == 1
    box = pg.locator("path.tube-ring").bounding_box()
    assert box is not None
    pg.mouse.move(box["x"] + box["width"] / 2 - 2, box["y"] + box["height"] / 2)
    pg.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    text = pg.wait_for_selector(".leaflet-tooltip").inner_text()
    assert f"{round(top['properties']['altitude_m']):,} m" in text
    assert re.search(r"area [\d.]+ km²", text)
    assert f"Monte Carlo inside {100 * top['properties']['mc_inside_share']:.1f} %" in text


def test_altitude_toggle_hides_and_shows_its_ring(
    page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, _ = page
    open_job(pg, live_server, seeded.finished)
    n = len(rings_of(seeded.result))
    pg.wait_for_function(f"document.querySelectorAll('path.tube-ring').length === {n}")
    toggles = pg.locator("#altitude-toggles input[type=checkbox]")
    assert toggles.count() == n
    toggles.nth(1).uncheck()
    assert pg.locator("path.tube-ring").count() == n - 1
    pg.uncheck("#toggle-montecarlo")
    pg.uncheck("#toggle-nominal")
    assert pg.locator("path.tube-nominal").count() == 0
    toggles.nth(1).check()
    pg.check("#toggle-nominal")
    assert pg.locator("path.tube-ring").count() == n
    assert pg.locator("path.tube-nominal").count() == 1


def test_slider_moves_the_interpolated_ring(
    page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, _ = page
    open_job(pg, live_server, seeded.finished)
    rings = sorted(rings_of(seeded.result), key=lambda f: f["properties"]["altitude_m"])
    slider_ring = pg.wait_for_selector("path.tube-slider-ring")
    slider = pg.locator("#altitude-slider")
    assert not slider.is_disabled()
    middle = slider_ring.get_attribute("d")

    slider.focus()
    pg.keyboard.press("Home")
    low = slider_ring.get_attribute("d")
    assert pg.input_value("#altitude-slider") == str(int(rings[0]["properties"]["altitude_m"]))
    assert "computed ring" in pg.inner_text("#slider-info")
    pg.keyboard.press("End")
    high = slider_ring.get_attribute("d")
    pg.keyboard.press("ArrowLeft")
    near_top = slider_ring.get_attribute("d")
    assert len({middle, low, high, near_top}) == 4, "every slider position must redraw the ring"
    assert "interpolated between" in pg.inner_text("#slider-info")
    assert re.search(r"[\d,]+ m", pg.inner_text("#altitude-value"))

    # The interpolation itself: vertex-wise linear blend of the two neighbouring rings.
    lo, hi = rings[0], rings[1]
    a0, a1 = lo["properties"]["altitude_m"], hi["properties"]["altitude_m"]
    alt = a0 + 0.25 * (a1 - a0)
    got = pg.evaluate(
        """([rings, alt]) => TubesApp.interpolateRing(rings.map(r => ({alt: r[0], coords: r[1]})), alt).coords""",
        [[[r["properties"]["altitude_m"], r["geometry"]["coordinates"][0][:-1]] for r in rings], alt],
    )
    v0, v1 = lo["geometry"]["coordinates"][0], hi["geometry"]["coordinates"][0]
    assert len(got) == len(v0) - 1
    for j in (0, len(got) // 3, len(got) - 1):
        for k in (0, 1):
            assert got[j][k] == pytest.approx(0.75 * v0[j][k] + 0.25 * v1[j][k], abs=1e-9)


def test_downloads_give_the_result_as_geojson_and_kml(
    page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, _ = page
    open_job(pg, live_server, seeded.finished)
    pg.wait_for_selector("path.tube-ring")
    with pg.expect_download() as info:
        pg.click("#download-geojson")
    saved = json.loads(Path(info.value.path()).read_text())
    assert saved["type"] == "FeatureCollection"
    assert len(rings_of(saved)) == len(rings_of(seeded.result))
    assert info.value.suggested_filename.endswith(".geojson")
    with pg.expect_download() as info:
        pg.click("#download-kml")
    assert "<kml" in Path(info.value.path()).read_text()
    with pg.expect_download() as info:
        pg.click("#download-czml")
    czml = json.loads(Path(info.value.path()).read_text())
    assert czml[0]["id"] == "document"
    ring_packets = {p["id"].rsplit("-", 1)[0] if p["id"].count("-") > 1 else p["id"] for p in czml
                    if "polygon" in p and p["id"].startswith("ring-")}  # fmt: skip
    assert len(ring_packets) == len(rings_of(seeded.result))
    with pg.expect_download() as info:
        pg.click("#open-maphtml")
    assert "<html" in Path(info.value.path()).read_text().lower()


def test_submitting_the_form_creates_a_tube_job(
    page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, _ = page
    pg.goto(live_server.url + "/")
    pg.wait_for_selector("body[data-ready='1']")
    assert pg.input_value("#wind-speed") != "", "the CE-5 case fills the form on load"
    pg.fill("#job-altitudes", "8000, 5000, 2500")
    pg.fill("#job-budget", "5000")
    pg.fill("#job-n", "100")
    pg.fill("#job-generations", "2")
    first_half_width = pg.locator("#uncertainty-table input[type=number]").first
    first_half_width.fill("7.5")
    pg.fill("#api-key", API_KEY)
    # A value the server refuses: its 422 names the field, and the page passes that on.
    pg.fill("#job-population", "5")
    pg.click("#submit-job")
    pg.wait_for_selector("#submit-problems li[data-path='spec.job.population']")
    assert "not accepted (HTTP 422)" in pg.inner_text("#submit-problems")
    assert "invalid" in (pg.get_attribute("#job-population", "class") or "")
    pg.fill("#job-population", "10")
    with pg.expect_response(lambda r: r.url.endswith("/api/v1/jobs") and r.request.method == "POST") as info:
        pg.click("#submit-job")
    response = info.value
    assert response.status == 202, response.text()
    body = response.request.post_data_json
    assert body["kind"] == "tube"
    assert body["spec"]["job"]["altitudes_m"] == [8000, 5000, 2500]
    assert body["spec"]["job"]["budget"] == 5000
    assert body["spec"]["job"]["n"] == 100
    assert body["spec"]["uncertainty"][0]["half_width"] == 7.5
    job_id = str(response.json()["id"])
    assert job_id[:8] in pg.inner_text("#submit-status")
    assert pg.is_hidden("#submit-problems")
    assert pg.get_attribute("#job-population", "class") in (None, ""), "a fixed field is no longer marked"
    pg.wait_for_selector(f"#job-list li[data-job-id='{job_id}']")

    # The server holds it, as a tube job with the edited spec.
    job = httpx.get(f"{live_server.url}/api/v1/jobs/{job_id}").json()
    assert job["kind"] == "tube"
    assert job["status"] in ("queued", "running", "succeeded", "failed")
    httpx.delete(f"{live_server.url}/api/v1/jobs/{job_id}", headers={"Authorization": f"Bearer {API_KEY}"})


def test_wrong_api_key_is_said_plainly(
    page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, _ = page
    pg.goto(live_server.url + "/")
    pg.wait_for_selector("body[data-ready='1']")
    pg.fill("#api-key", "not-the-key")
    pg.click("#submit-job")
    pg.wait_for_selector("#submit-problems:has-text('API key was rejected')")
    text = pg.inner_text("#submit-problems")
    assert "HTTP 401" in text or "HTTP 403" in text
    assert pg.is_visible("#submit-problems")
    assert in_viewport(pg, "#submit-problems"), "the refusal is where the user looks: at the button"
    assert "invalid" in (pg.get_attribute("#api-key", "class") or "")
    # No key at all is caught before anything is sent.
    pg.fill("#api-key", "")
    pg.click("#submit-job")
    pg.wait_for_selector("#submit-problems:has-text('Enter the API key')")


def test_missing_failed_and_running_jobs_are_said_plainly(
    page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, record = page
    pg.goto(live_server.url + "/")
    pg.wait_for_selector("body[data-ready='1']")

    pg.fill("#open-id", "no-such-job")
    pg.click("#open-button")
    wait_for_message(pg, "There is no job with id no-such-job")

    pg.fill("#open-id", seeded.failed)
    pg.click("#open-button")
    assert seeded.failed_error in wait_for_message(pg, "failed")

    pg.fill("#open-id", seeded.running)
    pg.click("#open-button")
    text = wait_for_message(pg, "still running")
    assert "42 %" in text

    # ... and the page keeps working: the finished job still opens.
    pg.fill("#open-id", seeded.finished)
    pg.click("#open-button")
    wait_for_message(pg, "Showing job")
    assert pg.locator("path.tube-ring").count() == len(rings_of(seeded.result))
    assert record.errors == []


def test_job_list_progress_bar_follows_the_running_job(
    page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    from app.store import JobStore

    pg, _ = page
    store = JobStore(live_server.store_url)
    job_id = str(uuid.uuid4())  # job ids are UUIDs: anything else is a 404 on every job route
    store.create_job(job_id, "tube", {"name": "ce5"})
    store.claim(job_id, "web-tests", stale_after_s=3600, max_attempts=3)
    store.report_progress(job_id, 0.25, "generation 25")
    try:
        pg.goto(f"{live_server.url}/#job={job_id}")  # waiting on a running job: polls quickly
        item = f"#job-list li[data-job-id='{job_id}']"
        pg.wait_for_selector(item)
        pg.wait_for_selector(f"{item}[data-progress='0.250']")
        store.report_progress(job_id, 0.8, "generation 80")
        pg.wait_for_selector(f"{item}[data-progress='0.800']", timeout=8000)
        assert "generation 80" in pg.inner_text(f"{item} .job-stage")
        pg.wait_for_timeout(400)  # the bar's width eases in
        bar = pg.locator(f"{item} .bar").bounding_box()
        fill = pg.locator(f"{item} .bar > div").bounding_box()
        assert bar is not None and fill is not None
        assert fill["width"] / bar["width"] == pytest.approx(0.8, abs=0.02)
        store.succeed(job_id, seeded.result)
        # It was waited for, so it opens by itself once finished.
        pg.wait_for_function(f"document.querySelectorAll('path.tube-ring').length === {len(rings_of(seeded.result))}")
        assert pg.inner_text(f"{item} .status") == "succeeded"
    finally:
        store.dispose()


def test_results_without_rings_still_show_what_they_have(
    page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, record = page
    open_job(pg, live_server, seeded.simulate)
    wait_for_message(pg, "Showing job")
    assert pg.locator("path.tube-nominal").count() == 1
    assert pg.locator("path.tube-landing").count() == 1
    assert pg.locator("path.tube-ring").count() == 0
    assert pg.is_disabled("#altitude-slider")
    assert "two altitudes" in pg.inner_text("#slider-info")

    pg.fill("#open-id", seeded.hulls_only)
    pg.click("#open-button")
    wait_for_message(pg, f"Showing job {seeded.hulls_only}")
    n_hulls = len(rings_of(seeded.result))
    assert pg.locator("path.tube-hull").count() == n_hulls
    assert pg.locator("path.tube-nominal").count() == 0, "the previous job's layers are gone"
    assert pg.is_disabled("#altitude-slider")
    pg.wait_for_selector("body[data-cloud='1']")
    assert pg.locator(".leaflet-cloud-pane canvas").count() == 1, "the cloud is drawn"

    pg.fill("#open-id", seeded.not_geojson)
    pg.click("#open-button")
    wait_for_message(pg, "has no map result")
    assert record.errors == []


# A 1x1 transparent PNG, served for every tile request below.
TILE_PNG = bytes.fromhex(
    "89504e470d0a1a0a0000000d49484452000000010000000108060000001f15c4890000000d49444154789c6360000002"
    "000154a24f5d0000000049454e44ae426082"
)


def test_basemap_comes_from_the_configured_tile_url_only(
    page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, record = page
    tile_url = f"{live_server.url}/test-tiles/{{z}}/{{x}}/{{y}}.png"
    # The server under test has no basemap; answer the page's config as a server with one would.
    pg.route(
        "**/api/v1/config",
        lambda route: route.fulfill(json={"tile_url": tile_url, "tile_attribution": "test tiles"}),
    )
    pg.route("**/test-tiles/**", lambda route: route.fulfill(body=TILE_PNG, content_type="image/png"))
    open_job(pg, live_server, seeded.finished)
    pg.wait_for_selector("img.leaflet-tile-loaded")
    tiles = [u for u in record.requests if "/test-tiles/" in u]
    assert tiles and all(re.search(r"/test-tiles/\d+/\d+/\d+\.png$", u) for u in tiles)
    assert record.foreign() == []
    assert "test tiles" in pg.inner_text(".leaflet-control-attribution")


# The blended ring at many slider positions and several views (the first; zoomed in; panned; zoomed
# out; far away, the ring out of view; back; during an animated zoom and after it): the slider's
# path, pixel bounds and LatLng bounds against a reference layer given the same LatLngs by
# Leaflet's own setLatLngs (what a step did before the blend was projected into Points of its own).
BLEND_VIEWS_JS = """async () => {
  const m = TubesApp.state.map, layer = TubesApp.state.result.slider, s = document.getElementById('altitude-slider');
  const frame = () => new Promise(r => requestAnimationFrame(r));
  const options = Object.assign({}, layer.options, { className: 'slider-reference' });
  const ref = L.polygon([[0, 0], [0, 1], [1, 1]], options).addTo(m);
""" + SETTLE_MAP_JS + """
  const lo = Number(s.min), hi = Number(s.max), home = m.getCenter(), views = [];
  const box = b => b ? [b.min.x, b.min.y, b.max.x, b.max.y].join() : null;
  function walk(label) {
    const view = { label: label, zoom: m.getZoom(), mismatches: [], empty: 0, steps: 0 };
    for (let i = 0; i < 60; i++) {
      s.value = String(lo + (hi - lo) * ((i * 37) % 60) / 60);
      s.dispatchEvent(new Event('input'));
      ref.setLatLngs(layer.getLatLngs()[0].map(l => L.latLng(l.lat, l.lng)));
      const d = layer._path.getAttribute('d');
      const same = d === ref._path.getAttribute('d') && box(layer._pxBounds) === box(ref._pxBounds) &&
        layer.getBounds().toBBoxString() === ref.getBounds().toBBoxString();
      if (!same) view.mismatches.push(s.value);
      if (d === 'M0 0') view.empty++;
      view.steps++;
    }
    views.push(view);
  }
  walk('first');
  m.setView(m.getCenter(), m.getZoom() + 2, { animate: false }); await frame(); walk('zoomed in');
  m.panBy([160, -120], { animate: false }); await frame(); walk('panned');
  m.setView(m.getCenter(), m.getZoom() - 3, { animate: false }); await frame(); walk('zoomed out');
  m.setView([home.lat + 20, home.lng + 40], m.getZoom(), { animate: false }); await frame(); walk('far away');
  m.setView(home, m.getZoom(), { animate: false }); await frame(); walk('back');
  // A step during an animated zoom (drawn at the zoom it started from), then after it.
  const zoomed = new Promise(r => m.once('zoomend', r));
  m.setView(m.getCenter(), m.getZoom() + 1); walk('zooming');
  await zoomed; await frame(); walk('zoomed, animated');
  ref.remove();
  return views;
}"""


def test_slider_blend_draws_what_setlatlngs_draws_at_every_view(
    page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, record = page
    open_job(pg, live_server, seeded.finished)
    pg.wait_for_selector("path.tube-slider-ring")
    views = pg.evaluate(BLEND_VIEWS_JS)
    labels = ["first", "zoomed in", "panned", "zoomed out", "far away", "back", "zooming", "zoomed, animated"]
    assert [v["label"] for v in views] == labels
    assert len({v["zoom"] for v in views}) == 3, views
    for view in views:
        assert view["mismatches"] == [], view
    # Drawn where it is in view (zoomed in, some of the rings are not), nothing when none is.
    assert views[0]["empty"] == 0 and views[4]["empty"] == views[4]["steps"], views
    assert record.errors == []


def test_slider_uses_the_results_fine_ring_grid_when_it_has_one(
    page: tuple[Any, PageRecord], live_server: LiveServer
) -> None:
    """A fine altitude grid (kind "ring_grid", the tube method's) drives the slider and is not drawn."""
    from web_synthetic import synthetic_tube

    from app.store import JobStore

    tube = synthetic_tube(altitudes_m=(8000.0, 4000.0, 1000.0))
    ring_4000 = next(f for f in tube["features"] if f["properties"].get("altitude_m") == 4000.0)
    # A grid ring at 4,500 m that no blend of the drawn rings gives: the 4,000 m ring moved east.
    shifted = [[p[0] + 0.01, p[1]] for p in ring_4000["geometry"]["coordinates"][0]]
    tube["features"].append(
        {
            "type": "Feature",
            "geometry": {"type": "Polygon", "coordinates": [shifted]},
            "properties": {"kind": "ring_grid", "altitude_m": 4500.0},
        }
    )
    store = JobStore(live_server.store_url)
    job_id = str(uuid.uuid4())  # job ids are UUIDs: anything else is a 404
    if store.get_job(job_id) is None:
        store.create_job(job_id, "tube", {"name": "ce5"})
        store.claim(job_id, "web-tests", stale_after_s=3600, max_attempts=3)
        store.succeed(job_id, tube)
    store.dispose()
    pg, record = page
    open_job(pg, live_server, job_id)
    pg.wait_for_selector("path.tube-slider-ring")
    assert pg.locator("path.tube-ring").count() == 3, "the grid ring is not drawn"
    assert pg.locator("#altitude-toggles input").count() == 3
    got = pg.evaluate(
        """() => { const s = document.getElementById('altitude-slider'); s.value = '4500';
                   s.dispatchEvent(new Event('input'));
                   return [Number(s.value), TubesApp.state.result.slider.getLatLngs()[0].map(l => [l.lng, l.lat])]; }"""
    )
    assert got[0] == 4500
    assert "fine altitude grid" in pg.inner_text("#slider-info")
    assert len(got[1]) == len(shifted) - 1
    for (lon, lat), want in zip(got[1], shifted, strict=False):
        assert lon == pytest.approx(want[0], abs=1e-9) and lat == pytest.approx(want[1], abs=1e-9)
    assert record.errors == []
