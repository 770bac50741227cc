"""The documented result models (app.schemas.results) hold the results the workers really write,
the job document has a link for every format and for cancel, and a tube's metrics are readable."""

from __future__ import annotations

from typing import Any

import pytest
from api_support import AUTH

from app.preflight import resolve
from app.schemas.results import RESULT_MODELS
from app.spec import Spec
from worker.runners import run_local


def _quiet(_: float, __: str) -> None:
    pass


def _features_by_kind(fc: dict[str, Any]) -> set[str]:
    return {f["properties"]["kind"] for f in fc["features"]}


@pytest.mark.parametrize(
    ("kind", "job", "kinds"),
    [
        ("simulate", {}, {"nominal", "landing"}),
        (
            "montecarlo",
            {"n": 30, "seed": 1, "altitudes_m": [3000]},
            {"montecarlo_cloud", "nominal", "mean", "convex_hull", "concave_hull", "ellipse"},
        ),
        ("sensitivity", {"n": 4, "seed": 1, "altitudes_m": [3000]}, {"sensitivity"}),
    ],
)
def test_real_results_fit_their_documented_model(
    ce5: dict[str, Any], kind: str, job: dict[str, Any], kinds: set[str]
) -> None:
    resolved = resolve(kind, Spec.model_validate({**ce5, "job": job}))
    outcome = run_local(resolved, _quiet)
    model = RESULT_MODELS[kind]
    model.model_validate(outcome.result)  # raises naming the feature and property that differ
    assert _features_by_kind(outcome.result) == kinds
    # The models are not vacuous: another kind's result does not fit.
    others = [m for k, m in RESULT_MODELS.items() if k != kind]
    for other in others:
        with pytest.raises(ValueError):
            other.model_validate(outcome.result)


def test_the_openapi_document_names_a_model_per_kind(make_client: Any) -> None:
    doc = make_client().get("/openapi.json").json()
    media = doc["paths"]["/api/v1/jobs/{job_id}/result"]["get"]["responses"]["200"]["content"]["application/geo+json"]
    refs = {ref["$ref"].rsplit("/", 1)[1] for ref in media["schema"]["oneOf"]}
    assert refs == {m.__name__ for m in RESULT_MODELS.values()}
    schemas = doc["components"]["schemas"]
    ring = schemas["RingProperties"]
    assert {"ring_area_m2", "mc_inside_share", "area_over_mc_hull"} <= set(ring["properties"])
    assert all(ring["properties"][name].get("description") for name in ("mc_inside_share", "n_candidates"))
    for path in ("/api/v1/jobs/{job_id}/metrics", "/api/v1/jobs/{job_id}/deliveries"):
        assert "get" in doc["paths"][path], path


def test_links_name_every_format_and_the_cancel(make_client: Any, ce5: dict[str, Any]) -> None:
    client = make_client()
    job = client.post("/api/v1/jobs", json={"kind": "simulate", "spec": ce5}, headers=AUTH).json()
    links, base = job["links"], f"/api/v1/jobs/{job['id']}"
    assert links["self"] == base and links["result"] == f"{base}/result" and links["events"] == f"{base}/events"
    expected = {
        "geojson": (f"{base}/result", "application/geo+json", "GET"),
        "kml": (f"{base}/result?format=kml", "application/vnd.google-earth.kml+xml", "GET"),
        "csv": (f"{base}/result?format=csv", "text/csv", "GET"),
        "czml": (f"{base}/result?format=czml", "application/json", "GET"),
        "map": (f"{base}/map.html", "text/html", "GET"),
        "metrics": (f"{base}/metrics", "application/json", "GET"),
        "cancel": (base, "application/json", "DELETE"),
    }
    for name, (href, media_type, method) in expected.items():
        link = links[name]
        assert (link["href"], link["type"], link["method"]) == (href, media_type, method), name
        assert link["rel"] and link["title"]
    # Every GET link is a route of this server (409 before a result, never 404/405).
    for name in ("geojson", "kml", "csv", "czml", "map", "metrics", "deliveries"):
        assert client.get(links[name]["href"]).status_code in (200, 409), name
    assert client.request(links["cancel"]["method"], links["cancel"]["href"], headers=AUTH).status_code == 200
    assert job["stage_name"] == "queued" and job["eta_s"] is None


def test_metrics_of_a_finished_job(make_client: Any, ce5: dict[str, Any]) -> None:
    from app.store import JobStore

    client = make_client()
    job_id = client.post("/api/v1/jobs", json={"kind": "simulate", "spec": ce5}, headers=AUTH).json()["id"]
    assert client.get(f"/api/v1/jobs/{job_id}/metrics").status_code == 409
    store: JobStore = client.app.state.store  # type: ignore[attr-defined]
    assert store.claim(job_id, "test", stale_after_s=60, max_attempts=3) is not None
    summary = {"simulations": 41, "altitudes": [{"altitude_m": 3000.0, "ring_area_m2": 1.5e7}]}
    store.succeed(job_id, {"type": "FeatureCollection", "features": []}, summary=summary, simulations_used=41)
    res = client.get(f"/api/v1/jobs/{job_id}/metrics")
    assert res.status_code == 200
    assert res.json() == {"job_id": job_id, "kind": "simulate", "metrics": summary}
