"""Writes need a valid API key; reads are open unless configured; keys come from settings or are generated."""

from __future__ import annotations

from typing import Any

from api_support import API_KEY, AUTH
from fastapi.testclient import TestClient


def test_unauthenticated_writes_are_refused(client: TestClient, ce5: dict[str, Any]) -> None:
    body = {"kind": "simulate", "spec": ce5}
    for headers in (
        {},
        {"Authorization": "Bearer wrong"},
        {"Authorization": f"Basic {API_KEY}"},
        {"Authorization": ""},
    ):
        res = client.post("/api/v1/jobs", json=body, headers=headers)
        assert res.status_code == 401, (headers, res.text)
        assert res.headers["www-authenticate"].startswith("Bearer")
    job_id = client.post("/api/v1/jobs", json=body, headers=AUTH).json()["id"]
    assert client.delete(f"/api/v1/jobs/{job_id}").status_code == 401
    assert client.delete(f"/api/v1/jobs/{job_id}", headers={"Authorization": "Bearer nope"}).status_code == 401
    # Refused writes changed nothing: one job, still queued.
    jobs = client.get("/api/v1/jobs").json()
    assert jobs["count"] == 1 and jobs["data"][0]["status"] == "queued"


def test_reads_are_open_by_default_and_keyed_by_setting(make_client: Any, ce5: dict[str, Any]) -> None:
    open_client = make_client()
    assert open_client.get("/api/v1/jobs").status_code == 200
    assert open_client.get("/api/v1/cases/ce5").status_code == 200

    keyed = make_client(read_requires_key=True)
    for url in ("/api/v1/jobs", "/api/v1/cases/ce5", "/api/v1/jobs/x"):
        assert keyed.get(url).status_code == 401, url
    assert keyed.get("/api/v1/jobs", headers=AUTH).status_code == 200
    assert keyed.get("/api/v1/jobs/x", headers=AUTH).status_code == 404
    assert keyed.get("/api/v1/health").status_code == 200  # probes stay open


def test_several_keys_from_settings(make_client: Any, ce5: dict[str, Any]) -> None:
    client = make_client(api_keys=["alpha", "beta"])
    for key in ("alpha", "beta"):
        res = client.post(
            "/api/v1/jobs", json={"kind": "simulate", "spec": ce5}, headers={"Authorization": f"Bearer {key}"}
        )
        assert res.status_code == 202, res.text
    assert client.post("/api/v1/jobs", json={"kind": "simulate", "spec": ce5}, headers=AUTH).status_code == 401


def test_without_configured_keys_a_key_is_generated_and_writes_stay_protected(
    make_client: Any, ce5: dict[str, Any]
) -> None:
    client = make_client(api_keys=[])
    key = client.app.state.generated_api_key  # type: ignore[attr-defined]
    assert isinstance(key, str) and len(key) >= 24
    body = {"kind": "simulate", "spec": ce5}
    assert client.post("/api/v1/jobs", json=body).status_code == 401
    assert client.post("/api/v1/jobs", json=body, headers={"Authorization": f"Bearer {key}"}).status_code == 202


def test_cors_origins_from_settings(make_client: Any) -> None:
    client = make_client(cors_origins=["https://map.example.org"])
    res = client.options(
        "/api/v1/jobs",
        headers={"Origin": "https://map.example.org", "Access-Control-Request-Method": "POST"},
    )
    assert res.headers["access-control-allow-origin"] == "https://map.example.org"
    res = client.get("/api/v1/jobs", headers={"Origin": "https://evil.example.com"})
    assert "access-control-allow-origin" not in res.headers
    plain = make_client()
    assert "access-control-allow-origin" not in plain.get("/api/v1/jobs", headers={"Origin": "https://x.org"}).headers
