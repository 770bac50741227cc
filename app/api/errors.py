"""Error responses: every client mistake becomes a 4xx whose message names the problem.

FastAPI's default 422 handler echoes the offending input, which breaks on NaN or infinity (they are
not JSON) and can echo megabytes; this one keeps ``loc``, ``msg`` and ``type`` only.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from app.jobs import BrokerUnavailableError, JobFinishedError, JobNotFoundError
from app.spec import CaseError
from app.store import IdempotencyConflictError


def _clean(errors: Iterable[Any]) -> list[dict[str, Any]]:
    out = []
    for err in errors:
        loc = [part if isinstance(part, int | str) else str(part) for part in err.get("loc", ())]
        out.append({"loc": loc, "msg": str(err.get("msg", "invalid")), "type": str(err.get("type", "value_error"))})
    return out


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


def install(app: FastAPI) -> None:
    app.add_exception_handler(RequestValidationError, _request_validation)
    app.add_exception_handler(CaseError, _spec_problem)
    app.add_exception_handler(IdempotencyConflictError, _idempotency)
    app.add_exception_handler(JobNotFoundError, _not_found)
    app.add_exception_handler(JobFinishedError, _finished)
    app.add_exception_handler(BrokerUnavailableError, _broker)
