"""/api/v1/winds: import the day's sounding, CSV profile or forecast grid into the spec's wind and atmosphere."""

from __future__ import annotations

from functools import partial
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse
from starlette.datastructures import UploadFile

from app.api.deps import WriterDep
from app.api.errors import validation_error
from app.winds import FORMATS, ImportOptions, WindImportError, import_bytes
from app.winds.times import parse_utc

router = APIRouter(prefix="/winds", tags=["winds"])

_BODY = {
    "required": True,
    "description": "The file: its bytes as the body, or a multipart form with the file in the field `file`.",
    "content": {
        "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
        "text/plain": {"schema": {"type": "string"}},
        "multipart/form-data": {
            "schema": {
                "type": "object",
                "properties": {"file": {"type": "string", "format": "binary"}},
                "required": ["file"],
            }
        },
    },
}
_EXAMPLE = {
    "wind": {
        "altitudes_m": [966.3, 1460.6, 2917.9],
        "speed_mps": [2.06, 8.75, 15.95],
        "direction_from_deg": [300, 305, 290],
    },
    "atmosphere": {
        "model": "profile",
        "altitudes_m": [966.3, 1460.6, 2917.9],
        "density_kg_m3": [1.2216, 1.1373, 0.9691],
        "temperature_k": [255.25, 260.25, 251.65],
    },
    "provenance": {"format": "uwyo", "file": "sounding.html", "sha256": "...", "station": {"number": "53068"}},
}


@router.post(
    "/import",
    openapi_extra={"requestBody": _BODY},
    responses={
        200: {
            "description": "The spec's `wind` and `atmosphere` objects with provenance",
            "content": {"application/json": {"example": _EXAMPLE}},
        },
        422: {
            "description": "The file (or a parameter) cannot be imported: the message names the file, line or variable"
        },
    },
)
async def import_winds(
    request: Request,
    _: WriterDep,
    format: Annotated[str | None, Query(description=f"one of {', '.join(FORMATS)}; default: detected")] = None,
    lat: Annotated[float | None, Query(ge=-90.0, le=90.0, description="deployment latitude, deg")] = None,
    lon: Annotated[float | None, Query(ge=-180.0, le=360.0, description="deployment longitude, deg")] = None,
    time: Annotated[str | None, Query(max_length=64, description="deployment time, ISO 8601 (no zone = UTC)")] = None,
    ground_m: Annotated[float | None, Query(ge=-500.0, le=9000.0, description="ground altitude ASL, m")] = None,
    deployment_m: Annotated[float | None, Query(ge=0.0, le=60000.0, description="deployment altitude ASL, m")] = None,
    filename: Annotated[str | None, Query(max_length=255, description="the file's name, for provenance")] = None,
) -> Any:
    """Import a sounding, CSV profile, NetCDF or GRIB2 file: `wind`, `atmosphere` and `provenance` as the CLI prints."""
    if request.headers.get("content-type", "").startswith("multipart/form-data"):
        form = await request.form()
        upload = form.get("file")
        if not isinstance(upload, UploadFile):
            return validation_error(("body", "file"), "expected the file in a multipart field named 'file'")
        data = await upload.read()
        name = filename or upload.filename or "upload"
    else:
        data = await request.body()
        name = filename or "upload"
    if not data:
        return validation_error(("body",), "empty body; expected the file's content")
    try:
        when = parse_utc(time, name, "time") if time else None
    except WindImportError as exc:
        return validation_error(("query", "time"), exc.message)
    if format is not None and format not in FORMATS:
        return validation_error(("query", "format"), f"{format!r}; expected one of {', '.join(FORMATS)}")
    options = ImportOptions(format, lat, lon, when, ground_m, deployment_m)
    try:
        # Grids are read in a child process: ecCodes can abort on a corrupt GRIB file.
        result = await run_in_threadpool(partial(import_bytes, isolate=("netcdf", "grib")), data, name, options)
    except WindImportError as exc:
        return validation_error(("body", exc.where or "file"), str(exc), "wind_import_error")
    return JSONResponse(result.to_dict())
