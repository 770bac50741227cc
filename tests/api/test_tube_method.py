"""The tube's `job.method` and its default job: named in the spec, refused by name, priced before submission."""

from __future__ import annotations

from typing import Any, get_args

import pytest
from api_support import AUTH
from fastapi.testclient import TestClient

from app.engine.reach.faces import additivity_runs, base_nodes
from app.spec import DEFAULT_FACES_BUDGET, DEFAULT_TUBE_METHOD, TUBE_METHODS, TubeMethod


def test_the_method_table_and_the_spec_type_agree() -> None:
    # One table feeds the descriptions and docs; the Literal is what validates: they must name the same.
    assert set(get_args(TubeMethod)) == set(TUBE_METHODS) == {"faces", "moead"}
    assert DEFAULT_TUBE_METHOD == "faces"


def test_an_unknown_method_is_a_422_naming_the_field_and_the_allowed_values(
    client: TestClient, ce5: dict[str, Any]
) -> None:
    for path in ("/api/v1/jobs", "/api/v1/jobs/estimate"):
        res = client.post(path, json={"kind": "tube", "spec": {**ce5, "job": {"method": "exact"}}}, headers=AUTH)
        assert res.status_code == 422, res.text
        detail = [d for d in res.json()["detail"] if d["loc"] == ["body", "spec", "job", "method"]]
        assert detail, res.json()
        assert "'faces'" in detail[0]["msg"] and "'moead'" in detail[0]["msg"], detail
    assert client.get("/api/v1/jobs").json()["count"] == 0


def test_naming_a_moead_field_asks_for_the_paper_method(client: TestClient, ce5: dict[str, Any]) -> None:
    job = {"altitudes_m": [3000], "population": 10, "generations": 1, "n": 0}
    named = client.post(
        "/api/v1/jobs/estimate", json={"kind": "tube", "spec": {**ce5, "job": {**job, "method": "moead"}}}
    )
    unnamed = client.post("/api/v1/jobs/estimate", json={"kind": "tube", "spec": {**ce5, "job": job}})
    assert named.status_code == unnamed.status_code == 200, (named.text, unnamed.text)
    assert named.json()["method"] == unnamed.json()["method"] == "moead"
    assert named.json()["settings"] == unnamed.json()["settings"]
    assert named.json()["settings"]["method"] == "moead"


def test_the_default_tube_job_is_the_faces_method_and_says_its_cost(client: TestClient, ce5: dict[str, Any]) -> None:
    """What the map's form submits as shown (no job settings): the faces method, not the paper's 50-minute run."""
    res = client.post("/api/v1/jobs/estimate", json={"kind": "tube", "spec": ce5})
    assert res.status_code == 200, res.text
    est = res.json()
    assert est["method"] == "faces"
    assert est["budget"] == DEFAULT_FACES_BUDGET  # the job's own budget, not the server cap
    assert est["simulations"] == DEFAULT_FACES_BUDGET and est["simulations_bound"] == "at most"  # may stop earlier
    assert est["settings"]["budget"] == DEFAULT_FACES_BUDGET and est["settings"]["budget_note"].startswith("default")
    assert est["estimated_s"] > 0 and est["rate_descents_per_s"] > 0
    # The paper's run is still there when asked for by its population and generations.
    paper = client.post(
        "/api/v1/jobs/estimate", json={"kind": "tube", "spec": {**ce5, "job": {"population": 200, "generations": 100}}}
    ).json()
    assert (paper["settings"]["population"], paper["settings"]["generations"]) == (200, 100)
    assert paper["simulations"] > 40 * est["simulations"]
    # Submitted, the job carries the budget it runs within.
    job = client.post("/api/v1/jobs", json={"kind": "tube", "spec": ce5}, headers=AUTH)
    assert job.status_code == 202, job.text
    assert job.json()["budget"] == DEFAULT_FACES_BUDGET


def test_the_server_cap_below_the_default_budget_caps_the_default(make_client: Any, ce5: dict[str, Any]) -> None:
    client = make_client(max_budget=5_000)
    est = client.post("/api/v1/jobs/estimate", json={"kind": "tube", "spec": ce5}).json()
    assert est["budget"] == 5_000 and est["simulations"] <= 5_000


def test_the_openapi_says_what_the_default_tube_costs(client: TestClient) -> None:
    doc = client.get("/openapi.json").json()
    for path in ("/api/v1/jobs", "/api/v1/jobs/estimate"):
        text = doc["paths"][path]["post"]["description"]
        assert f"default budget of {DEFAULT_FACES_BUDGET:,} simulations" in text, text
        assert "faces method" in text
        assert " s on this server" in text and "descents per second" in text
    examples = doc["paths"]["/api/v1/jobs"]["post"]["requestBody"]["content"]["application/json"]["examples"]
    assert "job" not in examples["tube_default"]["value"]["spec"]
    assert "simulations" in examples["tube_default"]["summary"]


@pytest.mark.parametrize(
    ("job", "field", "words"),
    [
        ({"tolerance_m": 0.01}, "tolerance_m", "0.1"),
        ({"tolerance_m": 20_000}, "tolerance_m", "10000"),
        ({"method": "faces", "population": 50}, "population", "moead"),
        ({"method": "moead", "tolerance_m": 1.0}, "tolerance_m", "faces"),
        # 2 nominal runs, the additivity check, 256 interior points, the 2,001-run Monte Carlo check and the
        # base mesh of the five meshed parameters (the east offset is swept).
        ({"budget": 500}, "budget", f"at least {2 + additivity_runs(6) + 256 + 2001 + base_nodes(5)}"),
    ],
)
def test_bad_faces_jobs_are_a_422_naming_the_field(
    client: TestClient, ce5: dict[str, Any], job: dict[str, Any], field: str, words: str
) -> None:
    """A setting out of range or of the other method, a budget below the method's minimum: 422, never 202."""
    for path in ("/api/v1/jobs", "/api/v1/jobs/estimate"):
        res = client.post(path, json={"kind": "tube", "spec": {**ce5, "job": job}}, headers=AUTH)
        assert res.status_code == 422, res.text
        detail = [d for d in res.json()["detail"] if d["loc"] == ["body", "spec", "job", field]]
        assert detail and words in detail[0]["msg"], res.json()
    assert client.get("/api/v1/jobs").json()["count"] == 0
