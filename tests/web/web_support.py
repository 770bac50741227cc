"""Helpers of the browser tests: how the service under test is started, seeded and recorded.

Kept out of conftest.py so the test modules can import them by a name no other test folder uses.
"""

from __future__ import annotations

import os
import socket
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import httpx
import pytest

REPO = Path(__file__).resolve().parents[2]
ARTIFACTS = REPO / "artifacts" / "web"
CHROMIUM = Path(os.environ.get("TUBES_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
API_KEY = "web-test-key"
# The two window sizes of the issue: a laptop and a phone (iPhone 12-14 class, in CSS pixels).
DESKTOP = {"width": 1440, "height": 900}
PHONE = {"width": 390, "height": 844}
APP_FACTORY = "app.api.main:create_app"
UVICORN_ARGS = ("--host", "127.0.0.1", "--log-level", "warning")
WORKER_ARGS = ("--pool", "solo", "--loglevel", "warning", "--without-gossip", "--without-mingle", "--without-heartbeat")


# A page script's lines (inside an async function with ``m``, the Leaflet map, and ``frame``, a
# promise of the next animation frame): wait until the map's view has settled.
SETTLE_MAP_JS = """  // Until the map stays put over three frames (the result's fitBounds, a phone's folding panel),
  // no zoom animation running (setView does nothing during one, and the zoom changes at its end).
  m.stop();
  let last = '', same = 0;
  for (let i = 0; i < 120 && same < 3; i++) {
    await frame();
    const q = m.getContainer().getBoundingClientRect(), c = m.getCenter();
    const key = [q.left, q.top, q.width, q.height, c.lat, c.lng, m.getZoom(), m._animatingZoom].join();
    same = key === last && !m._animatingZoom ? same + 1 : 0; last = key;
  }
"""


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@dataclass
class LiveServer:
    """The running service: uvicorn of the real app and a Celery worker, and the store they share."""

    url: str
    store_url: str
    log_dir: Path

    def log(self) -> str:
        return "\n".join(
            f"--- {path.name}\n{path.read_text(errors='replace')[-3000:]}"
            for path in sorted(self.log_dir.glob("*.log"))
        )


def stop(proc: subprocess.Popen[bytes]) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


@dataclass(frozen=True)
class SeededJobs:
    finished: str  # a tube job the service itself ran
    failed: str
    running: str
    result: dict[str, Any]
    failed_error: str
    simulate: str  # a simulate job the service ran: the track with altitudes, the landing point
    montecarlo: str  # a Monte Carlo job the service ran: clouds, hulls, ellipses, means with CEP
    sensitivity: str  # a Sobol job the service ran: one Feature without geometry
    hulls_only: str  # hull Polygons and a cloud cut from the tube (untagged shapes still draw)
    not_geojson: str  # a result that is not a FeatureCollection at all
    future: str  # the tube plus issue 14's features: probability regions, zones, a track, times
    results: dict[str, dict[str, Any]]  # kind -> result, as the service stored it


def hulls_of(tube: dict[str, Any]) -> dict[str, Any]:
    """A result of hulls and clouds only (no rings), cut from a tube result."""
    features = [f for f in tube["features"] if f["properties"]["kind"] == "montecarlo"] + [
        {**f, "properties": {"kind": "hull", "altitude_m": f["properties"]["altitude_m"]}}
        for f in tube["features"]
        if f["properties"]["kind"] == "ring"
    ]
    return {"type": "FeatureCollection", "features": features}


# A tube small enough for a test (about 20 s on 2 cores, much of it numba compiling in the worker) yet
# real: three rings on the engine's common angular grid (the lowest on the ground), a Monte Carlo
# check, the track and the landing.
TEST_TUBE_JOB: dict[str, Any] = {
    "altitudes_m": [8000, 4000, 1000],  # down to CE-5's ground: the landing footprint
    "population": 10,
    "generations": 2,
    "n": 100,
    "seed": 1,
}


# The other kinds, as small as the service takes them: a few seconds each once numba is warm.
TEST_JOBS: dict[str, dict[str, Any]] = {
    "tube": TEST_TUBE_JOB,
    "simulate": {},
    "montecarlo": {"n": 100, "seed": 1},
    "sensitivity": {"n": 8, "seed": 1, "altitudes_m": [9000, 5000, 1000]},
}


def submit_job(server: LiveServer, kind: str, job: dict[str, Any]) -> str:
    """POST a CE-5 job of `kind` with job settings `job`; return its id."""
    headers = {"Authorization": f"Bearer {API_KEY}"}
    spec = httpx.get(f"{server.url}/api/v1/cases/ce5").raise_for_status().json()
    if job:
        spec["job"] = job
    created = httpx.post(f"{server.url}/api/v1/jobs", json={"kind": kind, "spec": spec}, headers=headers)
    assert created.status_code == 202, created.text
    return str(created.json()["id"])


def wait_for_result(server: LiveServer, job_id: str, timeout_s: float = 240) -> dict[str, Any]:
    """Wait for a job to succeed and return its result."""
    deadline = time.monotonic() + timeout_s
    while True:
        job = httpx.get(f"{server.url}/api/v1/jobs/{job_id}").json()
        if job["status"] == "succeeded":
            break
        if job["status"] in ("failed", "cancelled") or time.monotonic() > deadline:
            pytest.fail(f"job {job_id} did not succeed: {job}\n{server.log()}")
        time.sleep(0.5)
    return dict(httpx.get(f"{server.url}/api/v1/jobs/{job_id}/result").raise_for_status().json())


def run_jobs(server: LiveServer) -> dict[str, tuple[str, dict[str, Any]]]:
    """Submit one small job of every kind, wait for all; kind -> (id, result)."""
    ids = {kind: submit_job(server, kind, job) for kind, job in TEST_JOBS.items()}
    return {kind: (job_id, wait_for_result(server, job_id)) for kind, job_id in ids.items()}


def run_tube_job(server: LiveServer, timeout_s: float = 180) -> tuple[str, dict[str, Any]]:
    """Submit a small CE-5 tube job over the API, wait for the worker to finish it, return id and result."""
    job_id = submit_job(server, "tube", TEST_TUBE_JOB)
    return job_id, wait_for_result(server, job_id, timeout_s)


@dataclass
class PageRecord:
    """Everything a page asked for, and everything that went wrong on it."""

    requests: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    blocked: list[str] = field(default_factory=list)

    def foreign(self, allowed_hosts: tuple[str, ...] = ("127.0.0.1",)) -> list[str]:
        """Requests to any host other than ours (data: and blob: URLs stay in the page)."""
        out = []
        for url in self.requests:
            parts = urlsplit(url)
            if parts.scheme in ("data", "blob", "about"):
                continue
            if parts.scheme == "file" or parts.hostname not in allowed_hosts:
                out.append(url)
        return out


def block_network(context: Any, record: PageRecord) -> None:
    """Abort (and record) every request that would leave 127.0.0.1: the tests run as if offline."""

    def route(r: Any) -> None:
        parts = urlsplit(r.request.url)
        if parts.scheme in ("data", "blob", "about", "file") or parts.hostname == "127.0.0.1":
            r.continue_()
        else:
            record.blocked.append(r.request.url)
            r.abort()

    context.route("**/*", route)


def screenshot(pg: Any, name: str) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / name
    pg.screenshot(path=str(path))
    return path
