"""Bad input gets a 4xx naming the problem, never a 500, and never leaves a job behind."""

from __future__ import annotations

import copy
from typing import Any

import pytest
from api_support import AUTH
from fastapi.testclient import TestClient


def changed(spec: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    """A deep copy of spec with the dotted path (list indices as numbers) set to value."""
    out = copy.deepcopy(spec)
    node: Any = out
    keys = [int(k) if k.isdigit() else k for k in path.split(".")]
    for key in keys[:-1]:
        node = node[key]
    node[keys[-1]] = value
    return out


def locs(res: Any) -> list[list[Any]]:
    assert res.status_code == 422, (res.status_code, res.text)
    detail = res.json()["detail"]
    assert all(isinstance(d["msg"], str) and d["msg"] for d in detail)
    return [d["loc"] for d in detail]


def assert_no_jobs(client: TestClient) -> None:
    assert client.get("/api/v1/jobs").json()["count"] == 0


@pytest.mark.parametrize(
    ("path", "value", "expected_loc"),
    [
        ("capsule.mass_kg", "300", ["body", "spec", "capsule", "mass_kg"]),  # wrong type, no coercion
        ("capsule.mass_kg", True, ["body", "spec", "capsule", "mass_kg"]),
        ("capsule.mass_kg", -5, ["body", "spec", "capsule", "mass_kg"]),
        ("capsule.inertia_kgm2", [1, 2], ["body", "spec", "capsule", "inertia_kgm2"]),
        ("stages.1.porosity", 0.9, ["body", "spec", "stages", 1, "porosity"]),
        ("stages.0.drag_area_m2", 0, ["body", "spec", "stages", 0, "drag_area_m2"]),
        ("deployment.latitude_deg", 95, ["body", "spec", "deployment", "latitude_deg"]),
        ("deployment.speed_mps", 5000, ["body", "spec", "deployment", "speed_mps"]),
        ("atmosphere.density_scale", 0, ["body", "spec", "atmosphere", "density_scale"]),
        ("atmosphere.model", "mars", ["body", "spec", "atmosphere", "model"]),
        ("wind.speed_mps.2", 400, ["body", "spec", "wind", "speed_mps", 2]),
        ("uncertainty.0.name", "gravity_pct", ["body", "spec", "uncertainty", 0, "name"]),
        ("uncertainty.0.distribution", "cauchy", ["body", "spec", "uncertainty", 0, "distribution"]),
        ("integrator.rtol", 0.5, ["body", "spec", "integrator", "rtol"]),
        ("ground_altitude_m", 20000, ["body", "spec", "ground_altitude_m"]),
    ],
)
def test_out_of_range_or_mistyped_fields_are_named(
    client: TestClient, ce5: dict[str, Any], path: str, value: Any, expected_loc: list[Any]
) -> None:
    res = client.post("/api/v1/jobs", json={"kind": "simulate", "spec": changed(ce5, path, value)}, headers=AUTH)
    assert expected_loc in locs(res)
    assert_no_jobs(client)


@pytest.mark.parametrize(
    ("path", "value", "expected_loc"),
    [
        # Rules that need the whole case come from the engine's CaseError, located the same way.
        ("deployment.altitude_m", 800, ["body", "spec", "deployment", "altitude_m"]),
        (
            "stages.1.trigger",
            {"kind": "altitude", "value_m": 20000},
            ["body", "spec", "stages", 1, "trigger", "value_m"],
        ),
        ("stages.0.trigger", {"kind": "time", "value_s": 5}, ["body", "spec", "stages", 0, "trigger"]),
        ("wind.altitudes_m", [1000, 900, 3000, 5000, 7000, 9000, 11000, 12000], ["body", "spec", "wind"]),
        ("uncertainty.1.unit", "m/s", ["body", "spec", "uncertainty", 1]),
    ],
)
def test_whole_case_rules_are_named(
    client: TestClient, ce5: dict[str, Any], path: str, value: Any, expected_loc: list[Any]
) -> None:
    res = client.post("/api/v1/jobs", json={"kind": "simulate", "spec": changed(ce5, path, value)}, headers=AUTH)
    found = locs(res)
    assert any(loc[: len(expected_loc)] == expected_loc for loc in found), found
    assert_no_jobs(client)


def test_unknown_fields_are_refused_at_every_level(client: TestClient, ce5: dict[str, Any]) -> None:
    for where, body in [
        (["body", "colour"], {"kind": "simulate", "spec": ce5, "colour": "red"}),
        (["body", "spec", "parachute"], {"kind": "simulate", "spec": {**ce5, "parachute": {}}}),
        (["body", "spec", "capsule", "mass_lb"], {"kind": "simulate", "spec": changed(ce5, "capsule.mass_lb", 600)}),
        (["body", "spec", "job", "turbo"], {"kind": "simulate", "spec": {**ce5, "job": {"turbo": True}}}),
    ]:
        res = client.post("/api/v1/jobs", json=body, headers=AUTH)
        assert where in locs(res), res.json()
        assert res.json()["detail"][0]["type"] == "extra_forbidden"
    assert_no_jobs(client)


def test_unknown_kind_and_missing_spec(client: TestClient, ce5: dict[str, Any]) -> None:
    assert ["body", "kind"] in locs(client.post("/api/v1/jobs", json={"kind": "fly", "spec": ce5}, headers=AUTH))
    assert ["body", "spec"] in locs(client.post("/api/v1/jobs", json={"kind": "simulate"}, headers=AUTH))
    assert_no_jobs(client)


@pytest.mark.parametrize(
    "raw",
    [b'{"kind": "simulate", "spec": ', b"not json at all", b"", b'{"kind": "simulate", "spec": {"capsule": NaN}}'],
)
def test_malformed_json_is_a_4xx(client: TestClient, raw: bytes) -> None:
    res = client.post("/api/v1/jobs", content=raw, headers={**AUTH, "Content-Type": "application/json"})
    assert 400 <= res.status_code < 500, (res.status_code, res.text)
    assert res.json()["detail"]
    assert_no_jobs(client)


def test_nan_and_infinity_are_refused_by_name(client: TestClient, ce5: dict[str, Any]) -> None:
    text = (
        '{"kind": "simulate", "spec": '
        + __import__("json").dumps(ce5).replace('"mass_kg": 298.0', '"mass_kg": Infinity')
        + "}"
    )
    res = client.post("/api/v1/jobs", content=text, headers={**AUTH, "Content-Type": "application/json"})
    assert ["body", "spec", "capsule", "mass_kg"] in locs(res)


def test_job_settings_are_checked_before_queueing(client: TestClient, ce5: dict[str, Any]) -> None:
    cases = [
        ("sensitivity", {"n": 100}, ["body", "spec", "job", "n"], "power of two"),
        ("montecarlo", {"n": 10**7}, ["body", "spec", "job", "n"], "budget"),
        ("montecarlo", {"altitudes_m": [20000]}, ["body", "spec", "job", "altitudes_m", 0], ""),
        ("montecarlo", {"parameters": ["mass_kg", "mass_kg"]}, ["body", "spec", "job", "parameters"], "repeat"),
        ("tube", {"altitudes_m": [500]}, ["body", "spec", "job", "altitudes_m", 0], ""),
        ("tube", {"population": 2}, ["body", "spec", "job", "population"], ""),
        ("tube", {"population": 1000, "generations": 1000}, ["body", "spec", "job", "population"], "budget"),
        ("montecarlo", {"seed": -1}, ["body", "spec", "job", "seed"], ""),
    ]
    for kind, job, loc, word in cases:
        res = client.post("/api/v1/jobs", json={"kind": kind, "spec": {**ce5, "job": job}}, headers=AUTH)
        found = locs(res)
        assert any(f[: len(loc)] == loc for f in found), (kind, job, res.json())
        assert word in res.text, res.text
    assert_no_jobs(client)


def test_a_budget_above_the_server_cap_is_refused(make_client: Any, ce5: dict[str, Any]) -> None:
    client = make_client(max_budget=1000)
    res = client.post(
        "/api/v1/jobs", json={"kind": "montecarlo", "spec": {**ce5, "job": {"budget": 5000}}}, headers=AUTH
    )
    assert ["body", "spec", "job", "budget"] in locs(res)
    assert "1000" in res.text
    # Within the cap, but the default run of 2000 samples does not fit into it either.
    res = client.post("/api/v1/jobs", json={"kind": "montecarlo", "spec": ce5}, headers=AUTH)
    assert ["body", "spec", "job", "n"] in locs(res)
    res = client.post("/api/v1/jobs", json={"kind": "montecarlo", "spec": {**ce5, "job": {"n": 999}}}, headers=AUTH)
    assert res.status_code == 202, res.text
    assert res.json()["budget"] == 1000


def test_unknown_job_id_is_404_everywhere(client: TestClient) -> None:
    for method, url in [
        ("GET", "/api/v1/jobs/no-such-job"),
        ("GET", "/api/v1/jobs/no-such-job/result"),
        ("DELETE", "/api/v1/jobs/no-such-job"),
    ]:
        res = client.request(method, url, headers=AUTH)
        assert res.status_code == 404, (method, url, res.text)
        assert "no-such-job" in res.json()["detail"]


def test_a_broken_result_format_is_named(client: TestClient, ce5: dict[str, Any]) -> None:
    job_id = client.post("/api/v1/jobs", json={"kind": "simulate", "spec": ce5}, headers=AUTH).json()["id"]
    res = client.get(f"/api/v1/jobs/{job_id}/result", params={"format": "shapefile"})
    assert ["query", "format"] in locs(res)
    res = client.get("/api/v1/jobs", params={"status": "done"})
    assert ["query", "status"] in locs(res)
    res = client.get("/api/v1/jobs", params={"limit": 0})
    assert ["query", "limit"] in locs(res)


def test_request_body_size_is_limited(make_client: Any, ce5: dict[str, Any]) -> None:
    client = make_client(max_body_bytes=4096)
    res = client.post("/api/v1/jobs", json={"kind": "simulate", "spec": ce5}, headers=AUTH)
    assert len(__import__("json").dumps(ce5)) > 4096
    assert res.status_code == 413, res.text
    assert_no_jobs(client)
