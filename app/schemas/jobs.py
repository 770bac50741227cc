"""Job response models (the Public family of the FastAPI full-stack template).

The request (``JobCreate``: kind + spec) is the spec's own model, ``app.spec.JobCreate``.
"""

from __future__ import annotations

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


class ResultFormat(StrEnum):
    geojson = "geojson"
    kml = "kml"
    czml = "czml"
    csv = "csv"


class JobLinks(BaseModel):
    self: str
    result: str
    events: str = Field(description="Server-sent events of this job's status (text/event-stream).")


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
        return JobPublic(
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
            timings=JobTimings(
                created_at=record.created_at,
                started_at=record.started_at,
                finished_at=record.finished_at,
                heartbeat_at=record.heartbeat_at,
                updated_at=record.updated_at,
                queued_s=queued_s,
                run_s=run_s,
            ),
            links=JobLinks(
                self=f"{base_url}/jobs/{record.id}",
                result=f"{base_url}/jobs/{record.id}/result",
                events=f"{base_url}/jobs/{record.id}/events",
            ),
        )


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
    settings: dict[str, Any] = Field(description="The job's resolved settings, every default filled in.")


class JobsPublic(BaseModel):
    """A page of jobs, newest first."""

    data: list[JobPublic]
    count: int = Field(description="Jobs matching the filters, over all pages.")
    limit: int
    offset: int


class HealthPublic(BaseModel):
    status: Literal["ok", "degraded"]
    database: str
    broker: str
    embedded: bool = Field(description="True when the broker is the embedded SQLite file (no Redis).")


class Message(BaseModel):
    detail: str
