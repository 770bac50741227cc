"""/api/v1/tracks: follow a descent; each tracked state starts a re-prediction from it."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException, Request, Response
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, Field, ValidationError

from app.api.deps import ReaderDep, ServiceDep, SettingsDep, WriterDep, find_job
from app.jobs import JobFinishedError, JobNotFoundError, preflight
from app.spec import CaseError, Spec
from app.spec.state import TrackedState
from app.store import is_job_id
from app.tracks import Track, TrackStore

router = APIRouter(prefix="/tracks", tags=["tracks"])


class TrackCreate(BaseModel):
    """A track to open: the case it follows (a spec without `state`; its `job` applies to every re-prediction)."""

    spec: Spec = Field(description="The case and its optional job settings.")


class StateAdd(BaseModel):
    """A tracked state of the capsule (the `spec.state` of a job)."""

    state: TrackedState = Field(description="Where the capsule was seen.")


def _tracks(request: Request) -> TrackStore:
    state = request.app.state
    if getattr(state, "tracks", None) is None:
        state.tracks = TrackStore(state.store.engine)
    tracks: TrackStore = state.tracks
    return tracks


def _find(request: Request, track_id: str, who: Any) -> Track:
    """The track if ``who`` may see it (another team's is as absent as an unknown id), else a 404."""
    track = _tracks(request).get(track_id) if is_job_id(track_id) else None
    if track is None or not (who is None or who.sees(track.team)):
        raise HTTPException(404, f"no track with id {track_id!r}")
    return track


def _public(track: Track, service: Any, reader: Any) -> dict[str, Any]:
    jobs = []
    for i, job_id in enumerate(track.jobs):
        record = find_job(service.store, job_id, reader, full=False)
        jobs.append({"id": job_id, "state_index": i, "status": None if record is None else record.status})
    latest = next((j for j in reversed(jobs) if j["status"] == "succeeded"), None)
    return {
        "id": track.id,
        "created_at": track.created_at.isoformat(),
        "states": track.states,
        "jobs": jobs,
        "latest_job": jobs[-1] if jobs else None,
        "latest_tube": None if latest is None else {**latest, "result": f"/api/v1/jobs/{latest['id']}/result"},
        "links": [
            {"rel": "self", "href": f"/api/v1/tracks/{track.id}", "method": "GET"},
            {"rel": "states", "href": f"/api/v1/tracks/{track.id}/states", "method": "POST"},
        ],
    }


@router.post("", status_code=201)
def create_track(body: TrackCreate, request: Request, response: Response, writer: WriterDep) -> dict[str, Any]:
    """Open a track for a case; 201 with Location."""
    if body.spec.state is not None:
        raise HTTPException(
            422,
            [
                {
                    "loc": ["body", "spec", "state"],
                    "msg": "a track's states are posted to /tracks/{id}/states, not given in its spec",
                    "type": "value_error",
                }
            ],
        )
    spec = body.spec.model_dump(mode="json", by_alias=True, exclude_unset=True)
    track = _tracks(request).create(spec, writer.team)
    response.headers["Location"] = f"/api/v1/tracks/{track.id}"
    return {"id": track.id, "created_at": track.created_at.isoformat(), "states": [], "jobs": []}


@router.post("/{track_id}/states", status_code=202)
def add_state(
    track_id: str, body: StateAdd, request: Request, service: ServiceDep, settings: SettingsDep, writer: WriterDep
) -> dict[str, Any]:
    """Add a tracked state: starts a tube job from it and cancels the track's older ones still running."""
    tracks = _tracks(request)
    track = _find(request, track_id, writer)
    state = body.state.model_dump(mode="json", exclude_none=True)
    try:
        spec = Spec.model_validate({**track.spec, "state": state})
        checked = preflight("tube", spec, settings)
    except (ValidationError, CaseError) as exc:
        problems = CaseError.from_validation(exc).problems if isinstance(exc, ValidationError) else exc.problems
        # The state is the only new input: its problems are the body's; the rest the track's spec's.
        detail = [
            {
                "loc": ["body", *p.loc] if p.loc[:1] == ("state",) else ["body", "spec", *p.loc],
                "msg": p.message,
                "type": p.kind,
            }
            for p in problems
        ]
        raise HTTPException(422, detail) from None
    record, _ = service.submit("tube", checked, owner=writer.owner, team=writer.team)
    earlier = tracks.add_state(track_id, state, record.id)
    superseded = []
    for job_id in earlier:
        try:
            service.cancel(job_id)
            request.app.state.status_cache.invalidate(job_id)
            superseded.append(job_id)
        except (JobFinishedError, JobNotFoundError):
            pass
    return {"track": track_id, "job": record.id, "superseded": superseded, "location": f"/api/v1/jobs/{record.id}"}


@router.get("/{track_id}")
async def get_track(track_id: str, request: Request, service: ServiceDep, reader: ReaderDep) -> dict[str, Any]:
    """The track's states, the job of each, and the latest tube (the newest succeeded re-prediction)."""
    track = await run_in_threadpool(_find, request, track_id, reader)
    return await run_in_threadpool(_public, track, service, reader)
