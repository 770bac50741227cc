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
            body = schema["paths"].get("/api/v1/jobs", {}).get("post", {}).get("requestBody", {})
            media = body.get("content", {}).get("application/json")
            examples = job_examples()
            if media is not None and examples:
                media["examples"] = examples
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
