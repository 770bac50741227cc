"""Job response models (the Public family of the FastAPI full-stack template).

The request (``JobCreate``: kind + spec) is the spec's own model, ``app.spec.JobCreate``.
"""

from __future__ import annotations

import functools
from datetime import UTC, datetime
from enum import StrEnum
from typing import Any, Literal

from pydantic import BaseModel, Field

from app.spec import JobKind
from app.store import STAGE_NAMES, split_stage


class JobStatus(StrEnum):
    queued = "queued"
    running = "running"
    succeeded = "succeeded"
    failed = "failed"
    cancelled = "cancelled"


JobStage = StrEnum("JobStage", {name: name for name in STAGE_NAMES})  # type: ignore[misc]
"""What a job is doing, by name (app.store.STAGE_NAMES)."""


#: The result formats, by the name ``?format=`` takes (GeoJSON, the default, first), and their media
#: types: the enum, the links and the result route read this table.
RESULT_MEDIA_TYPES = {
    "geojson": "application/geo+json",
    "kml": "application/vnd.google-earth.kml+xml",
    "czml": "application/json",
    "csv": "text/csv",
}

ResultFormat = StrEnum("ResultFormat", {name: name for name in RESULT_MEDIA_TYPES})  # type: ignore[misc]
"""A result format, by name (RESULT_MEDIA_TYPES)."""


class Link(BaseModel):
    """Where to go for one thing about the job, how (method) and what comes back (media type)."""

    rel: str = Field(description="What the link is: result, map, metrics, events, deliveries or cancel.")
    href: str
    type: str = Field(description="Media type of the answer.")
    method: Literal["GET", "DELETE"] = "GET"
    title: str


class JobLinks(BaseModel):
    """Links of a job: ``self``, ``result`` and ``events`` as plain paths (kept from the first release),
    and a link object (rel, href, type, method) for every result format, the map, the metrics, the
    webhook deliveries and the cancel. Result formats answer 409 until the job has succeeded."""

    self: str
    result: str
    events: str = Field(description="Server-sent events of this job's status (text/event-stream).")
    geojson: Link
    kml: Link
    csv: Link
    czml: Link
    map: Link
    metrics: Link
    deliveries: Link
    cancel: Link

    @staticmethod
    def of(job_path: str) -> JobLinks:
        """The links of the job at ``job_path`` (e.g. ``/api/v1/jobs/<id>``)."""
        result = f"{job_path}/result"

        def fmt(name: str, title: str) -> Link:
            href = result if name == "geojson" else f"{result}?format={name}"
            return Link(rel="result", href=href, type=RESULT_MEDIA_TYPES[name], title=title)

        return JobLinks(
            self=job_path,
            result=result,
            events=f"{job_path}/events",
            geojson=fmt("geojson", "Result as a GeoJSON FeatureCollection"),
            kml=fmt("kml", "Result as KML (Google Earth)"),
            csv=fmt("csv", "Result as CSV, one row per position"),
            czml=fmt("czml", "Result as CZML (Cesium)"),
            map=Link(rel="map", href=f"{job_path}/map.html", type="text/html", title="Standalone offline map"),
            metrics=Link(
                rel="metrics",
                href=f"{job_path}/metrics",
                type="application/json",
                title="The result's summary: a tube's metrics per altitude, Monte Carlo statistics, Sobol' indices",
            ),
            deliveries=Link(
                rel="deliveries", href=f"{job_path}/deliveries", type="application/json", title="Webhook deliveries"
            ),
            cancel=Link(rel="cancel", href=job_path, type="application/json", method="DELETE", title="Cancel the job"),
        )


class JobTimings(BaseModel):
    """When the job moved, and how long each phase took (seconds; open phases measured until now)."""

    created_at: datetime
    started_at: datetime | None = None
    finished_at: datetime | None = None
    heartbeat_at: datetime | None = None
    updated_at: datetime | None = Field(default=None, description="Last change a client can see.")
    queued_s: float | None = Field(default=None, description="From submission to the (last) start.")
    run_s: float | None = Field(default=None, description="From the (last) start to the end or now.")


class JobPublic(BaseModel):
    """A job as clients see it."""

    id: str
    kind: JobKind
    status: JobStatus
    stage: str = Field(description="What the job is doing now, e.g. 'montecarlo: simulate'.")
    stage_name: JobStage = Field(description="The stage's name (before its first colon), one of a fixed set.")
    stage_detail: str | None = Field(default=None, description="The rest of the stage, e.g. 'simulate'.")
    eta_s: float | None = Field(
        default=None, description="Seconds left, from this attempt's mean progress rate; null when unknown."
    )
    progress: float = Field(ge=0, le=1, description="Fraction done, 0..1; never decreases.")
    attempts: int = Field(description="Runs started (more than 1 after a worker was lost).")
    budget: int | None = Field(default=None, description="Most simulations this job may run.")
    simulations_used: int | None = Field(default=None, description="Simulations run (known at the end).")
    error: str | None = None
    timings: JobTimings
    links: JobLinks

    @staticmethod
    def from_record(record: Any, base_url: str = "/api/v1") -> JobPublic:
        """Build from an ``app.store.JobRecord``."""
        now = datetime.now(UTC)
        stage_name, stage_detail = split_stage(record.stage)
        queued_s = run_s = None
        if record.started_at is not None:
            queued_s = (record.started_at - record.created_at).total_seconds()
            run_s = ((record.finished_at or now) - record.started_at).total_seconds()
        elif record.status == JobStatus.queued:
            queued_s = (now - record.created_at).total_seconds()
        # Constructed, not validated: every value comes typed from the store, and validating some
        # twenty fields on each status answer cost more than serializing them (the hot path).
        return JobPublic.model_construct(
            id=record.id,
            kind=JobKind(record.kind),
            status=JobStatus(record.status),
            stage=record.stage,
            stage_name=JobStage(stage_name),
            stage_detail=stage_detail,
            eta_s=record.eta_s(now),
            progress=min(max(record.progress, 0.0), 1.0),
            attempts=record.attempts,
            budget=record.budget,
            simulations_used=record.simulations_used,
            error=record.error,
            timings=JobTimings.model_construct(
                created_at=record.created_at,
                started_at=record.started_at,
                finished_at=record.finished_at,
                heartbeat_at=record.heartbeat_at,
                updated_at=record.updated_at,
                queued_s=queued_s,
                run_s=run_s,
            ),
            links=_links(f"{base_url}/jobs/{record.id}"),
        )


@functools.lru_cache(maxsize=4096)
def _links(job_path: str) -> JobLinks:
    # A job's links never change: built once per job (per process), not on every status answer.
    return JobLinks.of(job_path)


class EstimatePublic(BaseModel):
    """The cost of a job before it is submitted (POST /jobs/estimate)."""

    kind: JobKind
    simulations: int = Field(description="Simulations the job runs at most (its resolved run size).")
    budget: int | None = Field(description="Most simulations the job may run (its own, or the server cap).")
    estimated_s: float = Field(
        description="simulations / (rate x worker processes), seconds; a tube adds its optimiser's work "
        "(planned evaluations x optimiser_s_per_evaluation / worker processes)."
    )
    rate_descents_per_s: float = Field(
        description="CE-5 descents per second of one worker process, measured once per API process."
    )
    worker_processes: int = Field(description="Worker processes the estimate assumes (TUBES_WORKER_CONCURRENCY).")
    method: str | None = Field(default=None, description="The tube's method (tube jobs only).")
    optimiser_s_per_evaluation: float | None = Field(
        default=None,
        description="Seconds of the tube optimiser's own work per objective evaluation, measured once per API "
        "process (tube jobs only).",
    )
    simulations_bound: Literal["at most"] | None = Field(
        default=None,
        description="'at most' for a faces tube: the budget bounds its run and refinement usually stops well "
        "below it, once the boundary is within tolerance_m (estimated_s is then an upper bound too).",
    )
    settings: dict[str, Any] = Field(description="The job's resolved settings, every default filled in.")


class JobsPublic(BaseModel):
    """A page of jobs, newest first."""

    data: list[JobPublic]
    count: int = Field(description="Jobs matching the filters, over all pages.")
    limit: int
    offset: int


class DeliveryStatus(StrEnum):
    pending = "pending"
    sending = "sending"
    delivered = "delivered"
    failed = "failed"


class DeliveryPublic(BaseModel):
    """One webhook call owed for one event of the job, and how its attempts went."""

    id: str = Field(description="Also sent as X-Tubes-Delivery: a receiver can drop a repeat.")
    event: str = Field(description="started, succeeded, failed or cancelled.")
    url: str
    status: DeliveryStatus = Field(
        description="pending (waiting for its next attempt), sending, delivered (a 2xx answer) or failed (gave up)."
    )
    attempts: int = Field(description="Attempts made so far (at most TUBES_WEBHOOK_MAX_ATTEMPTS).")
    created_at: datetime
    next_attempt_at: datetime | None = Field(default=None, description="When a pending delivery is tried next.")
    last_attempt_at: datetime | None = None
    finished_at: datetime | None = None
    last_status_code: int | None = Field(default=None, description="The receiver's HTTP status at the last attempt.")
    last_error: str | None = Field(default=None, description="Why the last attempt failed.")

    @staticmethod
    def from_record(record: Any) -> DeliveryPublic:
        """Build from an ``app.store.DeliveryRecord``."""
        return DeliveryPublic(
            id=record.id, event=record.event, url=record.url, status=DeliveryStatus(record.status),
            attempts=record.attempts, created_at=record.created_at,
            next_attempt_at=record.next_attempt_at if record.status == "pending" else None,
            last_attempt_at=record.last_attempt_at, finished_at=record.finished_at,
            last_status_code=record.last_status_code, last_error=record.last_error,
        )  # fmt: skip


class DeliveriesPublic(BaseModel):
    """The webhook deliveries of one job, oldest first."""

    job_id: str
    data: list[DeliveryPublic]


class HealthPublic(BaseModel):
    status: Literal["ok", "degraded"]
    database: str
    broker: str
    embedded: bool = Field(description="True when the broker is the embedded SQLite file (no Redis).")


class Message(BaseModel):
    detail: str
