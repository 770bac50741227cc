"""FastAPI dependencies: settings, the job store, the job service, and API-key checks.

Everything is read from ``request.app.state`` (set by ``create_app``), so no dependency builds
anything and tests can run several apps side by side.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException, Path, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from app.api.keys import KeyRing, Principal, key_fingerprint
from app.config import Settings
from app.jobs import JobService
from app.store import JobRecord, JobStore, is_job_id

__all__ = ["Principal", "key_fingerprint"]

bearer_scheme = HTTPBearer(
    auto_error=False,
    scheme_name="ApiKey",
    description="An API key from TUBES_API_KEYS (or the one `tubes serve` printed), as `Authorization: Bearer <key>`.",
)


# The dependencies are `async def` although they only read attributes: a plain `def` would be run
# in the thread pool, and the hop costs more than anything they do (it dominated GET /jobs/{id}).


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_store(request: Request) -> JobStore:
    """The job store of this app (used by the map router too)."""
    return request.app.state.store


async def get_service(request: Request) -> JobService:
    return request.app.state.service


def _check_key(request: Request, credentials: HTTPAuthorizationCredentials | None) -> Principal:
    if credentials is None or credentials.scheme.lower() != "bearer" or not credentials.credentials:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "missing API key: send 'Authorization: Bearer <key>'",
            headers={"WWW-Authenticate": "Bearer"},
        )
    keyring: KeyRing = request.app.state.keyring
    principal = keyring.lookup(credentials.credentials)
    if principal is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "invalid API key",
            headers={"WWW-Authenticate": 'Bearer error="invalid_token"'},
        )
    return principal


async def require_writer(
    request: Request, credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer_scheme)]
) -> Principal:
    """A valid API key; returns who it is (team, admin, the key's fingerprint as the job owner)."""
    return _check_key(request, credentials)


async def require_reader(request: Request) -> Principal | None:
    """Who reads: reads are open unless TUBES_READ_REQUIRES_KEY is set, but a key sent is checked.

    None is an anonymous reader of an open server (sees every job); a key scopes reads to its team.
    """
    # The header is parsed here rather than through the HTTPBearer sub-dependency: this guards
    # the status poll, and every dependency level costs FastAPI measurable time per request.
    header = request.headers.get("authorization")
    if header is None and not request.app.state.settings.read_requires_key:
        return None
    scheme, _, token = (header or "").partition(" ")
    credentials = HTTPAuthorizationCredentials(scheme=scheme, credentials=token.strip()) if token else None
    return _check_key(request, credentials)


def visible(record: JobRecord | None, reader: Principal | None) -> bool:
    """Whether the job exists for this reader: another team's job is as absent as an unknown id."""
    return record is not None and (reader is None or reader.sees(record.team))


def find_job(store: JobStore, job_id: str, reader: Principal | None, *, full: bool = True) -> JobRecord | None:
    """The job if this reader may see it; None for an unknown id, one that is not a job id at all
    (never sent to the database: a NUL byte is an error there), or another team's job."""
    if not is_job_id(job_id):
        return None
    record = store.get_job(job_id, full=full)
    return record if visible(record, reader) else None


JobId = Annotated[
    str, Path(description="The job id returned by POST /jobs (a UUID; anything else is a 404).")
]


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[JobStore, Depends(get_store)]
ServiceDep = Annotated[JobService, Depends(get_service)]
WriterDep = Annotated[Principal, Depends(require_writer)]
ReaderDep = Annotated[Principal | None, Depends(require_reader)]
