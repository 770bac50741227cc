"""/api/v1/tracks: a track follows a case; each state starts a tube job from it and supersedes the older."""

from __future__ import annotations

from typing import Any

from api_support import AUTH, TRACKED_STATE
from fastapi.testclient import TestClient


def test_states_start_re_predictions_and_a_newer_one_supersedes(client: TestClient, ce5: dict[str, Any]) -> None:
    spec = {**ce5, "job": {"population": 10, "generations": 2, "n": 100}}
    res = client.post("/api/v1/tracks", json={"spec": spec}, headers=AUTH)
    assert res.status_code == 201, res.text
    track_id = res.json()["id"]
    assert res.headers["location"] == f"/api/v1/tracks/{track_id}"
    first = client.post(f"/api/v1/tracks/{track_id}/states", json={"state": TRACKED_STATE}, headers=AUTH)
    assert first.status_code == 202, first.text
    lower = {**TRACKED_STATE, "time_s": 300.0, "time_in_stage_s": 280.0, "altitude_m": 3500.0}
    second = client.post(f"/api/v1/tracks/{track_id}/states", json={"state": lower}, headers=AUTH)
    assert second.status_code == 202, second.text
    assert second.json()["superseded"] == [first.json()["job"]]
    # No worker runs here: the first job was queued, and the newer state cancelled it.
    assert client.get(f"/api/v1/jobs/{first.json()['job']}").json()["status"] == "cancelled"
    job = client.get(f"/api/v1/jobs/{second.json()['job']}").json()
    assert job["status"] == "queued" and job["kind"] == "tube"
    track = client.get(f"/api/v1/tracks/{track_id}").json()
    assert [s["altitude_m"] for s in track["states"]] == [5000.0, 3500.0]
    assert [j["status"] for j in track["jobs"]] == ["cancelled", "queued"]
    assert track["latest_job"]["id"] == second.json()["job"] and track["latest_tube"] is None


def test_bad_states_and_unknown_tracks(client: TestClient, ce5: dict[str, Any]) -> None:
    track_id = client.post("/api/v1/tracks", json={"spec": ce5}, headers=AUTH).json()["id"]
    bad = client.post(
        f"/api/v1/tracks/{track_id}/states", json={"state": {**TRACKED_STATE, "stage": "x"}}, headers=AUTH
    )
    assert bad.status_code == 422 and ["body", "state", "stage"] in [d["loc"] for d in bad.json()["detail"]]
    short = client.post(
        f"/api/v1/tracks/{track_id}/states", json={"state": {**TRACKED_STATE, "velocity_enu_mps": [1]}}, headers=AUTH
    )
    assert short.status_code == 422 and ["body", "state", "velocity_enu_mps"] in [
        d["loc"] for d in short.json()["detail"]
    ]
    assert client.get("/api/v1/tracks/nope").status_code == 404
    assert (
        client.post(
            "/api/v1/tracks/00000000-0000-0000-0000-000000000000/states", json={"state": TRACKED_STATE}, headers=AUTH
        ).status_code
        == 404
    )
    assert (
        client.post("/api/v1/tracks", json={"spec": {**ce5, "state": TRACKED_STATE}}, headers=AUTH).status_code == 422
    )
    assert client.post("/api/v1/tracks", json={"spec": ce5}).status_code == 401
