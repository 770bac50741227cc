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
APP_FACTORY = "app.api.main:create_app"
UVICORN_ARGS = ("--host", "127.0.0.1", "--log-level", "warning")
WORKER_ARGS = ("--pool", "solo", "--loglevel", "warning", "--without-gossip", "--without-mingle", "--without-heartbeat")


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
    simulate: str  # a LineString and a landing Point only
    montecarlo: str  # cloud MultiPoints and hull Polygons, no rings
    sensitivity: str  # a result that is not GeoJSON at all


def subsets_of(tube: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The shapes of a simulate and a Monte Carlo result, cut from a tube result."""
    features = tube["features"]
    simulate = [f for f in features if f["properties"]["kind"] in ("nominal", "landing")]
    montecarlo = [f for f in features if f["properties"]["kind"] == "montecarlo"] + [
        {**f, "properties": {"kind": "hull", "altitude_m": f["properties"]["altitude_m"]}}
        for f in features
        if f["properties"]["kind"] == "ring"
    ]
    return (
        {"type": "FeatureCollection", "features": simulate},
        {"type": "FeatureCollection", "features": montecarlo},
    )


# A tube small enough for a test (about 20 s on 2 cores, much of it numba compiling in the worker) yet
# real: three rings on the engine's common angular grid, a Monte Carlo check, the track and the landing.
TEST_TUBE_JOB: dict[str, Any] = {
    "altitudes_m": [8000, 5000, 2500],
    "population": 10,
    "generations": 2,
    "n": 100,
    "seed": 1,
}


def run_tube_job(server: LiveServer, timeout_s: float = 180) -> tuple[str, dict[str, Any]]:
    """Submit a small CE-5 tube job over the API, wait for the worker to finish it, return id and result."""
    headers = {"Authorization": f"Bearer {API_KEY}"}
    spec = httpx.get(f"{server.url}/api/v1/cases/ce5").raise_for_status().json()
    spec["job"] = TEST_TUBE_JOB
    created = httpx.post(f"{server.url}/api/v1/jobs", json={"kind": "tube", "spec": spec}, headers=headers)
    assert created.status_code == 202, created.text
    job_id = str(created.json()["id"])
    deadline = time.monotonic() + timeout_s
    while True:
        job = httpx.get(f"{server.url}/api/v1/jobs/{job_id}").json()
        if job["status"] == "succeeded":
            break
        if job["status"] in ("failed", "cancelled") or time.monotonic() > deadline:
            pytest.fail(f"the tube job did not succeed: {job}\n{server.log()}")
        time.sleep(0.5)
    return job_id, httpx.get(f"{server.url}/api/v1/jobs/{job_id}/result").raise_for_status().json()


@dataclass
class PageRecord:
    """Everything a page asked for, and everything that went wrong on it."""

    requests: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)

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


def screenshot(pg: Any, name: str) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / name
    pg.screenshot(path=str(path))
    return path
