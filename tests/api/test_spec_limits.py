"""Every accepted request runs: specs at and just beyond every limit are refused by name or run.

The property test changes one field of the CE-5 spec to a value at, just inside or just outside one
of its limits and posts it as a real job. A refusal must be a 422 that names the field (and, for a
value outside the limit, the limit); an accepted job's stored resolution must fly: its nominal and
the corners of the box it samples go through the engine without an exception.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pytest
from api_support import AUTH
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.preflight import ResolvedJob
from app.spec import LIMITS, Limit
from worker.runners import run_local

# Fields a tube's job object sets (the others are set in a Monte Carlo job, which samples the box).
TUBE_FIELDS = ("job.population", "job.generations", "job.n_angles", "job.mc_seed", "job.budget")
TUBE_JOB = {"altitudes_m": [3000], "population": 10, "generations": 1, "n": 0}
# A tracked state (issue 14) for the state.* fields: CE-5 under its main canopy at 5 km.
STATE = {"time_s": 150.0, "latitude_deg": 42.08, "longitude_deg": 111.55, "altitude_m": 5000.0,
         "velocity_enu_mps": [8.0, 3.0, -9.5], "stage": "main", "time_in_stage_s": 130.0,
         "half_widths": {"position_m": 50.0, "velocity_mps": 1.0}}  # fmt: skip
FIELDS = sorted(k for k in LIMITS if "@" not in k)


def locs(res: Any) -> list[list[Any]]:
    assert res.status_code == 422, (res.status_code, res.text)
    return [d["loc"] for d in res.json()["detail"]]


def test_the_issues_examples_are_refused_naming_field_and_limit(client: TestClient, ce5: dict[str, Any]) -> None:
    tiny = copy.deepcopy(ce5)
    tiny["capsule"]["inertia_kgm2"] = [5e-324, 5e-324, 5e-324]
    for stage in tiny["stages"]:
        stage["riser_length_m"] = 5e-324
    light = copy.deepcopy(ce5)
    light["capsule"]["mass_kg"] = 1e-320
    for kind, spec, expected, limit in [
        ("simulate", tiny, ["body", "spec", "capsule", "inertia_kgm2", 0], "[0.001, 1e+06] kg m2"),
        ("simulate", tiny, ["body", "spec", "stages", 1, "riser_length_m"], "[0.1, 500] m"),
        ("simulate", light, ["body", "spec", "capsule", "mass_kg"], "[1, 20000] kg"),
        ("montecarlo", {**ce5, "job": {"n": 0}}, ["body", "spec", "job", "n"], "[1, 10000000] runs"),
    ]:
        res = client.post("/api/v1/jobs", json={"kind": kind, "spec": spec}, headers=AUTH)
        detail = res.json()["detail"]
        assert expected in locs(res), detail
        assert any(d["loc"] == expected and limit in d["msg"] for d in detail), detail
    res = client.post("/api/v1/jobs", json={"kind": "simulate", "spec": tiny}, headers=AUTH)
    assert len(locs(res)) == 5  # three moments and two risers, all in one answer
    assert client.get("/api/v1/jobs").json()["count"] == 0


def _set(spec: dict[str, Any], path: str, value: Any) -> tuple[str | int, ...]:
    """Set one field (the first list item for "[]", the main stage for stages[]); returns its loc."""
    if path == "stages[].trigger.value_m":  # the main stage by altitude instead of time
        main = len(spec["stages"]) - 1
        spec["stages"][main]["trigger"] = {"kind": "altitude", "value_m": value}
        return ("stages", main, "trigger", "altitude", "value_m")
    if path.startswith("atmosphere.") and path != "atmosphere.density_scale":
        spec["atmosphere"] = _standard_profile()  # a field of the day's table: the standard written as one
    node: Any = spec
    loc: list[str | int] = []
    parts = path.split(".")
    for part in parts[:-1]:
        if part.endswith("[]"):
            key, index = part[:-2], (len(spec[part[:-2]]) - 1 if part == "stages[]" else 0)
            node, loc = node[key][index], [*loc, key, index]
        else:
            node = node.setdefault(part, {})
            loc.append(part)
    last = parts[-1]
    if last.endswith("[]"):
        node[last[:-2]] = list(node[last[:-2]])
        node[last[:-2]][0] = value
        return (*loc, last[:-2], 0)
    node[last] = value
    return (*loc, last)


def _standard_profile() -> dict[str, Any]:
    """USSA76 as a day's profile (`atmosphere.model: profile`) from below the ground to above the deployment."""
    from app.engine.atmosphere import standard_atmosphere

    z = np.arange(-500.0, 30_001.0, 500.0)
    t, p, rho = standard_atmosphere(z)
    return {
        "model": "profile",
        "altitudes_m": z.tolist(),
        "density_kg_m3": rho.tolist(),
        "temperature_k": t.tolist(),
        "pressure_pa": p.tolist(),
    }


def _names(actual: list[Any], expected: tuple[str | int, ...]) -> bool:
    """Whether a 422's loc is the field's: the same path, give or take a union's tag (`time`)."""
    rest = iter(actual)
    return actual[-1:] == list(expected[-1:]) and all(part in rest for part in expected)


def _edge(lim: Limit, where: str, integer: bool) -> float | int:
    low = lim.low if lim.low is not None else -1e9
    high = lim.high if lim.high is not None else low + 1e6
    if integer:
        return {"low": int(low), "high": int(high), "below": int(low) - 1, "above": int(high) + 1}.get(
            where, (int(low) + int(high)) // 2
        )
    return {
        "low": low if not lim.low_exclusive else math.nextafter(low, math.inf),
        "high": high,
        "below": low if lim.low_exclusive else math.nextafter(low, -math.inf),
        "above": math.nextafter(high, math.inf),
    }.get(where, low + (high - low) * 0.37)


def _fly(resolved: ResolvedJob) -> None:
    """The nominal and every axis extreme of the sampled box through the engine (a short flight)."""
    case = resolved.case
    # Two seconds of flight from the start: deployment, or a tracked state's time.
    start_s = case.state.time_s or 0.0 if case.state is not None else 0.0
    end_s = start_s + 2.0
    short = case.model_copy(update={"integrator": case.integrator.model_copy(update={"max_time_s": end_s})})
    varied = getattr(resolved.settings, "parameters", ())
    rows = [np.zeros(len(case.uncertainty))]
    for i, p in enumerate(case.uncertainty):
        if p.name in varied:
            for sign in (-1.0, 1.0):
                u = np.zeros(len(case.uncertainty))
                u[i] = sign * p.half_width
                rows.append(u)
    res = short.simulate_batch(np.array(rows), [case.ground_altitude_m])
    assert len(res.failed) == len(rows)


@settings(max_examples=60, deadline=None, database=None, suppress_health_check=list(HealthCheck))
@given(path=st.sampled_from(FIELDS), where=st.sampled_from(["low", "high", "below", "above", "inside"]))
def test_specs_at_every_limit_are_refused_by_name_or_run(
    make_client: Any, ce5: dict[str, Any], path: str, where: str
) -> None:
    client = _client(make_client)
    lim = LIMITS[path]
    integer = (path.startswith("job.") and path not in ("job.altitudes_m[]",)) or path == "spec_version"
    value = _edge(lim, where, integer)
    spec = copy.deepcopy(ce5)
    kind = "tube" if path in TUBE_FIELDS else "montecarlo"
    spec["job"] = dict(TUBE_JOB) if kind == "tube" else {"n": 2}
    if path == "job.altitudes_m[]":
        spec["job"]["altitudes_m"] = [3000]
    if path.startswith("state."):
        spec["state"] = copy.deepcopy(STATE)
    loc = _set(spec, path, value)
    res = client.post("/api/v1/jobs", json={"kind": kind, "spec": spec}, headers=AUTH)
    assert res.status_code in (202, 422), (path, value, res.status_code, res.text)
    outside = not lim.contains(float(value))
    if res.status_code == 422:
        detail = res.json()["detail"]
        assert all(d["loc"][:2] == ["body", "spec"] and d["msg"] for d in detail), detail
        if outside:
            named = [d for d in detail if _names(d["loc"][2:], loc)]
            assert named, (path, value, detail)
            assert any(lim.describe() in d["msg"] for d in named), (path, value, named)
        return
    assert not outside, f"{path} = {value!r} is outside {lim.describe()} but was accepted"
    record = client.app.state.store.get_job(res.json()["id"])  # type: ignore[attr-defined]
    _fly(ResolvedJob.from_stored(record.spec))


_clients: dict[int, TestClient] = {}


def _client(make_client: Any) -> TestClient:
    # One app for the examples of a run (the factory is per test; hypothesis calls the body many times).
    key = id(make_client)
    if key not in _clients:
        _clients.clear()
        _clients[key] = make_client(max_budget=2_000_000)
    return _clients[key]


def test_an_accepted_simulate_job_at_the_limits_runs(client: TestClient, ce5: dict[str, Any]) -> None:
    """The issue's IndexError: a simulate job whose descent fails at once still yields a result."""
    spec = copy.deepcopy(ce5)
    spec["integrator"]["max_time_s"] = 1.0  # stops after one second: not a landing
    res = client.post("/api/v1/jobs", json={"kind": "simulate", "spec": spec}, headers=AUTH)
    assert res.status_code == 202, res.text
    record = client.app.state.store.get_job(res.json()["id"])  # type: ignore[attr-defined]
    outcome = run_local(ResolvedJob.from_stored(record.spec), lambda f, s: None)
    assert outcome.summary["status"] == "timeout" and outcome.result["type"] == "FeatureCollection"


@pytest.mark.parametrize("kind", ["simulate", "montecarlo", "sensitivity", "tube"])
def test_the_estimate_is_the_resolution_and_queues_nothing(client: TestClient, ce5: dict[str, Any], kind: str) -> None:
    job = {"simulate": {}, "montecarlo": {"n": 100}, "sensitivity": {"n": 16}, "tube": TUBE_JOB}[kind]
    body = {"kind": kind, "spec": {**ce5, "job": job}}
    res = client.post("/api/v1/jobs/estimate", json=body, headers=AUTH)
    assert res.status_code == 200, res.text
    est = res.json()
    expected = {"simulate": 1, "montecarlo": 101, "sensitivity": 16 * 12 + 1}.get(kind)
    if expected is not None:
        assert est["simulations"] == expected
    else:
        assert est["simulations"] == est["settings"]["population"] * 2 * 8 + 2 and est["method"] == "moead"
    assert est["kind"] == kind and est["settings"]["kind"] == kind and est["budget"] == 2_000_000
    assert est["rate_descents_per_s"] > 0
    seconds = est["simulations"] / est["rate_descents_per_s"]
    if kind == "tube":  # the optimiser's own work per evaluation, measured on a cost-free map
        assert 0 < est["optimiser_s_per_evaluation"] < 0.05
        evaluations = est["settings"]["population"] * (est["settings"]["generations"] + 1) * 8
        seconds += evaluations * est["optimiser_s_per_evaluation"]
    assert est["estimated_s"] == pytest.approx(seconds / est["worker_processes"], rel=0.01, abs=1e-3)
    assert client.get("/api/v1/jobs").json()["count"] == 0
    bad = client.post("/api/v1/jobs/estimate", json={"kind": "montecarlo", "spec": {**ce5, "job": {"n": 0}}})
    assert ["body", "spec", "job", "n"] in locs(bad)
