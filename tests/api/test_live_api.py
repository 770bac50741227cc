"""Zones and tracked states through the API: accepted and resolved once, or a 422 naming the field."""

from __future__ import annotations

import copy
from typing import Any

import pytest
from api_support import AUTH, TRACKED_STATE
from fastapi.testclient import TestClient

SQUARE = [[111.60, 42.00], [111.62, 42.00], [111.62, 42.02], [111.60, 42.02], [111.60, 42.00]]
BOWTIE = [[111.60, 42.00], [111.62, 42.02], [111.62, 42.00], [111.60, 42.02], [111.60, 42.00]]


def zone(name: str, ring: list[list[float]]) -> dict[str, Any]:
    return {"type": "Feature", "properties": {"name": name}, "geometry": {"type": "Polygon", "coordinates": [ring]}}


def body(ce5: dict[str, Any], state: Any = None, job: Any = None) -> dict[str, Any]:
    spec = copy.deepcopy(ce5)
    if state is not None:
        spec["state"] = state
    if job is not None:
        spec["job"] = job
    return {"kind": "tube", "spec": spec}


def locs(res: Any) -> list[list[Any]]:
    assert res.status_code == 422, (res.status_code, res.text)
    return [d["loc"] for d in res.json()["detail"]]


def test_a_self_intersecting_zone_is_named(client: TestClient, ce5: dict[str, Any]) -> None:
    zones = {"type": "FeatureCollection", "features": [zone(f"z{i}", SQUARE) for i in range(3)] + [zone("x", BOWTIE)]}
    res = client.post("/api/v1/jobs", json=body(ce5, job={"zones": zones}), headers=AUTH)
    assert ["body", "spec", "job", "zones", "features", 3, "geometry"] in locs(res)
    assert client.get("/api/v1/jobs").json()["count"] == 0


@pytest.mark.parametrize(
    ("change", "loc"),
    [
        ({"altitude_m": 500.0}, ["state", "altitude_m"]),
        ({"altitude_m": 12_000.0}, ["state", "altitude_m"]),
        ({"stage": "reserve"}, ["state", "stage"]),
        ({"velocity_enu_mps": [1.0, 2.0]}, ["state", "velocity_enu_mps"]),
    ],
)
def test_bad_states_are_named(client: TestClient, ce5: dict[str, Any], change: dict[str, Any], loc: list[Any]) -> None:
    res = client.post("/api/v1/jobs", json=body(ce5, state={**TRACKED_STATE, **change}), headers=AUTH)
    assert ["body", "spec", *loc] in locs(res)
    assert client.get("/api/v1/jobs").json()["count"] == 0


def test_a_tube_from_a_state_with_zones_is_resolved_once(client: TestClient, ce5: dict[str, Any]) -> None:
    zones = {"type": "FeatureCollection", "features": [zone("village", SQUARE)]}
    job = {"population": 10, "generations": 2, "n": 100, "zones": zones}
    est = client.post("/api/v1/jobs/estimate", json=body(ce5, state=TRACKED_STATE, job=job), headers=AUTH)
    assert est.status_code == 200, est.text
    settings = est.json()["settings"]
    assert settings["altitudes_m"] == [3000.0, 1000.0]  # below the state only
    assert "state_east_m" in settings["parameters"] and "deployment_altitude_m" not in settings["parameters"]
    assert settings["zones"]["features"][0]["properties"]["name"] == "village"
    res = client.post("/api/v1/jobs", json=body(ce5, state=TRACKED_STATE, job=job), headers=AUTH)
    assert res.status_code == 202, res.text
