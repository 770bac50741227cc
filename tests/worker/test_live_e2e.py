"""Issue 14 through the service: a tube from a tracked state with hazard zones, and a Monte Carlo
job with zones, over HTTP with real Redis and a real Celery worker process."""

from __future__ import annotations

from typing import Any

import pytest
from geojson_checks import check_feature_collection
from service_stack import Stack, wait_job

pytestmark = pytest.mark.timeout(300)

# Around CE-5's landing area (origin 111.53 E, 42.07 N; the nominal lands some km east of it).
VILLAGE = [[111.50, 42.00], [111.80, 42.00], [111.80, 42.20], [111.50, 42.20], [111.50, 42.00]]
FAR = [[110.50, 41.50], [110.52, 41.50], [110.52, 41.52], [110.50, 41.52], [110.50, 41.50]]
ZONES = {
    "type": "FeatureCollection",
    "features": [
        {"type": "Feature", "properties": {"name": n}, "geometry": {"type": "Polygon", "coordinates": [r]}}
        for n, r in (("landing area", VILLAGE), ("far lake", FAR))
    ],
}


def nominal_state(ce5: dict[str, Any], altitude_m: float) -> dict[str, Any]:
    from app.engine import Case, simulate
    from app.engine.geo import enu_to_lonlat

    case = Case.from_dict(ce5)
    tr = simulate(case)
    i = int((tr.altitude_m > altitude_m).sum())
    lon, lat = enu_to_lonlat(case, tr.east_m[i], tr.north_m[i])
    return {
        "time_s": float(tr.time_s[i]),
        "latitude_deg": float(lat),
        "longitude_deg": float(lon),
        "altitude_m": float(tr.altitude_m[i]),
        "velocity_enu_mps": [float(tr.v_east_mps[i]), float(tr.v_north_mps[i]), float(tr.v_up_mps[i])],
        "stage": "main",
        "time_in_stage_s": float(tr.time_s[i]) - 20.0,
        "half_widths": {"position_m": 50.0, "velocity_mps": 1.0},
    }


def test_a_tracked_tube_with_zones_and_a_montecarlo_with_zones(
    make_stack: Any, redis_url: str, ce5: dict[str, Any]
) -> None:
    stack: Stack = make_stack(None, redis_url)
    stack.start_worker(concurrency=1, label="a")
    stack.start_api()
    lon0, lat0 = ce5["deployment"]["longitude_deg"], ce5["deployment"]["latitude_deg"]
    tube_spec = {**ce5, "state": nominal_state(ce5, 5000.0),
                 "job": {"population": 10, "generations": 2, "n": 300, "seed": 2, "zones": ZONES}}  # fmt: skip
    mc_spec = {**ce5, "job": {"n": 300, "seed": 3, "altitudes_m": [5000], "zones": ZONES}}
    with stack.client() as client:
        ids = {}
        for kind, spec in (("tube", tube_spec), ("montecarlo", mc_spec)):
            res = client.post("/api/v1/jobs", json={"kind": kind, "spec": spec})
            assert res.status_code == 202, res.text
            ids[kind] = res.json()["id"]
        for kind, job_id in ids.items():
            done = wait_job(client, job_id, timeout_s=240)
            assert done.job["status"] == "succeeded", (kind, done.job, stack.logs())
        tube = client.get(f"/api/v1/jobs/{ids['tube']}/result").json()
        mc = client.get(f"/api/v1/jobs/{ids['montecarlo']}/result").json()
    from app.schemas.results import RESULT_MODELS

    for fc, kind in ((tube, "tube"), (mc, "montecarlo")):
        check_feature_collection(fc, lon0, lat0, max_offset_deg=2.0)
        RESULT_MODELS[kind].model_validate(fc)  # the documented result models hold the new features
    by_kind: dict[str, list[dict[str, Any]]] = {}
    for f in tube["features"]:
        by_kind.setdefault(f["properties"]["kind"], []).append(f["properties"])
    # Rings only below the state, each with its crossing-time window; later rings come later.
    rings = sorted(by_kind["ring"], key=lambda p: -p["altitude_m"])
    assert [r["altitude_m"] for r in rings] == [3000.0, 1000.0]
    for r in rings:
        assert r["time_earliest_s"] <= r["time_nominal_s"] <= r["time_latest_s"]
        assert r["time_n_samples"] == 300
    assert rings[0]["time_latest_s"] < rings[1]["time_earliest_s"]
    assert by_kind["landing"][0]["time_nominal_s"] == rings[1]["time_nominal_s"]
    assert sorted({p["level"] for p in by_kind["probability"]}) == [0.5, 0.95, 0.997]
    zones = {p["name"]: p for p in by_kind["zone"]}
    assert zones["landing area"]["reachable"] is True and zones["landing area"]["probability"] == 1.0
    assert zones["far lake"]["reachable"] is False and zones["far lake"]["closest_m"] > 50_000
    mc_zones = {f["properties"]["name"]: f["properties"] for f in mc["features"] if f["properties"]["kind"] == "zone"}
    assert mc_zones["landing area"]["n_samples"] == 300 and mc_zones["landing area"]["reachable"] is None
    assert any(f["properties"]["kind"] == "probability" for f in mc["features"])


def test_a_track_follows_the_descent_and_a_newer_state_supersedes(
    make_stack: Any, redis_url: str, ce5: dict[str, Any]
) -> None:
    stack: Stack = make_stack(None, redis_url)
    stack.start_worker(concurrency=1, label="a")
    stack.start_api()
    spec = {**ce5, "job": {"population": 10, "generations": 2, "n": 200, "seed": 4}}
    with stack.client() as client:
        res = client.post("/api/v1/tracks", json={"spec": spec})
        assert res.status_code == 201, res.text
        track = res.json()["id"]
        jobs = []
        for altitude in (6000.0, 4000.0):
            state = nominal_state(ce5, altitude)
            res = client.post(f"/api/v1/tracks/{track}/states", json={"state": state})
            assert res.status_code == 202, res.text
            jobs.append(res.json()["job"])
        first = wait_job(client, jobs[0], timeout_s=120)
        assert first.job["status"] == "cancelled", first.job  # superseded by the newer state
        done = wait_job(client, jobs[1], timeout_s=240)
        assert done.job["status"] == "succeeded", (done.job, stack.logs())
        doc = client.get(f"/api/v1/tracks/{track}").json()
        assert [j["status"] for j in doc["jobs"]] == ["cancelled", "succeeded"]
        assert doc["latest_tube"]["id"] == jobs[1]
        fc = client.get(doc["latest_tube"]["result"]).json()
        rings = [f["properties"]["altitude_m"] for f in fc["features"] if f["properties"]["kind"] == "ring"]
        assert max(rings) < 4000.0  # rings only below the newest state
