"""The browser map: the single page at `/`, its static files, its settings, and the standalone export.

Routes are thin: the page itself is plain files in ``web/`` (no build step, Leaflet vendored), and the
standalone map is built by `app.mapexport.build_map_html`.
"""

from __future__ import annotations

import re
from html import escape
from pathlib import Path as FsPath
from typing import Annotated, Any, TypedDict

from fastapi import APIRouter, Depends, HTTPException, Query, Request
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse

from app.api.deps import JobId, ReaderDep, SettingsDep, StoreDep, find_job
from app.mapexport import DEFAULT_ATTRIBUTION, build_map_html

WEB_DIR = FsPath(__file__).resolve().parents[2] / "web"

router = APIRouter()


def get_tile_url(settings: SettingsDep) -> str:
    """Basemap tile URL template of this app's settings; "" means no basemap."""
    return settings.tile_url.strip()


TileUrl = Annotated[str, Depends(get_tile_url)]


@router.get("/", include_in_schema=False)
def index() -> FileResponse:
    """The map page."""
    return FileResponse(WEB_DIR / "index.html", media_type="text/html", headers={"Cache-Control": "no-cache"})


@router.get("/web/{path:path}", include_in_schema=False)
def static_file(path: str) -> FileResponse:
    """Files of the page (app.js, style.css, vendored Leaflet)."""
    root = WEB_DIR.resolve()
    target = (root / path).resolve()
    if not target.is_relative_to(root) or not target.is_file():
        raise HTTPException(status_code=404, detail=f"no such file: {path}")
    return FileResponse(target, headers={"Cache-Control": "no-cache"})


_FAVICON = "/web/vendor/swagger-ui/favicon-32x32.png"


class _DocPage(TypedDict):
    openapi_url: str
    title: str


def _doc_page(request: Request, what: str) -> _DocPage:
    """What both documentation pages take: the OpenAPI document's URL and the page title."""
    return {"openapi_url": request.app.openapi_url or "/openapi.json", "title": f"{request.app.title} - {what}"}


@router.get("/docs", include_in_schema=False)
def swagger_ui(request: Request) -> HTMLResponse:
    """Swagger UI of the API, from the vendored swagger-ui-dist (works offline)."""
    return get_swagger_ui_html(
        **_doc_page(request, "API"),
        swagger_js_url="/web/vendor/swagger-ui/swagger-ui-bundle.js",
        swagger_css_url="/web/vendor/swagger-ui/swagger-ui.css",
        swagger_favicon_url=_FAVICON,
        # The validator badge would send the document to an outside validator service.
        swagger_ui_parameters={"validatorUrl": None},
    )


@router.get("/redoc", include_in_schema=False)
def redoc(request: Request) -> HTMLResponse:
    """Redoc reference of the API, from the vendored redoc bundle (works offline, no web fonts)."""
    return get_redoc_html(
        **_doc_page(request, "API reference"),
        redoc_js_url="/web/vendor/redoc/redoc.standalone.js",
        redoc_favicon_url=_FAVICON,
        with_google_fonts=False,
    )


@router.get("/api/v1/config", tags=["web"])
def web_config(tile_url: TileUrl) -> dict[str, Any]:
    """Settings the browser map needs: the basemap tile URL ("" = none) and its attribution."""
    return {
        "tile_url": tile_url,
        "tile_attribution": DEFAULT_ATTRIBUTION if tile_url else "",
    }


def _message_page(status_code: int, title: str, message: str) -> HTMLResponse:
    body = (
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>"
        f"{escape(title)}</title></head><body style='font-family:system-ui,sans-serif;margin:2em'>"
        f"<h1>{escape(title)}</h1><p>{escape(message)}</p></body></html>"
    )
    return HTMLResponse(body, status_code=status_code)


@router.get(
    "/api/v1/jobs/{job_id}/map.html",
    response_class=HTMLResponse,
    tags=["jobs"],
    responses={404: {"description": "no such job"}, 409: {"description": "job has no result yet or failed"}},
)
def job_map_html(
    job_id: JobId,
    store: StoreDep,
    reader: ReaderDep,
    tile_url: TileUrl,
    download: Annotated[bool, Query(description="send as an attachment")] = False,
) -> HTMLResponse:
    """A standalone map of a finished job that opens offline (Leaflet inlined), for mailing or archiving."""
    job = find_job(store, job_id, reader)  # full record: the result is needed
    if job is None:
        return _message_page(404, "No such job", f"There is no job with id {job_id}.")
    if job.status != "succeeded" or not isinstance(job.result, dict):
        if job.status == "failed":
            detail = f"Job {job_id} failed: {job.error or 'no error message recorded'}."
        elif job.status == "cancelled":
            detail = f"Job {job_id} was cancelled; it has no result."
        elif job.status == "succeeded":
            detail = f"Job {job_id} finished without a map result."
        else:
            percent = round(100 * float(job.progress or 0))
            detail = f"Job {job_id} is {job.status} ({percent} %); try again when it has finished."
        return _message_page(409, "No map yet", detail)
    if job.result.get("type") != "FeatureCollection":
        return _message_page(409, "No map for this job", f"Job {job_id} ({job.kind}) has no geographic result.")
    page = build_map_html(job.result, tile_url or None, title=f"{job.kind} job {job_id}")
    safe_name = re.sub(r"[^\w.-]", "_", job_id)
    headers = {"Content-Disposition": f'attachment; filename="job-{safe_name}.html"'} if download else None
    return HTMLResponse(page, headers=headers)
