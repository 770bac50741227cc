"""/api/v1/jobs: submit, list, inspect, fetch results, cancel."""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from typing import Annotated, Any

from fastapi import APIRouter, Header, HTTPException, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, PlainTextResponse

from app.api import formats
from app.api.deps import JobId, ReaderDep, ServiceDep, SettingsDep, StoreDep, WriterDep, find_job
from app.jobs import preflight
from app.schemas.jobs import (
    RESULT_MEDIA_TYPES,
    DeliveriesPublic,
    DeliveryPublic,
    EstimatePublic,
    JobPublic,
    JobsPublic,
    JobStatus,
    Message,
    ResultFormat,
)
from app.spec import JobCreate, JobKind
from app.store import FINAL, JobRecord

router = APIRouter(prefix="/jobs", tags=["jobs"])

_401: dict[int | str, dict[str, Any]] = {401: {"model": Message, "description": "missing or invalid API key"}}
_404: dict[int | str, dict[str, Any]] = {404: {"model": Message, "description": "no such job"}}


@router.post(
    "",
    status_code=202,
    responses={
        **_401,
        413: {"model": Message, "description": "request body too large"},
        503: {"model": Message, "description": "the job queue is unavailable"},
    },
)
def create_job(
    body: JobCreate,
    response: Response,
    service: ServiceDep,
    settings: SettingsDep,
    writer: WriterDep,
    idempotency_key: Annotated[
        str | None,
        Header(
            alias="Idempotency-Key",
            min_length=1,
            max_length=200,
            description="Send the same key again (same body) to get the same job instead of a new one.",
        ),
    ] = None,
) -> JobPublic:
    """Validate a spec completely and queue the job; 202 with Location."""
    checked = preflight(body.kind, body.spec, settings)
    spec = body.spec.model_dump(mode="json", by_alias=True, exclude_unset=True)
    request_hash = hashlib.sha256(
        json.dumps({"kind": body.kind.value, "spec": spec}, sort_keys=True).encode()
    ).hexdigest()
    record, created = service.submit(
        body.kind.value, checked, owner=writer.owner, team=writer.team, idempotency_key=idempotency_key,
        request_hash=request_hash,
    )
    response.headers["Location"] = f"/api/v1/jobs/{record.id}"
    if not created:
        response.headers["Idempotent-Replayed"] = "true"
    return JobPublic.from_record(record)


@router.post("/estimate", responses={**_401})
def estimate_job(body: JobCreate, settings: SettingsDep, _: ReaderDep) -> EstimatePublic:
    """What a job would cost (same body as POST /jobs; nothing is queued): simulations, budget, seconds."""
    from app.preflight import estimate

    return EstimatePublic(**estimate(preflight(body.kind, body.spec, settings), settings.worker_concurrency))


@router.get("")
def list_jobs(
    store: StoreDep,
    reader: ReaderDep,
    status: Annotated[JobStatus | None, Query(description="Only jobs in this status.")] = None,
    kind: Annotated[JobKind | None, Query(description="Only jobs of this kind.")] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=1_000_000_000)] = 0,
) -> JobsPublic:
    """Jobs of the caller's team (all with an admin key or open reads), newest first, filtered by status and kind."""
    records, total = store.list_jobs(
        status=status.value if status else None,
        kind=kind.value if kind else None,
        team=reader.scope if reader else None,
        limit=limit,
        offset=offset,
    )
    return JobsPublic(data=[JobPublic.from_record(r) for r in records], count=total, limit=limit, offset=offset)


@router.get("/{job_id}", response_model=JobPublic, responses=_404)
async def get_job(job_id: JobId, request: Request, reader: ReaderDep) -> Response:
    """Status, stage, progress (0..1), attempts, simulations used, timings and error of one job.

    The answer may be up to ``TUBES_STATUS_CACHE_TTL_S`` (default 0.25 s) old.
    """
    # The hot path of every polling client. The body is serialized once here and kept for
    # app.api.status_cache, which answers the next polls of this job without entering FastAPI.
    # The read runs in a thread: a store read held up by a writer must not stall the event loop
    # (and with it every other poll); `read_at` keeps a slower, older read from replacing a newer.
    state = request.app.state
    read_at = time.monotonic()
    record = await run_in_threadpool(find_job, state.store, job_id, reader, full=False)
    if record is None:
        raise HTTPException(404, f"no job with id {job_id!r}")
    body = JobPublic.from_record(record).model_dump_json().encode()
    state.status_cache.put(job_id, body, read_at, record.team, final=record.status in FINAL)
    return Response(body, media_type="application/json")


def _succeeded_part(
    store: StoreDep, job_id: str, reader: ReaderDep, what: str, part: Callable[[JobRecord], dict[str, Any] | None]
) -> tuple[JobRecord, dict[str, Any]]:
    """The job and its `part` (named `what` in the 409): 404 if this reader may not see it, 409 if it
    has not succeeded with that part."""
    record = find_job(store, job_id, reader)
    if record is None:
        raise HTTPException(404, f"no job with id {job_id!r}")
    value = part(record) if record.status == JobStatus.succeeded else None
    if value is None:
        reason = f": {record.error}" if record.error else ""
        raise HTTPException(409, f"job {job_id} is {record.status}{reason}; it has no {what}")
    return record, value


@router.get(
    "/{job_id}/result",
    response_class=Response,
    responses={
        **_404,
        409: {"model": Message, "description": "the job has not succeeded (yet)"},
        200: {
            "description": "GeoJSON FeatureCollection (default), KML, CZML or CSV",
            "content": {"application/geo+json": {}, RESULT_MEDIA_TYPES["kml"]: {}, "text/csv": {}},
        },
    },
)
def get_result(
    job_id: JobId,
    store: StoreDep,
    reader: ReaderDep,
    format: Annotated[ResultFormat, Query(description="geojson (default), kml, czml or csv")] = ResultFormat("geojson"),
) -> Response:
    """The result of a succeeded job: GeoJSON FeatureCollection by default, or ?format=kml / czml / csv."""
    record, result = _succeeded_part(store, job_id, reader, "result", lambda r: r.result)
    filename = f"tubes-{record.kind}-{record.id}"
    if format == "geojson":
        return JSONResponse(result, media_type=RESULT_MEDIA_TYPES[format])
    text = formats.render(result, format.value, filename)
    return PlainTextResponse(
        text,
        media_type=RESULT_MEDIA_TYPES[format],
        headers={"Content-Disposition": f'attachment; filename="{filename}.{format.value}"'},
    )


@router.get(
    "/{job_id}/metrics",
    responses={
        **_404,
        409: {"model": Message, "description": "the job has not succeeded (yet)"},
        200: {
            "description": "The result's summary. A tube: its metrics (ring area, Monte Carlo share inside, "
            "ring / hull, simulations, settings) per altitude, as `tubes tube` writes to metrics.json; "
            "Monte Carlo: the cloud statistics per altitude; sensitivity: the Sobol' indices; simulate: the "
            "landing point.",
            "content": {"application/json": {"schema": {"type": "object"}}},
        },
    },
)
def get_metrics(job_id: JobId, store: StoreDep, reader: ReaderDep) -> JSONResponse:
    """The summary of a succeeded job: a tube's metrics, Monte Carlo statistics, Sobol' indices."""
    record, summary = _succeeded_part(store, job_id, reader, "metrics", lambda r: r.summary)
    return JSONResponse({"job_id": record.id, "kind": record.kind, "metrics": summary})


@router.get("/{job_id}/deliveries", responses=_404)
def get_deliveries(job_id: JobId, store: StoreDep, reader: ReaderDep) -> DeliveriesPublic:
    """The job's webhook deliveries (job.webhook): each event's attempts, status and last error."""
    if find_job(store, job_id, reader, full=False) is None:
        raise HTTPException(404, f"no job with id {job_id!r}")
    return DeliveriesPublic(job_id=job_id, data=[DeliveryPublic.from_record(d) for d in store.deliveries(job_id)])


@router.delete("/{job_id}", responses={**_401, **_404, 409: {"model": Message, "description": "already finished"}})
async def cancel_job(job_id: JobId, request: Request, service: ServiceDep, writer: WriterDep) -> JobPublic:
    """Cancel a queued or running job of the caller's team (its tasks are revoked and it is marked cancelled)."""
    if await run_in_threadpool(find_job, service.store, job_id, writer, full=False) is None:
        raise HTTPException(404, f"no job with id {job_id!r}")
    record = await run_in_threadpool(service.cancel, job_id)
    # Read-your-writes: the canceller's next poll must not see the cached 'running'. Back on the
    # event loop here, the only thread that touches the cache.
    request.app.state.status_cache.invalidate(job_id)
    return JobPublic.from_record(record)
