"""/api/v1/health: is the database answering, is the broker reachable."""

from __future__ import annotations

from fastapi import APIRouter, Response

from app.api.deps import ServiceDep
from app.schemas.jobs import HealthPublic

router = APIRouter(tags=["health"])


def _probe(check: object) -> str:
    try:
        check()  # type: ignore[operator]
    except Exception as exc:
        return f"error: {type(exc).__name__}: {exc}"[:300]
    return "ok"


@router.get("/health", responses={503: {"model": HealthPublic, "description": "a dependency is down"}})
def health(service: ServiceDep, response: Response) -> HealthPublic:
    """Checks the job store's database and the broker; 503 if either is down."""
    database = _probe(service.store.ping)
    broker = _probe(service.broker_ping)
    ok = database == "ok" and broker == "ok"
    if not ok:
        response.status_code = 503
    return HealthPublic(
        status="ok" if ok else "degraded", database=database, broker=broker, embedded=service.settings.embedded
    )
