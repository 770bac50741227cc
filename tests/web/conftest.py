"""Browser tests of the map: Debian's chromium driven by Playwright, against the real running service.

One service for the session (uvicorn of `app.api.main:create_app` and a Celery worker, sharing a
SQLite store and the embedded broker in a temp dir, no basemap) and one browser; each test gets a
fresh page. The finished tube job is one the service ran from a POST; failed, running and odd-shaped
jobs are written through the same real `JobStore`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from web_support import (
    API_KEY,
    APP_FACTORY,
    CHROMIUM,
    CHROMIUM_ARGS,
    DESKTOP,
    PHONE,
    REPO,
    UVICORN_ARGS,
    WORKER_ARGS,
    LiveServer,
    PageRecord,
    SeededJobs,
    block_network,
    free_port,
    hulls_of,
    run_jobs,
    stop,
)
from web_synthetic import with_future_features


@pytest.fixture(scope="session")
def chromium_path() -> Path:
    if not CHROMIUM.exists():
        if os.environ.get("CI"):
            pytest.fail(f"{CHROMIUM} is missing: CI must `apt-get install -y chromium`")
        pytest.skip(f"{CHROMIUM} not installed (apt-get install -y chromium)")
    return CHROMIUM


@pytest.fixture(scope="session")
def live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """uvicorn of the real app on a free loopback port plus one Celery worker, embedded broker, no basemap."""
    yield from _serve(tmp_path_factory, "tubes-web", with_worker=True, extra={})


@pytest.fixture(scope="session")
def brokerless_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """The app with REDIS_URL at a port where nothing listens: a submission gets the real 503."""
    dead_redis = f"redis://127.0.0.1:{free_port()}/0"
    yield from _serve(tmp_path_factory, "tubes-web-503", with_worker=False, extra={"REDIS_URL": dead_redis})


def _serve(
    tmp_path_factory: pytest.TempPathFactory, name: str, *, with_worker: bool, extra: dict[str, str]
) -> Iterator[LiveServer]:
    data_dir = tmp_path_factory.mktemp(name)
    store_url = f"sqlite:///{data_dir / 'tubes.sqlite'}"
    port = free_port()
    env = {
        **os.environ,
        "DATABASE_URL": store_url,
        "TUBES_DATA_DIR": str(data_dir),  # the embedded SQLite broker lives here too
        "TUBES_API_KEYS": API_KEY,
        "TUBES_TILE_URL": "",  # no basemap: every request must stay on 127.0.0.1
        "TUBES_SWEEP_INTERVAL_S": "0",  # jobs seeded as "running" must stay running
    }
    env.pop("REDIS_URL", None)
    env.update(extra)
    commands = {
        "uvicorn": [sys.executable, "-m", "uvicorn", "--factory", APP_FACTORY, *UVICORN_ARGS, "--port", str(port)],
    }
    if with_worker:
        commands["worker"] = [sys.executable, "-m", "celery", "-A", "worker.celery_app", "worker", *WORKER_ARGS]
    procs: list[subprocess.Popen[bytes]] = []
    server = LiveServer(f"http://127.0.0.1:{port}", store_url, data_dir)
    try:
        for proc_name, command in commands.items():
            with (data_dir / f"{proc_name}.log").open("w") as log:
                procs.append(subprocess.Popen(command, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT))
        deadline = time.monotonic() + 60  # the app imports and warms the engine before it answers
        while True:
            if any(proc.poll() is not None for proc in procs):
                pytest.fail(f"the service exited early:\n{server.log()}")
            try:
                if httpx.get(server.url + "/api/v1/config", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"uvicorn did not answer within 60 s:\n{server.log()}")
            time.sleep(0.2)
        yield server
    finally:
        for proc in procs:
            stop(proc)


@pytest.fixture(scope="session")
def seeded(live_server: LiveServer) -> SeededJobs:
    """A job of every kind run by the service, plus failed, running and odd-shaped jobs in its JobStore.

    The worker cannot be made to fail or to hang half-way on cue, so those states are written through
    the real store, exactly as the worker would leave them; so is a tube with the features issue 14
    will add (probability regions, zones, a track, crossing times), which no job makes yet.
    """
    from app.store import JobStore

    ran = run_jobs(live_server)
    finished, result = ran["tube"]
    store = JobStore(live_server.store_url)
    spec: dict[str, Any] = {"name": "ce5"}

    def running_job(progress: float, stage: str) -> str:
        job_id = str(uuid.uuid4())
        store.create_job(job_id, "tube", spec)
        assert store.claim(job_id, "web-tests", stale_after_s=3600, max_attempts=3) is not None
        store.report_progress(job_id, progress, stage)
        return job_id

    failed = running_job(0.3, "subproblems")
    error = "ValueError: deployment altitude below the ground"
    assert store.fail(failed, error)
    running = running_job(0.42, "generation 42")
    others = []
    for fc in (hulls_of(result), {"indices": {"S1": [0.5], "ST": [0.6]}}, with_future_features(result)):
        job_id = running_job(0.5, "working")
        assert store.succeed(job_id, fc)
        others.append(job_id)
    store.dispose()
    return SeededJobs(
        finished,
        failed,
        running,
        result,
        error,
        ran["simulate"][0],
        ran["montecarlo"][0],
        ran["sensitivity"][0],
        *others,
        results={kind: res for kind, (_, res) in ran.items()},
    )


@pytest.fixture(scope="session")
def browser(chromium_path: Path) -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    # Playwright gives every launch a fresh temporary profile (user-data-dir) of its own.
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(chromium_path), args=CHROMIUM_ARGS)
        yield browser
        browser.close()


def _page(browser: Any, viewport: dict[str, int], **options: Any) -> Iterator[tuple[Any, PageRecord]]:
    # Every page runs with the network blocked: a request off 127.0.0.1 is aborted and recorded.
    context = browser.new_context(viewport=viewport, accept_downloads=True, **options)
    record = PageRecord()
    block_network(context, record)
    pg = context.new_page()
    pg.set_default_timeout(10_000)
    pg.on("request", lambda r: record.requests.append(r.url))
    pg.on("requestfailed", lambda r: record.failed.append(f"{r.url} {r.failure}"))
    pg.on("pageerror", lambda e: record.errors.append(str(e)))
    yield pg, record
    context.close()


@pytest.fixture()
def page(browser: Any) -> Iterator[tuple[Any, PageRecord]]:
    """A 1440x900 laptop window."""
    yield from _page(browser, DESKTOP)


@pytest.fixture()
def phone(browser: Any) -> Iterator[tuple[Any, PageRecord]]:
    """A 390x844 phone: touch, mobile viewport."""
    yield from _page(browser, PHONE, has_touch=True, is_mobile=True, device_scale_factor=2)


@pytest.fixture(params=["desktop", "phone"])
def any_page(request: pytest.FixtureRequest, browser: Any) -> Iterator[tuple[Any, PageRecord]]:
    """The same test at both window sizes of the issue."""
    if request.param == "desktop":
        yield from _page(browser, DESKTOP)
    else:
        yield from _page(browser, PHONE, has_touch=True, is_mobile=True, device_scale_factor=2)
