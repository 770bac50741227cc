"""The app factory: ``app.api.main:create_app(settings=None) -> FastAPI``.

Everything the app needs (store, Celery client, sweeper) is built here, per app, and hung on
``app.state``; the lifespan creates the tables, warms the engine import and runs the sweeper.
"""

from __future__ import annotations

import gc
import importlib
import logging
import time
from collections.abc import AsyncIterator, Awaitable, Callable, MutableMapping
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from fastapi.concurrency import run_in_threadpool
from fastapi.middleware.cors import CORSMiddleware

from app.api import errors, openapi
from app.api.events import JobWatcher
from app.api.keys import KeyRing
from app.api.routes import cases, events, health, jobs, ogc, tracks, winds
from app.api.status_cache import StatusCache, StatusCacheMiddleware, StatusHits, send_body
from app.changes import channel_name
from app.config import Settings, ensure_api_keys, get_settings
from app.jobs import JobService, Sweeper, make_celery
from app.store import JobStore

log = logging.getLogger(__name__)

API_PREFIX = "/api/v1"
# Young collections between middle-generation ones (CPython's default is 10, about 0.25 s of polls).
GC_MIDDLE_THRESHOLD = 100
DESCRIPTION = """\
Reachable tubes of a parachute-descending reentry capsule (Chang'e-5 by default).

Submit a job (`simulate`, `montecarlo`, `sensitivity`, `tube`) with the case from
`GET /api/v1/cases/ce5` as its `spec`, poll `GET /api/v1/jobs/{id}`, then fetch
`GET /api/v1/jobs/{id}/result` (GeoJSON, `?format=kml` or `?format=csv`).
Writes need `Authorization: Bearer <API key>`.
"""


class TubesAPI(FastAPI):
    """FastAPI with the status poll's cache hits answered before its middleware stack.

    A hit (app.api.status_cache) needs nothing the stack does: FastAPI's telemetry check and
    Starlette's error and body-limit layers, each a coroutine and a ``send`` wrapper per request,
    cost as much as the hit itself (measured: 19.6 us per cached poll through the stack, 3 us
    here). So ``__call__`` serves the hits that no layer would change and hands everything else
    to the stack, where :class:`StatusCacheMiddleware` still serves the rest of the hits: requests
    with an ``Origin`` header when CORS is on (CORS must add its headers), an app mounted under a
    ``root_path``, and every request while OpenTelemetry is configured (FastAPI then records each
    one; checked once a second, not per request).
    """

    status_hits: StatusHits | None = None
    cors: bool = False
    _telemetry_checked_at = -float("inf")
    _telemetry_on = False

    async def __call__(
        self,
        scope: MutableMapping[str, Any],
        receive: Callable[[], Awaitable[MutableMapping[str, Any]]],
        send: Callable[[MutableMapping[str, Any]], Awaitable[None]],
    ) -> None:
        hits = self.status_hits
        if hits is not None and scope["type"] == "http" and not self.root_path and not scope.get("root_path"):
            body = hits.hit(scope, decline_cross_origin=self.cors)
            if body is not None and not self._telemetry_enabled():
                await send_body(send, body)
                return
        await super().__call__(scope, receive, send)

    def _telemetry_enabled(self) -> bool:
        now = time.monotonic()
        if now - self._telemetry_checked_at >= 1.0:
            native = getattr(self, "_native_telemetry", None)
            self._telemetry_on = bool(native is not None and native.enabled())
            self._telemetry_checked_at = now
        return self._telemetry_on


def _warm_engine() -> None:
    # The engine's first import takes over a second (numpy, scipy, numba); pay it before the first POST.
    try:
        importlib.import_module("app.engine")
        importlib.import_module("app.engine.montecarlo")
        importlib.import_module("app.engine.reach")
    except Exception as exc:
        log.warning("engine import failed at start-up: %s", exc)


def _include_web(app: FastAPI) -> None:
    # The browser map (app/api/web.py) is optional: a checkout without it still serves the API.
    try:
        module = importlib.import_module("app.api.web")
    except ModuleNotFoundError as exc:
        if exc.name != "app.api.web":
            raise
        return
    app.include_router(module.router)


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the API app. With no API key configured, one is generated (see ``app.state.generated_api_key``)."""
    settings, generated = ensure_api_keys(settings or get_settings())
    if generated:
        log.warning("TUBES_API_KEYS is not set; writes need this generated key: %s", generated)
    store = JobStore(settings.store_url)
    celery = make_celery(settings, main="tubes-api")
    service = JobService(settings, store, celery)
    sweeper = Sweeper(service, settings.sweep_interval_s)

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        await run_in_threadpool(store.create_schema)
        await run_in_threadpool(_warm_engine)
        # numpy, scipy and numba leave a large heap of long-lived objects; freezing them keeps
        # every later full collection from walking it (those pauses were the p99 of status polls).
        gc.collect()
        gc.freeze()
        # With CPython's default thresholds, what the status cache and the watcher hold for a
        # fraction of a second (answers, records) outlived two young collections, reached the old
        # generation and filled it to a full collection every 3 s under 100 polling clients, each a
        # pause of 20 to 60 ms: the per-job p99. Kept ten times longer in the middle generation,
        # they die there (measured: 0 to 1 full collections in 15 s instead of 5; a young threshold
        # of 50,000 instead made one young collection of 40 ms).
        young, _middle, oldest = gc.get_threshold()
        gc.set_threshold(young, GC_MIDDLE_THRESHOLD, oldest)
        sweeper.start()
        if settings.status_cache_ttl_s > 0:
            state.watcher.start()  # keeps polled jobs' cached status fresh (and feeds the event streams)
        try:
            yield
        finally:
            await state.watcher.close()
            sweeper.stop()
            store.dispose()

    app = TubesAPI(
        title="Reachable tubes",
        version="0.1.0",
        description=DESCRIPTION,
        lifespan=lifespan,
        max_body_size=settings.max_body_bytes,
        # /docs and /redoc are served by app/api/web.py from vendored Swagger UI and Redoc (no CDN).
        docs_url=None,
        redoc_url=None,
    )
    state: Any = app.state
    state.settings = settings
    state.store = store
    state.service = service
    state.sweeper = sweeper
    state.celery = celery
    state.generated_api_key = generated
    state.keyring = KeyRing(settings.api_keys, settings.api_keys_file)
    state.case_cache = {}
    state.status_cache = StatusCache(settings.status_cache_ttl_s)
    # Refresh a little more often than the cache's TTL, so a polled job's entry is renewed before
    # it expires and polls keep hitting the cache.
    refresh_s = min(settings.events_interval_s, 0.8 * settings.status_cache_ttl_s or settings.events_interval_s)
    notices = (settings.redis_url, channel_name(settings.queue, settings.store_url)) if settings.redis_url else None
    state.watcher = JobWatcher(store, state.status_cache, refresh_s, notices=notices)

    hits = StatusHits(
        state.status_cache,
        prefix=f"{API_PREFIX}/jobs/",
        read_requires_key=settings.read_requires_key,
        keyring=state.keyring,
    )
    app.status_hits = hits if settings.status_cache_ttl_s > 0 else None  # TubesAPI's fast path
    app.cors = bool(settings.cors_origins)
    # Added before CORS, so that CORS wraps it and cached answers carry the CORS headers too.
    app.add_middleware(StatusCacheMiddleware, hits=hits)
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["GET", "POST", "DELETE", "OPTIONS"],
            allow_headers=["Authorization", "Content-Type", "Idempotency-Key"],
            expose_headers=["Location", "Idempotent-Replayed"],
        )
    errors.install(app)
    app.include_router(jobs.router, prefix=API_PREFIX)
    app.include_router(events.router, prefix=API_PREFIX)
    app.include_router(cases.router, prefix=API_PREFIX)
    app.include_router(health.router, prefix=API_PREFIX)
    app.include_router(winds.router, prefix=API_PREFIX)
    app.include_router(tracks.router, prefix=API_PREFIX)
    app.include_router(ogc.router)
    # /health at the root too, for load balancers and container health checks.
    app.add_api_route("/health", health.health, include_in_schema=False)
    _include_web(app)
    openapi.install(app)
    return app
