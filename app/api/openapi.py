"""OpenAPI document with request examples built from the real CE-5 case (on the first /openapi.json)."""

from __future__ import annotations

import copy
import logging
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from app.config import Settings
from app.spec import PAPER_GENERATIONS, PAPER_POPULATION, Spec, example_jobs

log = logging.getLogger(__name__)


def job_examples() -> dict[str, Any]:
    """One example per job kind, with the built-in case as spec (sources dropped for brevity)."""
    try:
        from app.api.routes.cases import builtin_case

        case = builtin_case("ce5")
    except Exception as exc:  # the docs must render even if the engine cannot load its case
        log.warning("no CE-5 example in the OpenAPI document: %s", exc)
        return {}
    case.pop("sources", None)
    return {
        kind: {
            "summary": summary,
            "value": {"kind": kind, "spec": {**copy.deepcopy(case), **({"job": job} if job else {})}},
        }
        for kind, (summary, job) in example_jobs().items()
    }


def default_tube_cost(settings: Settings) -> dict[str, Any] | None:
    """POST /jobs/estimate of the map form's default: a CE-5 tube job with no job settings (None if it fails)."""
    try:
        from app.api.routes.cases import builtin_case
        from app.engine.reach import TubeSettings
        from app.jobs import preflight
        from app.preflight import estimate

        spec = builtin_case("ce5")
        resolved = preflight("tube", Spec.model_validate(spec), settings)
        paper = TubeSettings.from_job(resolved.case, {"population": PAPER_POPULATION, "generations": PAPER_GENERATIONS})
        return {**estimate(resolved, settings.worker_concurrency), "paper_simulations": paper.max_simulations}
    except Exception as exc:  # the docs must render even if the engine cannot run here
        log.warning("no default tube cost in the OpenAPI document: %s", exc)
        return None


def describe_default_tube(schema: dict[str, Any], cost: dict[str, Any]) -> None:
    """Say in POST /jobs and POST /jobs/estimate what the default tube job costs on this server."""
    text = (
        f"\n\nA tube job with no job settings (what the map's form submits as shown) runs the "
        f"{cost['method']} method within the default budget of {cost['budget']:,} simulations: at most "
        f"{cost['simulations']:,} simulations, about {cost['estimated_s']:.0f} s on this server "
        f"({cost['rate_descents_per_s']:.0f} CE-5 descents per second per worker process, measured here, "
        f"{cost['worker_processes']} worker processes). The paper's run (job.population {PAPER_POPULATION}, "
        f"job.generations {PAPER_GENERATIONS}) is up to {cost['paper_simulations']:,} simulations. "
        "POST /api/v1/jobs/estimate gives any job's cost before it is submitted."
    )
    for path in ("/api/v1/jobs", "/api/v1/jobs/estimate"):
        operation = schema.get("paths", {}).get(path, {}).get("post")
        if isinstance(operation, dict):
            operation["description"] = str(operation.get("description") or operation.get("summary") or "") + text


UNREADABLE_BODY = {
    "description": "the body could not be read (not UTF-8 JSON); a body that is JSON but invalid is a 422",
    "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Message"}}},
}


def document_unreadable_bodies(schema: dict[str, Any]) -> None:
    """Add the 400 that FastAPI answers for an unreadable body to every operation that takes one."""
    for operations in schema.get("paths", {}).values():
        for operation in operations.values():
            if isinstance(operation, dict) and "requestBody" in operation:
                operation.setdefault("responses", {}).setdefault("400", UNREADABLE_BODY)


def document_results(schema: dict[str, Any]) -> None:
    """Models of every job kind's result (``app.schemas.results``) on GET /jobs/{id}/result."""
    from pydantic.json_schema import models_json_schema

    from app.schemas.results import RESULT_MODELS

    _, definitions = models_json_schema(
        [(model, "serialization") for model in RESULT_MODELS.values()], ref_template="#/components/schemas/{model}"
    )
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    for name, definition in definitions.get("$defs", {}).items():
        components.setdefault(name, definition)
    one_of = {"oneOf": [{"$ref": f"#/components/schemas/{model.__name__}"} for model in RESULT_MODELS.values()]}
    result = schema["paths"].get("/api/v1/jobs/{job_id}/result", {}).get("get", {})
    media = result.get("responses", {}).get("200", {}).get("content", {}).get("application/geo+json")
    if media is not None:
        media["schema"] = one_of
        kinds = ", ".join(f"{kind}: {model.__name__}" for kind, model in RESULT_MODELS.items())
        response = result["responses"]["200"]
        response["description"] = f"{response.get('description', '')}; GeoJSON: one model per job kind ({kinds})"


def install(app: FastAPI) -> None:
    """Replace ``app.openapi`` by a cached builder that adds the POST /jobs examples."""

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = get_openapi(
                title=app.title,
                version=app.version,
                description=app.description,
                routes=app.routes,
                tags=app.openapi_tags,
            )
            document_unreadable_bodies(schema)
            document_results(schema)
            body = schema["paths"].get("/api/v1/jobs", {}).get("post", {}).get("requestBody", {})
            media = body.get("content", {}).get("application/json")
            examples = job_examples()
            cost = default_tube_cost(app.state.settings)
            if cost is not None:
                describe_default_tube(schema, cost)
                if "tube" in examples:
                    case = {k: v for k, v in examples["tube"]["value"]["spec"].items() if k != "job"}
                    examples["tube_default"] = {
                        "summary": f"The default tube ({cost['simulations']:,} simulations, about "
                        f"{cost['estimated_s']:.0f} s here)",
                        "value": {"kind": "tube", "spec": case},
                    }
            if media is not None and examples:
                media["examples"] = examples
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
