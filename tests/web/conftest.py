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
    REPO,
    UVICORN_ARGS,
    WORKER_ARGS,
    LiveServer,
    PageRecord,
    SeededJobs,
    free_port,
    run_tube_job,
    stop,
    subsets_of,
)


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
    data_dir = tmp_path_factory.mktemp("tubes-web")
    store_url = f"sqlite:///{data_dir / 'tubes.sqlite'}"
    port = free_port()
    env = {
        **os.environ,
        "DATABASE_URL": store_url,
        "TUBES_DATA_DIR": str(data_dir),  # the embedded SQLite broker lives here too
        "TUBES_API_KEYS": API_KEY,
        "TUBES_TILE_URL": "",  # no basemap: every request must stay on 127.0.0.1
        "TUBES_SWEEP_INTERVAL_S": "0",  # jobs seeded as "running" must stay running
        "TUBES_TUBE_PART_SIZE": "8",  # a small tube in a few tasks, not dozens
    }
    env.pop("REDIS_URL", None)
    commands = {
        "uvicorn": [sys.executable, "-m", "uvicorn", "--factory", APP_FACTORY, *UVICORN_ARGS, "--port", str(port)],
        "worker": [sys.executable, "-m", "celery", "-A", "worker.celery_app", "worker", *WORKER_ARGS],
    }
    procs: list[subprocess.Popen[bytes]] = []
    server = LiveServer(f"http://127.0.0.1:{port}", store_url, data_dir)
    try:
        for name, command in commands.items():
            with (data_dir / f"{name}.log").open("w") as log:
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
    """A tube job run by the service, plus failed, running and odd-shaped jobs written to its JobStore.

    The worker cannot be made to fail or to hang half-way on cue, so those states are written through
    the real store, exactly as the worker would leave them.
    """
    from app.store import JobStore

    finished, result = run_tube_job(live_server)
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
    simulate_fc, montecarlo_fc = subsets_of(result)
    others = []
    for fc in (simulate_fc, montecarlo_fc, {"indices": {"S1": [0.5], "ST": [0.6]}}):
        job_id = running_job(0.5, "working")
        assert store.succeed(job_id, fc)
        others.append(job_id)
    store.dispose()
    return SeededJobs(finished, failed, running, result, error, *others)


@pytest.fixture(scope="session")
def browser(chromium_path: Path) -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    # Playwright gives every launch a fresh temporary profile (user-data-dir) of its own.
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(chromium_path), args=CHROMIUM_ARGS)
        yield browser
        browser.close()


@pytest.fixture()
def page(browser: Any) -> Iterator[tuple[Any, PageRecord]]:
    context = browser.new_context(viewport={"width": 1360, "height": 860}, accept_downloads=True)
    pg = context.new_page()
    pg.set_default_timeout(10_000)
    record = PageRecord()
    pg.on("request", lambda r: record.requests.append(r.url))
    pg.on("requestfailed", lambda r: record.failed.append(f"{r.url} {r.failure}"))
    pg.on("pageerror", lambda e: record.errors.append(str(e)))
    yield pg, record
    context.close()
