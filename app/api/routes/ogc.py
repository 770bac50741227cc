"""/ogc: OGC API - Processes over the same jobs as /api/v1 (documents built in app.api.ogc)."""

from __future__ import annotations

import hashlib
import json
from typing import Annotated, Any

from fastapi import APIRouter, Body, Header, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse
from pydantic import ValidationError

from app.api import ogc
from app.api.deps import JobId, ReaderDep, ServiceDep, SettingsDep, StoreDep, WriterDep, find_job
from app.api.errors import validation_errors
from app.jobs import JobFinishedError, preflight
from app.spec import CaseError, JobCreate

router = APIRouter(prefix=ogc.OGC_PREFIX, tags=["ogc"])
PROBLEM = "application/problem+json"


def _base(request: Request) -> str:
    """Scheme, host and root path the client used: OGC API links are absolute."""
    return str(request.base_url).rstrip("/")


def _problem(status: int, kind: str, title: str, detail: str) -> JSONResponse:
    return JSONResponse(ogc.problem(status, kind, title, detail), status_code=status, media_type=PROBLEM)


def _no_such_process(process_id: str) -> JSONResponse:
    return _problem(404, "no-such-process", "No such process", f"there is no process {process_id!r}")


def _no_such_job(job_id: str) -> JSONResponse:
    return _problem(404, "no-such-job", "No such job", f"there is no job {job_id!r}")


_PROBLEM_DOC: dict[str, Any] = {"content": {PROBLEM: {"schema": {"type": "object"}}}}


@router.get("", summary="OGC landing page")
async def landing(request: Request, _: ReaderDep) -> dict[str, Any]:
    """Links to the API definition, the conformance classes, the processes and the jobs."""
    return ogc.landing_page(_base(request))


@router.get("/conformance", summary="OGC conformance classes")
async def conformance(_: ReaderDep) -> dict[str, Any]:
    """The conformance classes of OGC API - Processes this server implements."""
    return {"conformsTo": ogc.CONFORMS_TO}


@router.get("/processes", summary="OGC process list")
async def processes(request: Request, _: ReaderDep) -> dict[str, Any]:
    """One process per job kind."""
    base = _base(request)
    return {
        "processes": [ogc.process_summary(pid, base) for pid in ogc.PROCESSES],
        "links": [ogc.link(f"{base}{ogc.OGC_PREFIX}/processes", "self")],
    }


@router.get("/processes/{process_id}", summary="OGC process description", responses={404: _PROBLEM_DOC})
async def process(process_id: str, request: Request, _: ReaderDep) -> Response:
    """The process of one job kind: its input (the case, as JSON Schema) and its output."""
    if process_id not in ogc.PROCESSES:
        return _no_such_process(process_id)
    spec_schema = JobCreate.model_fields["spec"].annotation.model_json_schema()  # type: ignore[union-attr]
    return JSONResponse(ogc.process_description(process_id, spec_schema, _base(request)))


EXECUTE_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "application/json": {
                "schema": {
                    "type": "object",
                    "required": ["inputs"],
                    "properties": {
                        "inputs": {
                            "type": "object",
                            "required": ["spec"],
                            "properties": {"spec": {"$ref": "#/components/schemas/Spec"}},
                        },
                        "outputs": {"type": "object"},
                        "response": {"type": "string", "enum": ["document", "raw"]},
                    },
                }
            }
        },
    }
}


@router.post(
    "/processes/{process_id}/execution",
    status_code=201,
    summary="OGC execute (asynchronous)",
    openapi_extra=EXECUTE_BODY,
    responses={
        201: {"description": "the job was created; Location is its statusInfo"},
        401: {"description": "missing or invalid API key"},
        404: _PROBLEM_DOC,
        422: {"description": "an input is invalid (loc names it, e.g. body.inputs.spec.capsule.mass_kg)"},
        503: {"description": "the job queue or the job store is unavailable"},
    },
)
async def execute(
    process_id: str,
    request: Request,
    service: ServiceDep,
    settings: SettingsDep,
    writer: WriterDep,
    body: Annotated[dict[str, Any], Body(include_in_schema=False)],
    prefer: Annotated[str | None, Header(description="respond-async (the only mode; sync is run async)")] = None,
) -> Response:
    """Create a job of this kind from `inputs.spec`; 201 with Location, always asynchronous."""
    if process_id not in ogc.PROCESSES:
        return _no_such_process(process_id)
    inputs = body.get("inputs")
    if not isinstance(inputs, dict) or "spec" not in inputs:
        return validation_errors([{"loc": ["body", "inputs", "spec"], "msg": "Field required", "type": "missing"}])
    try:
        job = JobCreate.model_validate({"kind": process_id, "spec": inputs["spec"]})
    except ValidationError as exc:
        errors = [{**e, "loc": ["body", "inputs", *e["loc"]]} for e in exc.errors()]
        return validation_errors(errors)
    try:
        checked = await run_in_threadpool(preflight, job.kind, job.spec, settings)
    except CaseError as exc:
        return validation_errors(
            [{"loc": ["body", "inputs", "spec", *p.loc], "msg": p.message, "type": p.kind} for p in exc.problems]
        )
    spec = job.spec.model_dump(mode="json", by_alias=True, exclude_unset=True)
    request_hash = hashlib.sha256(json.dumps({"kind": process_id, "spec": spec}, sort_keys=True).encode())
    record, _ = await run_in_threadpool(
        lambda: service.submit(
            process_id, checked, owner=writer.owner, team=writer.team, request_hash=request_hash.hexdigest()
        )
    )
    headers = {"Location": f"{ogc.OGC_PREFIX}/jobs/{record.id}"}
    if prefer and "respond-async" in prefer:
        headers["Preference-Applied"] = "respond-async"
    return JSONResponse(ogc.status_info(record, _base(request)), status_code=201, headers=headers)


@router.get("/jobs", summary="OGC job list")
def jobs(
    request: Request,
    store: StoreDep,
    reader: ReaderDep,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    process_id: Annotated[list[str] | None, Query(alias="processID")] = None,
    status: Annotated[list[str] | None, Query(description="accepted, running, successful, failed, dismissed")] = None,
) -> dict[str, Any]:
    """Jobs of the caller's team, newest first (filters: processID, status; several values each)."""
    kinds = [k for k in process_id or [] if k in ogc.PROCESSES] if process_id else None
    statuses = [ogc.FROM_STATUS[s] for s in status or [] if s in ogc.FROM_STATUS] if status else None
    team = reader.scope if reader else None
    records: list[Any] = []
    if kinds == [] or statuses == []:
        records = []  # asked only for values that do not exist
    else:
        any_value: list[str | None] = [None]
        for kind in kinds or any_value:
            for st in statuses or any_value:
                page, _ = store.list_jobs(status=st, kind=kind, team=team, limit=limit)
                records.extend(page)
        records.sort(key=lambda r: (r.created_at, r.id), reverse=True)
    base = _base(request)
    return {
        "jobs": [ogc.status_info(r, base) for r in records[:limit]],
        "links": [ogc.link(f"{base}{ogc.OGC_PREFIX}/jobs", "self")],
    }


@router.get("/jobs/{job_id}", summary="OGC job status", responses={404: _PROBLEM_DOC})
def job_status(job_id: JobId, request: Request, store: StoreDep, reader: ReaderDep) -> Response:
    """The job's statusInfo."""
    record = find_job(store, job_id, reader, full=False)
    return _no_such_job(job_id) if record is None else JSONResponse(ogc.status_info(record, _base(request)))


@router.get("/jobs/{job_id}/results", summary="OGC job results", responses={404: _PROBLEM_DOC, 409: _PROBLEM_DOC})
def job_results(job_id: JobId, store: StoreDep, reader: ReaderDep) -> Response:
    """The results document of a successful job: `result` is its GeoJSON FeatureCollection."""
    record = find_job(store, job_id, reader)
    if record is None:
        return _no_such_job(job_id)
    if record.status in ("queued", "running"):
        return _problem(404, "result-not-ready", "Result not ready", f"job {job_id} is {ogc.STATUS[record.status]}")
    if record.status != "succeeded" or record.result is None:
        reason = f": {record.error}" if record.error else ""
        return _problem(409, "about:blank", "No result", f"job {job_id} is {ogc.STATUS[record.status]}{reason}")
    return JSONResponse({"result": {"mediaType": "application/geo+json", "value": record.result}})


@router.delete("/jobs/{job_id}", summary="OGC dismiss", responses={404: _PROBLEM_DOC, 409: _PROBLEM_DOC})
async def dismiss(job_id: JobId, request: Request, service: ServiceDep, writer: WriterDep) -> Response:
    """Dismiss (cancel) an accepted or running job of the caller's team."""
    if await run_in_threadpool(find_job, service.store, job_id, writer, full=False) is None:
        return _no_such_job(job_id)
    try:
        record = await run_in_threadpool(service.cancel, job_id)
    except JobFinishedError as exc:
        return _problem(409, "about:blank", "Job already finished", str(exc))
    request.app.state.status_cache.invalidate(job_id)
    return JSONResponse(ogc.status_info(record, _base(request)))
