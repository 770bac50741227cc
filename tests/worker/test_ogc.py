"""OGC API - Processes, driven by OWSLib against a real uvicorn server and a real Celery worker."""

from __future__ import annotations

import time
from typing import Any

import httpx
import pytest
from geojson_checks import check_feature_collection
from service_stack import API_KEY, Stack

pytestmark = pytest.mark.timeout(240)
CONF = "http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/"


def test_owslib_lists_describes_executes_and_dismisses(make_stack: Any, redis_url: str, ce5: dict[str, Any]) -> None:
    from owslib.ogcapi.processes import Processes

    stack: Stack = make_stack(None, redis_url)
    stack.start_worker(concurrency=1)
    api = stack.start_api()
    client = Processes(f"{api}/ogc", headers={"Authorization": f"Bearer {API_KEY}"})

    assert any(link["rel"] == "service-desc" for link in client.links)
    assert client.api()["openapi"].startswith("3.")  # followed the service-desc link
    conforms = client.conformance()["conformsTo"]
    assert {CONF + "core", CONF + "json", CONF + "job-list", CONF + "dismiss"} <= set(conforms)
    ids = [p["id"] for p in client.processes()]
    assert ids == ["simulate", "montecarlo", "sensitivity", "tube"]
    tube = client.process("tube")
    schema = tube["inputs"]["spec"]["schema"]
    assert "capsule" in schema["properties"] and "$ref" not in str(schema)  # self-contained
    assert schema["properties"]["capsule"]["properties"]["mass_kg"]["minimum"] > 0  # the bounds came along
    assert tube["jobControlOptions"][0] == "async-execute"

    status = client.execute("simulate", {"spec": ce5}, async_=True)
    location = client.response_headers["Location"]
    assert status["status"] == "accepted" and location == f"/ogc/jobs/{status['jobID']}"
    job_id = status["jobID"]
    deadline = time.monotonic() + 120
    seen = []
    while True:
        info = client._request(path=f"jobs/{job_id}")  # OWSLib 0.3x has no job-status helper
        seen.append(info["status"])
        if info["status"] in ("successful", "failed", "dismissed"):
            break
        assert time.monotonic() < deadline, seen
        time.sleep(0.2)
    assert info["status"] == "successful", (info, stack.logs())
    assert info["progress"] == 100 and set(seen) <= {"accepted", "running", "successful"}
    assert any(link["rel"].endswith("/results") for link in info["links"])
    results = client._request(path=f"jobs/{job_id}/results")
    assert results["result"]["mediaType"] == "application/geo+json"
    check_feature_collection(results["result"]["value"], ce5["deployment"]["longitude_deg"],
                             ce5["deployment"]["latitude_deg"])  # fmt: skip
    # The same job under /api/v1, with the same id.
    with stack.client() as http:
        assert http.get(f"/api/v1/jobs/{job_id}").json()["status"] == "succeeded"
        listed = client._request(path="jobs")["jobs"]
        assert [j["jobID"] for j in listed] == [job_id]

        # Dismiss: a long job is cancelled and reads as dismissed; its results are not there.
        long = client.execute("montecarlo", {"spec": {**ce5, "job": {"n": 20000}}}, async_=True)
        dismissed = client._request(method="DELETE", path=f"jobs/{long['jobID']}")
        assert dismissed["status"] == "dismissed"
        assert http.get(f"/api/v1/jobs/{long['jobID']}").json()["status"] == "cancelled"
        res = http.get(f"/ogc/jobs/{long['jobID']}/results")
        assert res.status_code == 409 and res.headers["content-type"] == "application/problem+json"
        missing = http.get("/ogc/jobs/00000000-0000-4000-8000-000000000000")
        assert missing.status_code == 404 and missing.json()["type"].endswith("/no-such-job")
        assert http.get("/ogc/processes/nope").json()["type"].endswith("/no-such-process")
        bad = {**ce5, "capsule": {**ce5["capsule"], "mass_kg": -1}}
        res = http.post("/ogc/processes/tube/execution", json={"inputs": {"spec": bad}})
        assert res.status_code == 422 and res.json()["detail"][0]["loc"][:5] == ["body", "inputs", "spec", "capsule",
                                                                                 "mass_kg"]  # fmt: skip
        unauth = httpx.post(f"{api}/ogc/processes/simulate/execution", json={"inputs": {"spec": ce5}})
        assert unauth.status_code == 401
