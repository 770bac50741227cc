"""KML for Google Earth and CZML for Cesium, from the service's own results: parsed back (xml.etree,
json) and checked for styles, folders, altitudes, the camera and time tags; and the standalone map
of a Monte Carlo job (ellipses, CEP, inline marker images) opened offline in chromium."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from datetime import datetime
from pathlib import Path
from typing import Any

import httpx
import pytest
from web_support import DESKTOP, LiveServer, PageRecord, SeededJobs, block_network, screenshot

from app.export.czml import to_czml
from app.export.kml import to_kml
from app.export.palette import altitude_colour

pytestmark = pytest.mark.timeout(120)
K = "{http://www.opengis.net/kml/2.2}"


def kml_of(server: LiveServer, job_id: str) -> ET.Element:
    response = httpx.get(f"{server.url}/api/v1/jobs/{job_id}/result?format=kml")
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("application/vnd.google-earth.kml+xml")
    return ET.fromstring(response.content)


def folders(doc: ET.Element) -> dict[str, ET.Element]:
    return {f.findtext(f"{K}name") or "": f for f in doc.iter(f"{K}Folder")}


def coords(text: str) -> list[list[float]]:
    return [[float(v) for v in p.split(",")] for p in text.split()]


def aabbggrr(rgb: str, alpha: str = "ff") -> str:
    """KML's colour order, written out here independently of app.export.palette."""
    return (alpha + rgb[5:7] + rgb[3:5] + rgb[1:3]).lower()


def test_kml_of_a_tube(live_server: LiveServer, seeded: SeededJobs) -> None:
    root = kml_of(live_server, seeded.finished)
    doc = root.find(f"{K}Document")
    assert doc is not None
    rings = [f for f in seeded.result["features"] if f["properties"]["kind"] == "ring"]
    alts = sorted(f["properties"]["altitude_m"] for f in rings)
    low, high = alts[0], alts[-1]
    # Folders per layer; the tube's first, Monte Carlo hidden.
    names = folders(doc)
    assert {"Reachable tube", "Nominal trajectory and landing", "Monte Carlo"} <= set(names)
    assert names["Monte Carlo"].findtext(f"{K}visibility") == "0"
    assert names["Reachable tube"].findtext(f"{K}visibility") in (None, "1")
    # One placemark per ring, at its altitude (absolute), styled in its altitude's colour.
    styles = {s.get("id"): s for s in doc.iter(f"{K}Style")}
    marks = names["Reachable tube"].findall(f"{K}Placemark")
    assert len(marks) == len(rings)
    seen_alts = []
    for mark in marks:
        poly = mark.find(f".//{K}Polygon")
        assert poly is not None and poly.findtext(f"{K}altitudeMode") == "absolute"
        pts = coords(poly.findtext(f".//{K}coordinates") or "")
        heights = {p[2] for p in pts}
        assert len(heights) == 1
        alt = heights.pop()
        seen_alts.append(alt)
        style = styles[(mark.findtext(f"{K}styleUrl") or "#")[1:]]
        assert style.findtext(f"{K}LineStyle/{K}color") == aabbggrr(altitude_colour(alt, low, high))
        assert style.find(f"{K}PolyStyle/{K}color") is not None
        desc = mark.findtext(f"{K}description") or ""
        assert "<table>" in desc and "Area" in desc and "km²" in desc and "=" not in desc.replace("='left'", "")
    assert sorted(seen_alts) == alts
    assert marks[0].findtext(f"{K}name", "").endswith("(ground: landing footprint)"), "ground ring first"
    # The track in 3-D, at the altitudes the result gives for it.
    track = next(f for f in seeded.result["features"] if f["properties"]["kind"] == "nominal")
    line = names["Nominal trajectory and landing"].find(f".//{K}LineString")
    assert line is not None and line.findtext(f"{K}altitudeMode") == "absolute"
    got = [p[2] for p in coords(line.findtext(f"{K}coordinates") or "")]
    assert got == pytest.approx(track["properties"]["altitudes_m"], abs=0.06)
    # Monte Carlo: one placemark per altitude, not a pushpin per point.
    clouds = [f for f in seeded.result["features"] if f["properties"]["kind"] == "montecarlo"]
    assert len(names["Monte Carlo"].findall(f"{K}Placemark")) == len(clouds)
    # The camera looks at the tube.
    look = doc.find(f"{K}LookAt")
    assert look is not None
    lons = [p[0] for f in rings for p in f["geometry"]["coordinates"][0]]
    lats = [p[1] for f in rings for p in f["geometry"]["coordinates"][0]]
    assert min(lons) <= float(look.findtext(f"{K}longitude") or "nan") <= max(lons)
    assert min(lats) <= float(look.findtext(f"{K}latitude") or "nan") <= max(lats)
    assert 0 < float(look.findtext(f"{K}tilt") or "0") < 90
    assert float(look.findtext(f"{K}range") or "0") > 1000


def test_kml_of_a_monte_carlo_job_and_of_a_simulation(live_server: LiveServer, seeded: SeededJobs) -> None:
    doc = kml_of(live_server, seeded.montecarlo).find(f"{K}Document")
    assert doc is not None
    mc = folders(doc)["Monte Carlo"]
    result = seeded.results["montecarlo"]
    n_polys = sum(
        1 for f in result["features"] if f["properties"]["kind"] in ("convex_hull", "concave_hull", "ellipse")
    )
    n_means = sum(1 for f in result["features"] if f["properties"]["kind"] == "mean" and f["properties"].get("cep_m"))
    # Hulls and ellipses, plus a CEP circle with every mean.
    assert len(list(mc.iter(f"{K}Polygon"))) == n_polys + n_means
    assert mc.findtext(f"{K}visibility") == "0"
    sim = kml_of(live_server, seeded.simulate).find(f"{K}Document")
    assert sim is not None
    line = sim.find(f".//{K}LineString")
    assert line is not None and line.findtext(f"{K}altitudeMode") == "absolute"
    track = next(f for f in seeded.results["simulate"]["features"] if f["properties"]["kind"] == "nominal")
    got = coords(line.findtext(f"{K}coordinates") or "")
    assert [p[2] for p in got] == pytest.approx([p[2] for p in track["geometry"]["coordinates"]], abs=0.06)
    landing = [m for m in sim.iter(f"{K}Placemark") if (m.findtext(f"{K}name") or "").startswith("Nominal landing")]
    assert landing and "ground 1,000 m" in (landing[0].findtext(f"{K}name") or "")


def test_kml_rings_can_be_extruded(seeded: SeededJobs) -> None:
    flat = ET.fromstring(to_kml(seeded.result))
    tall = ET.fromstring(to_kml(seeded.result, extrude=True))
    assert not list(flat.iter(f"{K}extrude"))
    rings = sum(1 for f in seeded.result["features"] if f["properties"]["kind"] == "ring")
    assert [e.text for e in tall.iter(f"{K}extrude")] == ["1"] * rings


def test_czml_of_a_tube_over_the_api(live_server: LiveServer, seeded: SeededJobs) -> None:
    response = httpx.get(f"{live_server.url}/api/v1/jobs/{seeded.finished}/result?format=czml")
    assert response.status_code == 200
    assert response.headers["content-disposition"].endswith('.czml"')
    packets = json.loads(response.text)
    assert packets[0]["id"] == "document" and packets[0]["version"] == "1.0"
    rings = [f for f in seeded.result["features"] if f["properties"]["kind"] == "ring"]
    polys = [p for p in packets if "polygon" in p and p["id"].startswith("ring-")]
    assert len(polys) == len(rings)
    alts = sorted(f["properties"]["altitude_m"] for f in rings)
    for packet in polys:
        flat = packet["polygon"]["positions"]["cartographicDegrees"]
        heights = set(flat[2::3])
        assert len(heights) == 1 and heights.pop() in alts
        assert packet["polygon"]["perPositionHeight"] is True
    track = next(p for p in packets if p["id"] == "nominal-trajectory")
    nominal = next(f for f in seeded.result["features"] if f["properties"]["kind"] == "nominal")
    assert track["polyline"]["positions"]["cartographicDegrees"][2::3] == pytest.approx(
        nominal["properties"]["altitudes_m"], abs=0.06
    )
    # Rings carry their crossing-time windows when the tube had a Monte Carlo check (issue 14).
    timed = [f for f in rings if f["properties"].get("time_earliest_s") is not None]
    assert sum("availability" in p for p in polys) == len(timed)
    assert ("clock" in packets[0]) == bool(timed)


def test_czml_is_time_tagged_when_the_result_has_times(live_server: LiveServer, seeded: SeededJobs) -> None:
    future = httpx.get(f"{live_server.url}/api/v1/jobs/{seeded.future}/result").json()
    packets = to_czml(future)
    rings = {
        f["properties"]["altitude_m"]: f["properties"] for f in future["features"] if f["properties"]["kind"] == "ring"
    }

    def parse(t: str) -> datetime:
        return datetime.fromisoformat(t.replace("Z", "+00:00"))

    epoch = parse("2000-01-01T00:00:00Z")  # the stand-in epoch the document names
    assert "stand-in epoch" in packets[0]["description"]
    ring_packets = [p for p in packets if p["id"].startswith("ring-")]
    assert len(ring_packets) == len(rings)
    for packet in ring_packets:
        alt = packet["polygon"]["positions"]["cartographicDegrees"][2]
        start, stop = (parse(t) for t in packet["availability"].split("/"))
        assert (start - epoch).total_seconds() == pytest.approx(rings[alt]["time_earliest_s"], abs=0.01)
        assert (stop - epoch).total_seconds() == pytest.approx(rings[alt]["time_latest_s"], abs=0.01)
    capsule = next(p for p in packets if p["id"] == "nominal-capsule")
    samples = capsule["position"]["cartographicDegrees"]
    times = samples[0::4]
    assert times == sorted(times) and len(times) > 10
    start, stop = (parse(t) for t in packets[0]["clock"]["interval"].split("/"))
    assert (stop - start).total_seconds() >= times[-1] - times[0]
    zones = [p for p in packets if p["id"].startswith("zone-")]
    assert len(zones) == 2


def test_czml_uses_the_deployment_time_when_the_result_states_it(seeded: SeededJobs) -> None:
    from web_synthetic import with_future_features

    future = with_future_features(seeded.result)
    future["properties"] = {"deployment_utc": "2020-12-16T17:33:00Z"}
    packets = to_czml(future)
    assert "deployment time 2020-12-16T17:33:00.000Z" in packets[0]["description"]
    assert packets[0]["clock"]["currentTime"].startswith("2020-12-16T17:")


def test_standalone_map_of_a_monte_carlo_job_offline(
    browser: Any, live_server: LiveServer, seeded: SeededJobs, tmp_path: Path
) -> None:
    html = httpx.get(f"{live_server.url}/api/v1/jobs/{seeded.montecarlo}/map.html").text
    saved = tmp_path / "mc.html"
    saved.write_text(html, encoding="utf-8")
    context = browser.new_context(viewport=DESKTOP, offline=True)
    record = PageRecord()
    block_network(context, record)
    pg = context.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    try:
        pg.goto(saved.as_uri())
        pg.wait_for_selector(".leaflet-overlay-pane path")
        result = seeded.results["montecarlo"]
        n_ellipses = sum(1 for f in result["features"] if f["properties"]["kind"] == "ellipse")
        n_means = sum(
            1 for f in result["features"] if f["properties"]["kind"] == "mean" and f["properties"].get("cep_m")
        )
        dashes = pg.eval_on_selector_all(
            ".leaflet-overlay-pane path", "ps => ps.map(p => p.getAttribute('stroke-dasharray'))"
        )
        assert dashes.count("1 4") == n_ellipses
        strokes = pg.eval_on_selector_all(".leaflet-overlay-pane path", "ps => ps.map(p => p.getAttribute('stroke'))")
        assert strokes.count("#0b5394") >= n_means, "a CEP circle per altitude"
        assert pg.locator(".tubes-legend .legend-ellipse").count() == 1
        # Any marker shows offline: Leaflet's default icon images are inline, not broken file paths.
        img = pg.evaluate(
            """() => new Promise(done => { const m = Object.values(window).find(v => v instanceof L.Map);
                 const mk = L.marker(m.getCenter()).addTo(m); const i = mk.getElement();
                 const check = () => done([i.src.slice(0, 22), i.complete, i.naturalWidth]);
                 i.complete ? check() : i.addEventListener('load', check); setTimeout(check, 2000); })"""
        )
        assert img[0] == "data:image/png;base64," and img[1] and img[2] > 0
        screenshot(pg, "map-html-montecarlo-offline.png")
        assert record.blocked == [] and errors == []
    finally:
        context.close()
