"""/api/v1/jobs/{id}/events: the job's status pushed as server-sent events (see app.api.events)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Header, HTTPException, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import StreamingResponse

from app.api.deps import JobId, ReaderDep, find_job
from app.api.events import event_stream
from app.schemas.jobs import Message
from app.store import FINAL

router = APIRouter(prefix="/jobs", tags=["jobs"])

EVENTS_DOC = """\
`text/event-stream`. Each message has `id` (the job's version: it rises with every visible
change), `event` (`status` while the job is queued or running, `final` once, for its last state)
and `data`: the job as `GET /jobs/{id}` returns it (status, stage, stage_name, stage_detail,
progress, eta_s, links). A comment line `: keep-alive` comes when nothing changed for
TUBES_EVENTS_KEEPALIVE_S (15 s). The stream ends after the `final` event. Reconnect with
`Last-Event-ID` to skip what you have; for a finished job you already have, the answer is 204.
"""


@router.get(
    "/{job_id}/events",
    response_class=StreamingResponse,
    responses={
        200: {"description": EVENTS_DOC, "content": {"text/event-stream": {"schema": {"type": "string"}}}},
        204: {"description": "the job had finished, and the client has its final state (Last-Event-ID)"},
        404: {"model": Message, "description": "no such job"},
    },
)
async def job_events(
    job_id: JobId,
    request: Request,
    reader: ReaderDep,
    last_event_id: Annotated[
        str | None, Header(alias="Last-Event-ID", max_length=32, description="The last event id received.")
    ] = None,
) -> Response:
    """The job's status as server-sent events until it finishes."""
    state = request.app.state
    record = await run_in_threadpool(find_job, state.store, job_id, reader, full=False)
    if record is None:
        raise HTTPException(404, f"no job with id {job_id!r}")
    resume = int(last_event_id) if last_event_id and last_event_id.strip().isdigit() else None
    if resume is not None and record.status in FINAL and resume >= record.version:
        return Response(status_code=204)
    stream = event_stream(state.watcher, record, resume, state.settings.events_keepalive_s)
    return StreamingResponse(
        stream,
        media_type="text/event-stream",
        headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
    )
