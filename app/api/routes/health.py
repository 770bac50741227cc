"""/api/v1/health: is the database answering, is the broker reachable."""

from __future__ import annotations

import logging
from collections.abc import Callable

from fastapi import APIRouter, Response

from app.api.deps import ServiceDep
from app.schemas.jobs import HealthPublic

router = APIRouter(tags=["health"])
log = logging.getLogger(__name__)


def _probe(name: str, check: Callable[[], object]) -> str:
    """"ok" or "unavailable": this route needs no key, so the driver's message (hosts, ports, user
    names) goes to the server log only."""
    try:
        check()
    except Exception as exc:
        log.warning("health: %s unavailable: %s: %s", name, type(exc).__name__, str(exc).strip()[:500])
        return "unavailable"
    return "ok"


@router.get("/health", responses={503: {"model": HealthPublic, "description": "a dependency is down"}})
def health(service: ServiceDep, response: Response) -> HealthPublic:
    """Checks the job store's database and the broker ("ok" or "unavailable" each); 503 if either is down."""
    database = _probe("database", service.store.ping)
    broker = _probe("broker", service.broker_ping)
    ok = database == "ok" and broker == "ok"
    if not ok:
        response.status_code = 503
    return HealthPublic(
        status="ok" if ok else "degraded", database=database, broker=broker, embedded=service.settings.embedded
    )
