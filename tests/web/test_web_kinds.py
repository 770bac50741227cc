"""Every job kind drawn, from results the service itself computed (and issue 14's features, seeded)."""

from __future__ import annotations

import math
import re
from typing import Any

import pytest
from web_support import LiveServer, PageRecord, SeededJobs, screenshot

pytestmark = pytest.mark.timeout(120)


def open_job(pg: Any, server: LiveServer, job_id: str) -> None:
    pg.goto(f"{server.url}/#job={job_id}")
    pg.wait_for_selector("body[data-ready='1']")
    pg.wait_for_function("document.getElementById('message').textContent.includes('Showing job')")


def features(result: dict[str, Any], kind: str) -> list[dict[str, Any]]:
    return [f for f in result["features"] if (f.get("properties") or {}).get("kind") == kind]


def show_panel(pg: Any, shown: bool) -> None:
    """On a phone, unfold (or fold) the panel sheet; on a laptop it is always there."""
    folded = pg.evaluate("document.body.classList.contains('panel-folded')")
    if pg.is_visible("#panel-toggle") and folded == shown:
        pg.click("#panel-toggle")


def hover_tooltip(pg: Any, selector: str, nth: int = 0) -> str:
    """Hover the middle of an element's box (or tap it on a touch screen); return the tooltip text.

    The box is read again for each try: on a loaded machine the view may still be settling (a
    fitted zoom's animation) when the first box is read, and the element then moves from under
    the pointer.
    """
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    for attempt in range(4):
        box = pg.locator(selector).nth(nth).bounding_box()
        assert box is not None, selector
        x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        if pg.evaluate("navigator.maxTouchPoints > 0"):
            pg.touchscreen.tap(x, y)
        else:
            pg.mouse.move(x - 2, y)
            pg.mouse.move(x, y)
        try:
            return str(pg.wait_for_selector(".leaflet-tooltip", timeout=5000 if attempt < 3 else 30000).inner_text())
        except PlaywrightTimeout:
            pg.mouse.move(0, 0)
    raise AssertionError(f"no tooltip over {selector}")


def test_simulate_draws_the_track_with_ticks_and_the_landing_on_the_ground(
    any_page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, record = any_page
    open_job(pg, live_server, seeded.simulate)
    result = seeded.results["simulate"]
    landing = features(result, "landing")[0]
    track = features(result, "nominal")[0]
    assert pg.locator("path.tube-nominal").count() == 1
    # The simulate track carries its times (times_s, one per vertex): a tick every 30 s .. 10 min of
    # flight, about eight of them, labelled T+m:ss.
    times = track["properties"]["times_s"]
    assert len(times) == len(track["geometry"]["coordinates"])
    span = times[-1] - times[0]
    step = next((s for s in (30, 60, 120, 180, 300, 600) if span / s <= 8), 600)
    expected = [t for t in range(step, int(times[-1]) + 1, step) if times[0] < t <= times[-1]]
    ticks = pg.eval_on_selector_all(".track-tick span", "ts => ts.map(t => t.textContent)")
    assert ticks == [f"T+{t // 60}:{t % 60:02d}" for t in expected]
    for layer in ("#toggle-montecarlo", "#toggle-hulls", "#toggle-ellipses"):
        assert pg.is_disabled(layer)
    screenshot(pg, f"kind-simulate-{pg.viewport_size['width']}.png")
    text = hover_tooltip(pg, "path.tube-landing")
    ground = landing["properties"]["altitude_m"]
    assert f"on the ground, {ground:,.0f} m" in text
    minutes, seconds = divmod(round(landing["properties"]["time_s"]), 60)
    assert f"T+{minutes}:{seconds:02d} after deployment" in text
    lon, lat = landing["geometry"]["coordinates"]
    assert f"{lat:.5f}° N" in text and f"{lon:.5f}° E" in text
    assert record.errors == [] and record.blocked == []


def test_tube_landing_is_labelled_with_the_ground_not_the_last_sample(
    page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, _ = page
    open_job(pg, live_server, seeded.finished)
    sample = features(seeded.result, "landing")[0]["properties"]["altitude_m"]
    ground = min(f["properties"]["altitude_m"] for f in features(seeded.result, "ring"))
    for toggle in ("#toggle-slider", "#toggle-nominal"):
        pg.uncheck(toggle)
    for i in range(pg.locator("#altitude-toggles input").count()):
        pg.locator("#altitude-toggles input").nth(i).uncheck()
    text = hover_tooltip(pg, "path.tube-landing")
    # The track's last integration sample lies a little below the ground; the label says the ground.
    assert sample < ground, "the case this test was written for: the last sample is below the ground"
    assert f"Nominal landing point on the ground, {ground:,.0f} m" in text
    assert f"{sample:,.0f} m" not in text


def test_monte_carlo_draws_cloud_hulls_ellipses_and_cep(
    any_page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, record = any_page
    open_job(pg, live_server, seeded.montecarlo)
    result = seeded.results["montecarlo"]
    alts = sorted({f["properties"]["altitude_m"] for f in features(result, "montecarlo_cloud")}, reverse=True)
    pg.wait_for_selector("body[data-cloud='1']")
    n_hulls = len(features(result, "convex_hull")) + len(features(result, "concave_hull"))
    assert pg.locator("path.tube-hull").count() == n_hulls
    assert pg.locator("path.mc-ellipse").count() == len(features(result, "ellipse")) == 3 * len(alts)
    means = [f for f in features(result, "mean") if f["properties"].get("cep_m")]
    assert pg.locator("path.mc-cep").count() == len(means)
    assert pg.locator(".leaflet-cloud-pane canvas").count() == 1
    toggles = pg.eval_on_selector_all("#altitude-toggles input", "is => is.map(i => Number(i.dataset.altitude))")
    assert toggles == alts
    assert "(ground)" in pg.inner_text("#altitude-toggles label:last-child")
    # The CEP circle's radius on screen is the result's cep_m (Leaflet draws it in metres).
    radius_m = pg.evaluate(
        """() => TubesApp.state.result.entries
                 .find(e => e.layer.getRadius && e.layer.options.className === 'mc-cep').layer.getRadius()"""
    )
    assert any(math.isclose(radius_m, m["properties"]["cep_m"]) for m in means)
    # One altitude off hides all of its layers; the group toggle hides every ellipse.
    show_panel(pg, True)
    pg.locator("#altitude-toggles input").first.uncheck()
    assert pg.locator("path.mc-ellipse").count() == 3 * (len(alts) - 1)
    pg.uncheck("#toggle-ellipses")
    assert pg.locator("path.mc-ellipse").count() == 0
    assert pg.locator("path.mc-cep").count() == 0
    pg.check("#toggle-ellipses")
    pg.locator("#altitude-toggles input").first.check()
    show_panel(pg, False)
    screenshot(pg, f"kind-montecarlo-{pg.viewport_size['width']}.png")
    # An ellipse is an outline (no fill to hover): read its tooltip from the layer itself.
    tips = pg.evaluate(
        """() => TubesApp.state.result.entries.filter(e => e.layer.options.className === 'mc-ellipse')
                   .map(e => e.layer.getTooltip().getContent())"""
    )
    e95 = next(f for f in features(result, "ellipse") if f["properties"]["probability"] == 0.95)
    p = e95["properties"]
    assert any(
        f"95 % ellipse {p['altitude_m']:,.0f} m" in t
        and f"{round(p['semi_major_m']):,} m × {round(p['semi_minor_m']):,} m" in t
        for t in tips
    ), tips
    assert record.errors == [] and record.blocked == []


def test_sensitivity_draws_figure_4_and_where_each_parameter_moves_the_footprint(
    any_page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, record = any_page
    pg.goto(f"{live_server.url}/#job={seeded.sensitivity}")
    pg.wait_for_selector("body[data-ready='1']")
    pg.wait_for_function("document.getElementById('message').textContent.includes('Sobol indices in the panel')")
    props = seeded.results["sensitivity"]["features"][0]["properties"]
    names = props["names"]
    out = props["outputs"]["landing_distance_m"]
    show_panel(pg, True)  # on a phone the result folded the sheet away: bring it back
    assert pg.is_visible("#sensitivity-panel")
    assert pg.locator("#sensitivity-panel rect.sobol-S1").count() == len(names)
    assert pg.locator("#sensitivity-panel rect.sobol-ST").count() == len(names)
    # Bar lengths are proportional to the indices (clipped at 0), so the chart reads like Figure 4.
    widths = pg.eval_on_selector_all(
        "#sensitivity-panel rect.sobol-ST", "rs => rs.map(r => [r.dataset.name, Number(r.getAttribute('width'))])"
    )
    by_name = dict(widths)
    biggest = max(range(len(names)), key=lambda j: out["ST"][j])
    assert by_name[names[biggest]] == max(by_name.values())
    # The "where" grid: one row per altitude and direction, one cell per parameter; the darkest cell
    # of each row is that output's largest ST.
    rows = [k for k in props["outputs"] if "@" in k]
    assert pg.locator("#sensitivity-panel rect.where-cell").count() == len(rows) * len(names)
    tops = pg.eval_on_selector_all(
        "#sensitivity-panel rect.where-top", "rs => rs.map(r => [r.dataset.output, r.dataset.name])"
    )
    for output, name in tops:
        direction, alt = output.split("@")
        idx = props["outputs"][f"{direction}_m@{alt}"]["ST"]
        assert names[max(range(len(names)), key=lambda j: idx[j])] == name
    pg.select_option("#sobol-output", rows[0])
    assert pg.locator("#sensitivity-panel rect.sobol-ST").count() == len(names)
    screenshot(pg, f"kind-sensitivity-{pg.viewport_size['width']}.png")
    assert record.errors == [] and record.blocked == []


def test_tube_draws_probability_regions_zones_track_and_crossing_times(
    any_page: tuple[Any, PageRecord], live_server: LiveServer, seeded: SeededJobs
) -> None:
    pg, record = any_page
    open_job(pg, live_server, seeded.future)
    n_rings = len(features(seeded.result, "ring"))
    assert pg.locator("path.tube-ring").count() == n_rings
    assert pg.locator("path.tube-probability").count() == 3 * n_rings
    assert pg.locator("path.tube-zone").count() == 2
    assert pg.locator("path.tube-observed").count() >= 2
    # The nominal track now has times: ticks say T+ minutes instead of altitudes.
    ticks = pg.eval_on_selector_all(".track-tick span", "ts => ts.map(t => t.textContent)")
    assert ticks and all(re.fullmatch(r"T\+\d+:\d\d", t) for t in ticks)
    zones = pg.eval_on_selector_all("path.tube-zone", "ps => ps.map(p => p.getAttribute('stroke'))")
    assert len(set(zones)) == 2, "reachable and unreachable zones look different"
    # The ground ring is the landing footprint: drawn last, so it lies on top of every other ring.
    order = pg.eval_on_selector_all("path.tube-ring", "ps => ps.map(p => p.classList.contains('tube-ring-ground'))")
    assert order[-1] is True and sum(order) == 1
    screenshot(pg, f"kind-tube-future-{pg.viewport_size['width']}.png")
    show_panel(pg, True)
    for toggle in (
        "#toggle-slider",
        "#toggle-nominal",
        "#toggle-landing",
        "#toggle-probability",
        "#toggle-zones",
        "#toggle-observed",
        "#toggle-montecarlo",
    ):
        pg.uncheck(toggle)
    assert pg.locator("path.tube-probability").count() == 0
    assert pg.locator("path.tube-zone").count() == 0
    top = max(features(seeded.result, "ring"), key=lambda f: f["properties"]["altitude_m"])
    for i in range(pg.locator("#altitude-toggles input").count()):
        box = pg.locator("#altitude-toggles input").nth(i)
        if float(box.get_attribute("data-altitude") or "nan") != top["properties"]["altitude_m"]:
            box.uncheck()
    show_panel(pg, False)
    text = hover_tooltip(pg, "path.tube-ring")
    t = (11_000 - top["properties"]["altitude_m"]) / 10.0  # web_synthetic's made-up crossing times

    def fmt(s: float) -> str:
        m, sec = divmod(round(s), 60)
        return f"T+{m}:{sec:02d}"

    assert f"crossing {fmt(0.92 * t)} – {fmt(1.08 * t)}, nominal {fmt(t)}" in text
    assert "radius ≈" in text and "(equal area)" in text
    assert record.errors == [] and record.blocked == []
