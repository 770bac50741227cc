"""/api/v1/cases: the built-in case, which is also the template of a job spec."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from fastapi.concurrency import run_in_threadpool

from app.api.deps import ReaderDep
from app.spec import Case

router = APIRouter(prefix="/cases", tags=["cases"])


def builtin_case(name: str) -> dict[str, Any]:
    from app.engine import load_case

    return load_case(name).to_dict()


@router.get("/ce5", responses={200: {"model": Case, "description": "The Chang'e-5 case"}})
async def get_ce5(request: Request, _: ReaderDep) -> dict[str, Any]:
    """The built-in Chang'e-5 case: POST it back as `spec` (optionally with `job` settings)."""
    cache: dict[str, Any] = request.app.state.case_cache
    if "ce5" not in cache:
        cache["ce5"] = await run_in_threadpool(builtin_case, "ce5")
    return cache["ce5"]
