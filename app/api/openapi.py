"""OpenAPI document with request examples built from the real CE-5 case (on the first /openapi.json)."""

from __future__ import annotations

import copy
import logging
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from app.spec import example_jobs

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
            if media is not None and examples:
                media["examples"] = examples
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
