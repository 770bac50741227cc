"""Error responses: every client mistake becomes a 4xx whose message names the problem.

FastAPI's default 422 handler echoes the offending input, which breaks on NaN or infinity (they are
not JSON) and can echo megabytes; this one keeps ``loc``, ``msg`` and ``type`` only.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from typing import Any

from fastapi import FastAPI, Request, Response
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from app.jobs import BrokerUnavailableError, JobFinishedError, JobNotFoundError
from app.spec import CaseError
from app.store import IdempotencyConflictError, is_outage

log = logging.getLogger(__name__)

DATABASE_RETRY_AFTER_S = 5


def _clean(errors: Iterable[Any]) -> list[dict[str, Any]]:
    out = []
    for err in errors:
        loc = [part if isinstance(part, int | str) else str(part) for part in err.get("loc", ())]
        out.append({"loc": loc, "msg": str(err.get("msg", "invalid")), "type": str(err.get("type", "value_error"))})
    return out


def validation_errors(errors: Iterable[Any]) -> JSONResponse:
    """A 422 with pydantic-shaped errors (``loc``, ``msg``, ``type`` only)."""
    return JSONResponse(status_code=422, content={"detail": _clean(errors)})


def validation_error(loc: Iterable[str | int], message: str, kind: str = "value_error") -> JSONResponse:
    return JSONResponse(status_code=422, content={"detail": [{"loc": list(loc), "msg": message, "type": kind}]})


async def _request_validation(_: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    return JSONResponse(status_code=422, content={"detail": _clean(exc.errors())})


async def _spec_problem(_: Request, exc: Exception) -> JSONResponse:
    # A request's spec that the models accepted but its resolution refused (app.preflight): every
    # problem, located in the body like pydantic's own.
    assert isinstance(exc, CaseError)
    detail = [{"loc": ["body", "spec", *p.loc], "msg": p.message, "type": p.kind} for p in exc.problems]
    return JSONResponse(status_code=422, content={"detail": detail})


async def _idempotency(_: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, IdempotencyConflictError)
    return validation_error(
        ("header", "Idempotency-Key"),
        f"this key was already used for job {exc.job.id} with a different request body",
        "idempotency_conflict",
    )


async def _not_found(_: Request, exc: Exception) -> JSONResponse:
    return JSONResponse(status_code=404, content={"detail": f"no job with id {exc}"})


async def _finished(_: Request, exc: Exception) -> JSONResponse:
    return JSONResponse(status_code=409, content={"detail": str(exc)})


async def _broker(_: Request, exc: Exception) -> JSONResponse:
    return JSONResponse(
        status_code=503,
        content={"detail": "the job queue is unavailable; the job was recorded as failed, try again"},
        headers={"Retry-After": "5"},
    )


def allowed_methods(app: FastAPI, scope: dict[str, Any]) -> list[str]:
    """Every method some route of ``app`` answers on this request's path (Starlette names only one route's)."""
    # Asked method by method through the routes' public `matches` (included routers hide theirs).
    methods = [
        method
        for method in ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE")
        if any(route.matches({**scope, "method": method})[0] is Match.FULL for route in app.router.routes)
    ]
    return [*methods, "OPTIONS"] if methods else []


def _http_error(app: FastAPI) -> Any:
    async def handle(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, StarletteHTTPException)
        if exc.status_code == 405:
            methods = allowed_methods(app, dict(request.scope))
            allow = {"Allow": ", ".join(methods)}
            if request.method == "OPTIONS":
                return Response(status_code=204, headers=allow)
            return JSONResponse({"detail": f"{request.method} is not allowed here"}, status_code=405, headers=allow)
        return await http_exception_handler(request, exc)

    return handle


async def _database_error(request: Request, exc: Exception) -> Response:
    # The database is down or overloaded (B3): a client should come back, not report a bug. Any
    # other SQLAlchemy error is a bug and stays a 500.
    if not is_outage(exc):
        raise exc
    log.warning("job store unavailable for %s %s: %s", request.method, request.url.path, type(exc).__name__)
    return JSONResponse(
        status_code=503,
        content={"detail": "the job store is unavailable; try again shortly"},
        headers={"Retry-After": str(DATABASE_RETRY_AFTER_S)},
    )


def install(app: FastAPI) -> None:
    from sqlalchemy.exc import DBAPIError, DisconnectionError
    from sqlalchemy.exc import TimeoutError as PoolTimeoutError

    app.add_exception_handler(StarletteHTTPException, _http_error(app))
    for error in (DBAPIError, DisconnectionError, PoolTimeoutError):
        app.add_exception_handler(error, _database_error)
    app.add_exception_handler(RequestValidationError, _request_validation)
    app.add_exception_handler(CaseError, _spec_problem)
    app.add_exception_handler(IdempotencyConflictError, _idempotency)
    app.add_exception_handler(JobNotFoundError, _not_found)
    app.add_exception_handler(JobFinishedError, _finished)
    app.add_exception_handler(BrokerUnavailableError, _broker)
