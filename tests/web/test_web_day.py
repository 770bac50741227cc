"""The day's inputs in the form (issue 15 point 4, issue 13 point 5): deployment place and UTC time, a
sounding file imported through POST /api/v1/winds/import, its profile drawn before Submit, and its
wind and atmosphere (with provenance) in the submitted spec and in the job's result."""

from __future__ import annotations

import hashlib
import itertools
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

import pytest
from web_support import API_KEY, REPO, LiveServer, PageRecord, screenshot, wait_for_result

pytestmark = pytest.mark.timeout(300)

SOUNDING = REPO / "tests" / "winds" / "data" / "uwyo_53068_2020121612.html"
UTC = "2020-12-16T17:30:00Z"


def fresh(pg: Any, url: str) -> None:
    pg.goto(url + "/")
    pg.wait_for_selector("body[data-ready='1']")


def import_sounding(pg: Any, path: Path) -> Any:
    with pg.expect_response(lambda r: "/api/v1/winds/import" in r.url, timeout=30_000) as info:
        pg.set_input_files("#sounding-file", str(path))
    return info.value


def points(pg: Any, selector: str) -> list[tuple[float, float]]:
    text = str(pg.get_attribute(selector, "points"))
    return [(float(x), float(y)) for x, y in (p.split(",") for p in text.split())]


def test_a_sounding_is_drawn_before_submit_and_goes_into_the_job(
    any_page: tuple[Any, PageRecord], live_server: LiveServer
) -> None:
    pg, record = any_page
    fresh(pg, live_server.url)
    assert pg.input_value("#dep-lat") == "42.07" and pg.input_value("#dep-alt") == "11000"
    pg.fill("#api-key", API_KEY)
    pg.fill("#dep-utc", UTC)
    response = import_sounding(pg, SOUNDING)
    assert response.status == 200, response.text()
    imported = response.json()
    # The import is asked at the form's place, time and altitude, over the case's ground.
    query = {k: v[0] for k, v in parse_qs(urlsplit(response.url).query).items()}
    assert query["filename"] == SOUNDING.name and query["time"] == UTC
    assert float(query["lat"]) == 42.07 and float(query["deployment_m"]) == 11000 and float(query["ground_m"]) == 1000

    pg.wait_for_selector("#sounding-chart svg polyline.profile-speed")
    n = len(imported["wind"]["altitudes_m"])
    assert int(str(pg.get_attribute("polyline.profile-speed", "data-levels"))) == n
    assert pg.locator("g.profile-direction circle").count() == n
    xy = points(pg, "polyline.profile-speed")
    # Altitude goes up the chart (SVG y down) and speed to the right: the fastest level is the rightmost.
    assert all(b[1] < a[1] for a, b in itertools.pairwise(xy))
    fastest = max(range(n), key=lambda i: imported["wind"]["speed_mps"][i])
    assert max(range(n), key=lambda i: xy[i][0]) == fastest
    status = pg.inner_text("#sounding-status")
    assert SOUNDING.name in status and imported["provenance"]["sha256"][:12] in status
    assert [float(v) for v in pg.input_value("#wind-speed").split(",")] == imported["wind"]["speed_mps"]
    screenshot(pg, f"form-sounding-{pg.viewport_size['width']}.png")

    pg.select_option("#job-kind", "simulate")
    with pg.expect_response(lambda r: r.url.endswith("/api/v1/jobs") and r.request.method == "POST") as info:
        pg.click("#submit-job")
    created = info.value
    assert created.status == 202, created.text()
    spec = created.request.post_data_json["spec"]
    assert spec["atmosphere"] == {**imported["atmosphere"], "provenance": imported["provenance"]}
    assert spec["wind"] == {**imported["wind"], "provenance": imported["provenance"]}
    assert spec["deployment"]["utc"] == UTC and spec["deployment"]["latitude_deg"] == 42.07
    result = wait_for_result(live_server, str(created.json()["id"]))
    prov = result["properties"]["provenance"]
    digest = hashlib.sha256(SOUNDING.read_bytes()).hexdigest()
    assert prov["wind"]["sha256"] == digest and prov["atmosphere"]["sha256"] == digest
    landing = next(f["properties"] for f in result["features"] if f["properties"]["kind"] == "landing")
    assert landing["time_utc"].startswith("2020-12-16T17:") or landing["time_utc"].startswith("2020-12-16T18:")
    # The job opens on the map when it finishes; the result line says where its wind and air came from.
    pg.wait_for_function("document.getElementById('result-summary').textContent.includes('Wind: ')", timeout=60_000)
    line = pg.inner_text("#result-summary")
    assert f"({SOUNDING.name})" in line and "deployed 2020-12-16T17:30:00.000Z" in line, line
    screenshot(pg, f"result-provenance-{pg.viewport_size['width']}.png")
    assert record.blocked == [] and record.errors == []


def test_a_refused_file_and_a_time_without_zone_are_shown_at_their_fields(
    page: tuple[Any, PageRecord], live_server: LiveServer, tmp_path: Path
) -> None:
    pg, record = page
    fresh(pg, live_server.url)
    pg.fill("#api-key", API_KEY)
    notes = tmp_path / "notes.txt"
    notes.write_text("Winds were light in the morning.\n")
    response = import_sounding(pg, notes)
    assert response.status == 422
    # The page writes the refusal once it has read the response: wait for it, not for the request.
    pg.wait_for_function("document.getElementById('sounding-status').textContent.includes('Not imported')")
    assert "Not imported" in pg.inner_text("#sounding-status") and "notes.txt" in pg.inner_text("#sounding-status")
    assert pg.get_attribute("#sounding-file", "aria-invalid") == "true"
    assert pg.is_hidden("#sounding-chart")
    pg.fill("#dep-utc", "2020-12-16T17:30:00")  # no zone
    pg.fill("#dep-alt", "")
    posts: list[str] = []
    pg.on("request", lambda r: posts.append(r.url) if r.method == "POST" else None)
    pg.click("#submit-job")
    # Wait for this submit's problems, not just a visible box (an earlier message may show already).
    pg.wait_for_function(
        "(() => { const b = document.getElementById('submit-problems');"
        " return !b.hidden && b.textContent.includes('spec.deployment.altitude_m'); })()"
    )
    assert not [u for u in posts if u.endswith("/api/v1/jobs")], "nothing is submitted"
    problems = pg.inner_text("#submit-problems")
    assert "spec.deployment.utc" in problems and "spec.deployment.altitude_m" in problems
    assert pg.get_attribute("#dep-utc", "aria-invalid") == "true"
    screenshot(pg, "form-day-problems.png")
    assert record.blocked == []
