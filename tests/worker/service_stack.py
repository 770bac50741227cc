"""Real service parts for the tests: Redis, PostgreSQL, Celery worker and uvicorn subprocesses.

Each `Stack` is one deployment: a store URL, a broker (Redis, or the embedded SQLite file) and a
queue name of its own, so stacks never see each other's messages. The API and the workers are
separate processes started exactly as in production (`app.server.run`, `celery -A worker.celery_app`),
each worker in its own session so that a test can SIGKILL the whole worker (main process and pool).
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import pytest

REPO = Path(__file__).resolve().parents[2]
REDIS_URL = os.environ.get("TUBES_TEST_REDIS_URL", "redis://127.0.0.1:6379/15")
PG_URL = os.environ.get("TUBES_TEST_PG_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test")
API_KEY = "service-test-key"
FINAL = ("succeeded", "failed", "cancelled")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@dataclass
class Proc:
    """A subprocess with its log file."""

    popen: subprocess.Popen[bytes]
    log_path: Path

    def log(self, tail: int = 6000) -> str:
        return self.log_path.read_text(errors="replace")[-tail:]

    def alive(self) -> bool:
        return self.popen.poll() is None

    def kill_group(self, sig: int = signal.SIGKILL) -> None:
        """Signal the process and every child it forked (a Celery worker and its pool)."""
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.popen.pid, sig)
        self.popen.wait(timeout=30)

    def stop(self) -> None:
        if not self.alive():
            return
        os.killpg(self.popen.pid, signal.SIGTERM)
        try:
            self.popen.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.kill_group()


@dataclass
class Stack:
    """One deployment of the service (store, broker, queue) and the processes started for it."""

    name: str
    workdir: Path
    store_url: str
    redis_url: str | None
    extra_env: dict[str, str] = field(default_factory=dict)
    procs: list[Proc] = field(default_factory=list)
    api_url: str = ""

    @property
    def queue(self) -> str:
        return f"tubes-test-{self.name}"

    def env(self) -> dict[str, str]:
        env = {
            k: v for k, v in os.environ.items() if k not in ("REDIS_URL", "DATABASE_URL") and not k.startswith("TUBES_")
        }
        env.update(
            {
                "DATABASE_URL": self.store_url,
                "TUBES_DATA_DIR": str(self.workdir / "var"),
                "TUBES_QUEUE": self.queue,
                "TUBES_API_KEYS": API_KEY,
                # Short clocks so that a dead worker is noticed within seconds, not minutes.
                "TUBES_HEARTBEAT_INTERVAL_S": "0.5",
                "TUBES_HEARTBEAT_TIMEOUT_S": "4",
                "TUBES_SWEEP_INTERVAL_S": "0.5",
                "TUBES_EMBEDDED_WORKER": "false",
                "PYTHONUNBUFFERED": "1",
            }
        )
        if self.redis_url:
            env["REDIS_URL"] = self.redis_url
        env.update(self.extra_env)
        return env

    def _spawn(self, args: list[str], log_name: str, env: dict[str, str] | None = None) -> Proc:
        log_path = self.workdir / log_name
        with log_path.open("ab") as log:
            popen = subprocess.Popen(
                args, cwd=REPO, env=env or self.env(), stdout=log, stderr=subprocess.STDOUT, start_new_session=True
            )
        proc = Proc(popen, log_path)
        self.procs.append(proc)
        return proc

    def start_api(self, timeout_s: float = 60.0) -> str:
        """uvicorn (through app.server.run) on a free loopback port; returns its base URL."""
        port = free_port()
        self._spawn([sys.executable, "-c", f"from app.server import run; run('127.0.0.1', {port})"], f"api-{port}.log")
        self.api_url = f"http://127.0.0.1:{port}"
        wait_http(self.api_url + "/api/v1/health", self.procs[-1], timeout_s)
        return self.api_url

    def start_worker(self, concurrency: int = 1, label: str = "w", timeout_s: float = 60.0, **env: str) -> Proc:
        """A Celery worker on this stack's queue, returned once it is consuming (``env``: more variables)."""
        args = [
            sys.executable, "-m", "celery", "-A", "worker.celery_app", "worker",
            "--pool", "prefork", "--concurrency", str(concurrency), "--queues", self.queue,
            "--hostname", f"{label}-{uuid.uuid4().hex[:6]}@%h",
            "--without-gossip", "--without-mingle", "--without-heartbeat", "--loglevel", "INFO",
        ]  # fmt: skip
        proc = self._spawn(args, f"worker-{label}-{len(self.procs)}.log", {**self.env(), **env} if env else None)
        deadline = time.monotonic() + timeout_s
        while " ready." not in proc.log(tail=10**9):
            if not proc.alive():
                pytest.fail(f"worker exited with {proc.popen.returncode}:\n{proc.log()}")
            if time.monotonic() > deadline:
                pytest.fail(f"worker not ready within {timeout_s} s:\n{proc.log()}")
            time.sleep(0.2)
        return proc

    def client(self, **kwargs: Any) -> httpx.Client:
        return httpx.Client(
            base_url=self.api_url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=30.0, **kwargs
        )

    def logs(self) -> str:
        return "\n".join(f"--- {p.log_path.name}\n{p.log(3000)}" for p in self.procs)

    def stop(self) -> None:
        for proc in reversed(self.procs):
            proc.stop()
        if self.redis_url:
            import redis

            client = redis.Redis.from_url(self.redis_url)
            client.delete(self.queue)
            client.close()


def wait_http(url: str, proc: Proc, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        if not proc.alive():
            pytest.fail(f"server exited with {proc.popen.returncode}:\n{proc.log()}")
        try:
            if httpx.get(url, timeout=2).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        if time.monotonic() > deadline:
            pytest.fail(f"{url} did not answer within {timeout_s} s:\n{proc.log()}")
        time.sleep(0.2)


@dataclass
class Polled:
    """A job polled until it finished, with every progress value seen on the way."""

    job: dict[str, Any]
    progress: list[float]
    statuses: list[str]


def wait_job(
    client: httpx.Client,
    job_id: str,
    *,
    until: tuple[str, ...] = FINAL,
    timeout_s: float = 120.0,
    interval_s: float = 0.2,
    stop: Callable[[dict[str, Any]], bool] | None = None,
) -> Polled:
    """Poll GET /jobs/{id} until its status is in ``until`` (or ``stop(job)`` is true)."""
    progress: list[float] = []
    statuses: list[str] = []
    deadline = time.monotonic() + timeout_s
    while True:
        res = client.get(f"/api/v1/jobs/{job_id}")
        assert res.status_code == 200, res.text
        job = res.json()
        progress.append(job["progress"])
        statuses.append(job["status"])
        if job["status"] in until or (stop is not None and stop(job)):
            return Polled(job, progress, statuses)
        if time.monotonic() > deadline:
            raise AssertionError(f"job {job_id} still {job['status']} after {timeout_s} s: {job}")
        time.sleep(interval_s)
