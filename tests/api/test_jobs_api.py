"""The job routes against a real store and the embedded broker (no worker: accepted jobs stay queued)."""

from __future__ import annotations

import subprocess
import sys
from typing import Any

from api_support import AUTH
from fastapi.testclient import TestClient

from app.spec import LIMITS, Spec


def post(client: TestClient, kind: str, spec: dict[str, Any], **headers: str) -> Any:
    return client.post("/api/v1/jobs", json={"kind": kind, "spec": spec}, headers={**AUTH, **headers})


def test_post_is_202_with_location_and_the_job_is_queued(client: TestClient, ce5: dict[str, Any]) -> None:
    res = post(client, "simulate", ce5)
    assert res.status_code == 202
    job = res.json()
    assert res.headers["location"] == f"/api/v1/jobs/{job['id']}" == job["links"]["self"]
    got = client.get(res.headers["location"]).json()
    assert got["status"] == "queued" and got["progress"] == 0.0 and got["attempts"] == 0
    assert got["timings"]["queued_s"] >= 0 and got["timings"]["started_at"] is None
    # The message really is in the broker: the job will run when a worker comes.
    store = client.app.state.store  # type: ignore[attr-defined]
    assert store.get_job(job["id"]).dispatched_at is not None
    assert client.get(f"/api/v1/jobs/{job['id']}/result").status_code == 409


def test_the_builtin_case_is_a_valid_spec(client: TestClient, ce5: dict[str, Any]) -> None:
    served = client.get("/api/v1/cases/ce5").json()
    assert served == ce5
    Spec.model_validate(served)  # the HTTP schema accepts exactly what the engine writes
    for kind, job in [
        ("simulate", None),
        ("montecarlo", {"n": 10}),
        ("sensitivity", {"n": 8}),
        ("tube", {"population": 10}),
    ]:
        spec = {**served, "job": job} if job else served
        assert post(client, kind, spec).status_code == 202, kind


def test_list_is_paginated_and_filtered(client: TestClient, ce5: dict[str, Any]) -> None:
    ids = {
        kind: [post(client, kind, {**ce5, "job": {"n": 8}}).json()["id"] for _ in range(3)]
        for kind in ("montecarlo", "sensitivity")
    }
    store = client.app.state.store  # type: ignore[attr-defined]
    store.claim(ids["montecarlo"][0], "tests", stale_after_s=60, max_attempts=3)
    page = client.get("/api/v1/jobs", params={"limit": 4}).json()
    assert page["count"] == 6 and len(page["data"]) == 4 and page["limit"] == 4
    rest = client.get("/api/v1/jobs", params={"limit": 4, "offset": 4}).json()
    assert len(rest["data"]) == 2
    seen = [j["id"] for j in page["data"] + rest["data"]]
    assert sorted(seen) == sorted(ids["montecarlo"] + ids["sensitivity"])  # every job exactly once
    created = [j["timings"]["created_at"] for j in page["data"] + rest["data"]]
    assert created == sorted(created, reverse=True)  # newest first
    sens = client.get("/api/v1/jobs", params={"kind": "sensitivity"}).json()
    assert sens["count"] == 3 and {j["kind"] for j in sens["data"]} == {"sensitivity"}
    running = client.get("/api/v1/jobs", params={"status": "running"}).json()
    assert [j["id"] for j in running["data"]] == [ids["montecarlo"][0]]
    both = client.get("/api/v1/jobs", params={"status": "queued", "kind": "montecarlo"}).json()
    assert both["count"] == 2


def test_idempotency_key_returns_the_same_job(client: TestClient, ce5: dict[str, Any]) -> None:
    first = post(client, "simulate", ce5, **{"Idempotency-Key": "abc-1"})
    again = post(client, "simulate", ce5, **{"Idempotency-Key": "abc-1"})
    assert first.status_code == again.status_code == 202
    assert first.json()["id"] == again.json()["id"]
    assert again.headers["idempotent-replayed"] == "true"
    other = post(client, "montecarlo", ce5, **{"Idempotency-Key": "abc-1"})
    assert other.status_code == 422
    assert other.json()["detail"][0]["loc"] == ["header", "Idempotency-Key"]
    assert post(client, "simulate", ce5, **{"Idempotency-Key": "abc-2"}).json()["id"] != first.json()["id"]
    assert client.get("/api/v1/jobs").json()["count"] == 2


def test_cancel_a_queued_job(client: TestClient, ce5: dict[str, Any]) -> None:
    job_id = post(client, "simulate", ce5).json()["id"]
    res = client.delete(f"/api/v1/jobs/{job_id}", headers=AUTH)
    assert res.status_code == 200 and res.json()["status"] == "cancelled"
    assert client.delete(f"/api/v1/jobs/{job_id}", headers=AUTH).status_code == 200
    store = client.app.state.store  # type: ignore[attr-defined]
    assert store.claim(job_id, "late-worker", stale_after_s=60, max_attempts=3) is None  # never runs now
    done_id = post(client, "simulate", ce5).json()["id"]
    store.claim(done_id, "w", stale_after_s=60, max_attempts=3)
    store.succeed(done_id, {"type": "FeatureCollection", "features": []})
    res = client.delete(f"/api/v1/jobs/{done_id}", headers=AUTH)
    assert res.status_code == 409 and "succeeded" in res.json()["detail"]


def test_results_in_three_formats(client: TestClient, ce5: dict[str, Any]) -> None:
    job_id = post(client, "simulate", ce5).json()["id"]
    store = client.app.state.store  # type: ignore[attr-defined]
    store.claim(job_id, "w", stale_after_s=60, max_attempts=3)
    ring = [[111.5, 42.0], [111.6, 42.0], [111.6, 42.1], [111.5, 42.0]]
    fc = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "geometry": {"type": "Polygon", "coordinates": [ring]},
                "properties": {"kind": "ring", "altitude_m": 3000},
            },
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [111.55, 42.05]},
                "properties": {"kind": "landing"},
            },
        ],
    }
    store.succeed(job_id, fc, simulations_used=1)
    geo = client.get(f"/api/v1/jobs/{job_id}/result")
    assert geo.headers["content-type"].startswith("application/geo+json") and geo.json() == fc
    kml = client.get(f"/api/v1/jobs/{job_id}/result", params={"format": "kml"})
    assert kml.headers["content-type"].startswith("application/vnd.google-earth.kml+xml")
    assert kml.text.count("<Placemark>") == 2 and "3000.00" in kml.text  # the ring drawn at its altitude
    csv_res = client.get(f"/api/v1/jobs/{job_id}/result", params={"format": "csv"})
    lines = csv_res.text.strip().splitlines()
    assert csv_res.headers["content-type"].startswith("text/csv")
    assert lines[0] == "feature,kind,altitude_m,geometry,part,vertex,lon_deg,lat_deg,height_m"
    assert lines[1] == "0,ring,3000,Polygon,0,0,111.5,42.0," and len(lines) == 1 + 4 + 1
    assert client.get(f"/api/v1/jobs/{job_id}").json()["simulations_used"] == 1


def test_a_result_that_is_not_geographic_still_converts(client: TestClient, ce5: dict[str, Any]) -> None:
    job_id = post(client, "sensitivity", {**ce5, "job": {"n": 8}}).json()["id"]
    store = client.app.state.store  # type: ignore[attr-defined]
    store.claim(job_id, "w", stale_after_s=60, max_attempts=3)
    doc = {
        "outputs": {
            "landing_distance_m": {"names": ["mass_kg"], "S1": [0.5], "S1_conf": [0.1], "ST": [0.6], "ST_conf": [0.1]}
        }
    }
    store.succeed(
        job_id, {"type": "FeatureCollection", "features": [{"type": "Feature", "geometry": None, "properties": doc}]}
    )
    csv_text = client.get(f"/api/v1/jobs/{job_id}/result", params={"format": "csv"}).text
    assert csv_text.splitlines() == [
        "output,parameter,S1,S1_conf,ST,ST_conf",
        "landing_distance_m,mass_kg,0.5,0.1,0.6,0.1",
    ]
    assert client.get(f"/api/v1/jobs/{job_id}/result", params={"format": "kml"}).status_code == 200


def test_health_checks_database_and_broker(client: TestClient, make_client: Any, ce5: dict[str, Any]) -> None:
    res = client.get("/api/v1/health")
    assert res.status_code == 200 and res.json() == {"status": "ok", "database": "ok", "broker": "ok", "embedded": True}
    assert client.get("/health").status_code == 200
    # A Redis nobody listens on: the health check says so, and a submission is refused with 503
    # and recorded as failed rather than left queued forever.
    down = make_client(redis_url="redis://127.0.0.1:1/0")
    res = down.get("/api/v1/health")
    assert res.status_code == 503 and res.json()["broker"] == "unavailable" and res.json()["database"] == "ok"
    res = post(down, "simulate", ce5)
    assert res.status_code == 503, res.text
    jobs = down.get("/api/v1/jobs").json()["data"]
    assert len(jobs) == 1 and jobs[0]["status"] == "failed" and "broker" in jobs[0]["error"]


def test_openapi_has_every_route_and_examples(client: TestClient) -> None:
    schema = client.get("/openapi.json").json()
    paths = schema["paths"]
    for path in (
        "/api/v1/jobs",
        "/api/v1/jobs/{job_id}",
        "/api/v1/jobs/{job_id}/result",
        "/api/v1/cases/ce5",
        "/api/v1/health",
    ):
        assert path in paths, path
    examples = paths["/api/v1/jobs"]["post"]["requestBody"]["content"]["application/json"]["examples"]
    # One per kind, and the default tube (no job settings) with its cost in the summary.
    assert set(examples) == {"simulate", "montecarlo", "sensitivity", "tube", "tube_default"}
    capsule = schema["components"]["schemas"]["Capsule"]["properties"]["mass_kg"]
    assert capsule["minimum"] == LIMITS["capsule.mass_kg"].low and "kg" in capsule["description"]
    assert client.get("/docs").status_code == 200
    for example in examples.values():  # every documented example is accepted as it stands
        assert client.post("/api/v1/jobs", json=example["value"], headers=AUTH).status_code == 202


def test_the_api_never_imports_the_worker() -> None:
    code = (
        "import sys; from app.api.main import create_app; create_app(); "
        "bad = [m for m in sys.modules if m == 'worker' or m.startswith('worker.')]; "
        "assert not bad, bad"
    )
    env_code = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={"TUBES_DATA_DIR": "/tmp/tubes-import-test", "PATH": "/usr/bin:/bin"},
    )
    assert env_code.returncode == 0, env_code.stderr
