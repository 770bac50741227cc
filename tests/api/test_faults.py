"""B4: job ids that are not UUIDs are a 404 on every job route (on PostgreSQL too, where a NUL byte
in a query parameter is a driver error); B7: the OpenAPI documents the 400 for an unreadable body,
and OPTIONS (and a 405) name every method of the path."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from api_support import AUTH
from fastapi.testclient import TestClient

BAD_IDS = ["%00", "abc%00def", "x", "00000000-0000-4000-8000-00000000000%00", "%FF%FE", "..%2F..", "A" * 300,
           "00000000-0000-4000-8000-00000000000G", "{00000000-0000-4000-8000-000000000000}", "B" * 5000]  # fmt: skip
ROUTES = [
    ("GET", "/api/v1/jobs/{}"),
    ("GET", "/api/v1/jobs/{}/result"),
    ("GET", "/api/v1/jobs/{}/map.html"),
    ("GET", "/api/v1/jobs/{}/events"),
    ("DELETE", "/api/v1/jobs/{}"),
    ("GET", "/ogc/jobs/{}"),
    ("GET", "/ogc/jobs/{}/results"),
    ("DELETE", "/ogc/jobs/{}"),
]


@pytest.fixture(params=["sqlite", "postgres"])
def any_store(request: pytest.FixtureRequest, make_client: Any, tmp_path: Path) -> TestClient:
    if request.param == "postgres":
        return make_client(database_url=request.getfixturevalue("pg_url"))  # type: ignore[no-any-return]
    return make_client()  # type: ignore[no-any-return]


def test_ids_that_are_not_job_ids_are_404_on_every_job_route(any_store: TestClient) -> None:
    for bad in BAD_IDS:
        for method, template in ROUTES:
            res = any_store.request(method, template.format(bad), headers=AUTH)
            assert res.status_code == 404, (method, template, bad, res.status_code, res.text[:200])


def test_the_openapi_documents_the_400_of_an_unreadable_body(client: TestClient) -> None:
    res = client.post("/api/v1/jobs", content=b'{"kind": "\xff"}', headers={**AUTH, "Content-Type": "application/json"})
    assert res.status_code == 400
    paths = client.get("/openapi.json").json()["paths"]
    for path, method in (("/api/v1/jobs", "post"), ("/ogc/processes/{process_id}/execution", "post")):
        assert "400" in paths[path][method]["responses"], path


def test_options_and_405_name_every_method_of_the_path(client: TestClient) -> None:
    expected = {
        "/api/v1/jobs": "GET, POST, OPTIONS",
        "/api/v1/jobs/00000000-0000-4000-8000-000000000000": "GET, DELETE, OPTIONS",
        "/api/v1/jobs/x/result": "GET, OPTIONS",
        "/ogc/jobs/x": "GET, DELETE, OPTIONS",
    }
    for path, allow in expected.items():
        res = client.options(path)
        assert res.status_code == 204 and res.headers["allow"] == allow, (path, res.status_code, res.headers)
    res = client.put("/api/v1/jobs")
    assert res.status_code == 405 and res.headers["allow"] == "GET, POST, OPTIONS"
    assert client.options("/no/such/path").status_code == 404
