"""The OGC API - Processes (Part 1: Core 1.0) view of the job service: documents, not routes.

One process per job kind; a job is the same record as under /api/v1 (the same id), seen through
the standard's vocabulary: statusInfo, the status values accepted / running / successful / failed
/ dismissed, exceptions as RFC 7807 problem documents with the standard's type URIs.
"""

from __future__ import annotations

import copy
from typing import Any

from app.store import JobRecord

OGC_PREFIX = "/ogc"
CONF = "http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/"
CONFORMS_TO = [CONF + name for name in ("core", "ogc-process-description", "json", "oas30", "job-list", "dismiss")]
EXCEPTION = "http://www.opengis.net/def/exceptions/ogcapi-processes-1/1.0/"
REL = "http://www.opengis.net/def/rel/ogc/1.0/"
OPENAPI_TYPE = "application/vnd.oai.openapi+json;version=3.0"

STATUS = {
    "queued": "accepted",
    "running": "running",
    "succeeded": "successful",
    "failed": "failed",
    "cancelled": "dismissed",
}
"""Job status -> the standard's statusCode."""
FROM_STATUS = {ogc: ours for ours, ogc in STATUS.items()}

PROCESSES: dict[str, tuple[str, str]] = {
    "simulate": ("Nominal descent", "The nominal descent of the case: its track and landing point."),
    "montecarlo": ("Monte Carlo target shooting", "Clouds, hulls, ellipses and CEP per altitude."),
    "sensitivity": ("Sobol' sensitivity", "First-order and total Sobol' indices of the landing displacement."),
    "tube": ("Reachable tube", "For each altitude, the boundary of every position the capsule can reach."),
}
VERSION = "1.0.0"


def link(href: str, rel: str, type_: str = "application/json", title: str | None = None) -> dict[str, str]:
    out = {"href": href, "rel": rel, "type": type_}
    if title:
        out["title"] = title
    return out


def landing_page(base: str) -> dict[str, Any]:
    return {
        "title": "Reachable tubes (OGC API - Processes)",
        "description": "The reachable-tube job service in the shape of OGC API - Processes; the same jobs as /api/v1.",
        "links": [
            link(f"{base}{OGC_PREFIX}", "self"),
            link(f"{base}/openapi.json", "service-desc", OPENAPI_TYPE, "the API definition"),
            link(f"{base}/docs", "service-doc", "text/html", "the API documentation"),
            link(f"{base}{OGC_PREFIX}/conformance", REL + "conformance"),
            link(f"{base}{OGC_PREFIX}/processes", REL + "processes"),
            link(f"{base}{OGC_PREFIX}/jobs", REL + "job-list"),
        ],
    }


def process_summary(process_id: str, base: str) -> dict[str, Any]:
    title, description = PROCESSES[process_id]
    return {
        "id": process_id,
        "title": title,
        "description": description,
        "version": VERSION,
        # Every kind runs on the workers, from seconds (simulate) to an hour (a paper-sized tube):
        # executions are asynchronous only, and a request preferring sync is run async (the standard's rule).
        "jobControlOptions": ["async-execute", "dismiss"],
        "outputTransmission": ["value"],
        "links": [link(f"{base}{OGC_PREFIX}/processes/{process_id}", "self")],
    }


def inline_refs(schema: dict[str, Any]) -> dict[str, Any]:
    """A JSON Schema with its local ``#/$defs/...`` references replaced by their definitions.

    A process description embeds the input's schema, where a reference into the schema's own
    root would no longer resolve.
    """
    defs = schema.get("$defs", {})

    def walk(node: Any, seen: tuple[str, ...]) -> Any:
        if isinstance(node, dict):
            ref = node.get("$ref")
            if isinstance(ref, str) and ref.startswith("#/$defs/"):
                name = ref.removeprefix("#/$defs/")
                if name in seen:  # recursive: leave the reference (there are none today)
                    return node
                target = walk(copy.deepcopy(defs[name]), (*seen, name))
                rest = {k: walk(v, seen) for k, v in node.items() if k != "$ref"}
                return {**target, **rest}
            return {k: walk(v, seen) for k, v in node.items() if k != "$defs"}
        if isinstance(node, list):
            return [walk(v, seen) for v in node]
        return node

    result = walk(schema, ())
    assert isinstance(result, dict)
    return result


def process_description(process_id: str, spec_schema: dict[str, Any], base: str) -> dict[str, Any]:
    return {
        **process_summary(process_id, base),
        "inputs": {
            "spec": {
                "title": "The case, with optional job settings",
                "description": "A case as GET /api/v1/cases/ce5 returns it, optionally with a `job` object "
                "(seed, altitudes_m, n, budget, population, generations, parameters).",
                "minOccurs": 1,
                "maxOccurs": 1,
                "schema": inline_refs(spec_schema),
            }
        },
        "outputs": {
            "result": {
                "title": "GeoJSON FeatureCollection",
                "description": "The job's result as GET /api/v1/jobs/{id}/result returns it.",
                "schema": {"type": "object", "contentMediaType": "application/geo+json"},
            }
        },
    }


def _iso(value: Any) -> str | None:
    return value.isoformat().replace("+00:00", "Z") if value is not None else None


def status_info(record: JobRecord, base: str) -> dict[str, Any]:
    """The standard's statusInfo of a job (links absolute under ``base``, as OGC API clients expect)."""
    status = STATUS[record.status]
    links = [
        link(f"{base}{OGC_PREFIX}/jobs/{record.id}", "self"),
        link(f"{base}/api/v1/jobs/{record.id}", "alternate", title="the job under /api/v1"),
        link(f"{base}/api/v1/jobs/{record.id}/events", "monitor", "text/event-stream", "status as server-sent events"),
    ]
    if status == "successful":
        links.append(link(f"{base}{OGC_PREFIX}/jobs/{record.id}/results", REL + "results"))
    message = record.error if status == "failed" else record.stage
    return {
        "type": "process",
        "processID": record.kind,
        "jobID": record.id,
        "status": status,
        "message": message,
        "created": _iso(record.created_at),
        "started": _iso(record.started_at),
        "finished": _iso(record.finished_at),
        "updated": _iso(record.updated_at or record.heartbeat_at or record.created_at),
        "progress": round(100 * min(max(record.progress, 0.0), 1.0)),
        "links": links,
    }


def problem(status: int, kind: str, title: str, detail: str) -> dict[str, Any]:
    """An exception document (RFC 7807) with the standard's exception type where it has one."""
    type_ = EXCEPTION + kind if kind in ("no-such-process", "no-such-job", "result-not-ready") else kind
    return {"type": type_, "title": title, "status": status, "detail": detail}
