"""FastAPI dependencies: settings, the job store, the job service, and API-key checks.

Everything is read from ``request.app.state`` (set by ``create_app``), so no dependency builds
anything and tests can run several apps side by side.
"""

from __future__ import annotations

import hashlib
import hmac
from collections.abc import Sequence
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from app.config import Settings
from app.jobs import JobService
from app.store import JobStore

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


def key_fingerprint(key: str) -> str:
    """A stable, non-secret name for a key: jobs remember who submitted them without storing keys."""
    return hashlib.sha256(key.encode()).hexdigest()[:16]


def key_matches(key: str, digests: Sequence[bytes]) -> bool:
    """Whether ``key`` is one of the keys whose SHA-256 ``digests`` are given."""
    given = hashlib.sha256(key.encode()).digest()
    # Compare digests: constant time whatever the length of what was sent.
    return any(hmac.compare_digest(given, k) for k in digests)


def _check_key(request: Request, credentials: HTTPAuthorizationCredentials | None) -> str:
    if credentials is None or credentials.scheme.lower() != "bearer" or not credentials.credentials:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "missing API key: send 'Authorization: Bearer <key>'",
            headers={"WWW-Authenticate": "Bearer"},
        )
    if not key_matches(credentials.credentials, request.app.state.api_key_digests):
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "invalid API key",
            headers={"WWW-Authenticate": 'Bearer error="invalid_token"'},
        )
    return key_fingerprint(credentials.credentials)


async def require_writer(
    request: Request, credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer_scheme)]
) -> str:
    """A valid API key; returns its fingerprint (the job owner)."""
    return _check_key(request, credentials)


async def require_reader(request: Request) -> str | None:
    """Reads are open unless TUBES_READ_REQUIRES_KEY is set."""
    # The header is parsed here rather than through the HTTPBearer sub-dependency: this guards
    # the status poll, and every dependency level costs FastAPI measurable time per request.
    if not request.app.state.settings.read_requires_key:
        return None
    scheme, _, token = request.headers.get("authorization", "").partition(" ")
    credentials = HTTPAuthorizationCredentials(scheme=scheme, credentials=token.strip()) if token else None
    return _check_key(request, credentials)


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[JobStore, Depends(get_store)]
ServiceDep = Annotated[JobService, Depends(get_service)]
WriterDep = Annotated[str, Depends(require_writer)]
ReaderDep = Annotated[str | None, Depends(require_reader)]
