"""Following a track on the map (issue 14 point 2): the states so far, the latest tube drawn, the tube it
replaced faded under it. A real server and worker re-predict from each posted state; the page is
opened on `#track=ID` and must catch up by itself (no reload) when a newer tube is ready. Both window
sizes of the issue: on the phone the panel sheet folds away from the first tube and is tapped back to
read the track's status.
"""

from __future__ import annotations

import time
from typing import Any

import httpx
import pytest
from web_support import API_KEY, LiveServer, PageRecord, screenshot

pytestmark = pytest.mark.timeout(240)

AUTH = {"Authorization": f"Bearer {API_KEY}"}
STATE = {
    "time_s": 150.0,
    "latitude_deg": 42.08,
    "longitude_deg": 111.55,
    "altitude_m": 5000.0,
    "velocity_enu_mps": [8.0, 3.0, -9.5],
    "stage": "main",
    "time_in_stage_s": 130.0,
    "half_widths": {"position_m": 50.0, "velocity_mps": 1.0},
}


def wait_done(server: LiveServer, job_id: str, timeout_s: float = 180) -> dict[str, Any]:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        job = httpx.get(f"{server.url}/api/v1/jobs/{job_id}", headers=AUTH).json()
        if job["status"] in ("succeeded", "failed", "cancelled"):
            assert job["status"] == "succeeded", job
            return httpx.get(f"{server.url}/api/v1/jobs/{job_id}/result", headers=AUTH).json()
        time.sleep(0.5)
    raise AssertionError(f"job {job_id} did not finish in {timeout_s} s")


def rings(result: dict[str, Any]) -> list[dict[str, Any]]:
    return [f for f in result["features"] if f["properties"].get("kind") == "ring"]


def panel_folded(pg: Any) -> bool:
    return bool(pg.evaluate("document.body.classList.contains('panel-folded')"))


def test_the_map_follows_a_track_and_fades_the_tube_it_replaces(
    any_page: tuple[Any, PageRecord], live_server: LiveServer
) -> None:
    pg, record = any_page
    case = httpx.get(f"{live_server.url}/api/v1/cases/ce5").json()
    spec = {**case, "job": {"population": 10, "generations": 2, "n": 200}}
    made = httpx.post(f"{live_server.url}/api/v1/tracks", json={"spec": spec}, headers=AUTH)
    assert made.status_code == 201, made.text
    track_id = made.json()["id"]
    first = httpx.post(f"{live_server.url}/api/v1/tracks/{track_id}/states", json={"state": STATE}, headers=AUTH)
    assert first.status_code == 202, first.text
    first_result = wait_done(live_server, first.json()["job"])

    pg.goto(f"{live_server.url}/#track={track_id}")
    pg.wait_for_selector("body[data-ready='1']")
    pg.wait_for_selector(f"body[data-track-job='{first.json()['job']}']", timeout=15_000)
    assert pg.locator("path.tube-ring").count() == len(rings(first_result)) > 0
    assert pg.locator(".tube-observed").count() == 1, "the state seen is on the map"
    phone = pg.is_visible("#panel-toggle")
    if phone:
        assert panel_folded(pg), "on a phone the panel sheet folds away from the tube"
        pg.click("#panel-toggle")
    assert pg.is_visible("#track-status")
    assert "1 state" in pg.inner_text("#track-status")

    lower = {**STATE, "time_s": 260.0, "time_in_stage_s": 240.0, "altitude_m": 3500.0,
             "latitude_deg": 42.084, "longitude_deg": 111.562}  # fmt: skip
    second = httpx.post(f"{live_server.url}/api/v1/tracks/{track_id}/states", json={"state": lower}, headers=AUTH)
    assert second.status_code == 202, second.text
    second_result = wait_done(live_server, second.json()["job"])
    # The page catches up on its own: the newer tube is drawn, the older one's rings stay faded.
    pg.wait_for_selector(f"body[data-track-job='{second.json()['job']}']", timeout=15_000)
    assert pg.locator("path.tube-ring").count() == len(rings(second_result))
    assert pg.locator("path.tube-faded").count() == len(rings(first_result))
    assert "2 states" in pg.inner_text("#track-status")
    assert pg.locator(".tube-observed").count() == 3, "both states, and the track so far as a line through them"
    assert not panel_folded(pg), "a later tube leaves the sheet as the user has it"
    assert pg.is_visible("#message")
    message = pg.inner_text("#message")
    assert "state 2 of 2" in message and "1 earlier tube faded" in message
    if phone:
        pg.click("#panel-toggle")  # fold the sheet again: the screenshot is of the map
        assert panel_folded(pg)
    screenshot(pg, f"track-follow-{pg.viewport_size['width']}.png")
    assert record.blocked == []


def test_following_an_unknown_track_says_so(any_page: tuple[Any, PageRecord], live_server: LiveServer) -> None:
    pg, _ = any_page
    pg.goto(f"{live_server.url}/#track=00000000-0000-0000-0000-000000000000")
    pg.wait_for_selector("body[data-ready='1']")
    pg.wait_for_function("document.getElementById('message').textContent.includes('no track')")
    assert pg.is_visible("#message")
