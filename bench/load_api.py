"""Load test of GET /api/v1/jobs/{id}: N concurrent clients on loopback while a worker is busy.

By default it starts the service exactly as the README does (`tubes serve`: SQLite store, embedded
broker and worker, in a temporary directory), submits a long Monte Carlo job so that the worker is
computing throughout, and then runs the clients against that job's status. Prints one JSON object.

    python bench/load_api.py                      # 100 clients, 15 s, each polling every 100 ms
    python bench/load_api.py --think-ms 0         # closed loop: as fast as the server answers
    python bench/load_api.py --url http://host:8000 --job-id ID   # an existing server

The clients are a small asyncio HTTP/1.1 keep-alive client rather than httpx or locust: on a 2-core
machine that also runs the server and the worker, a heavier client would measure itself.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import random
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def http_json(method: str, url: str, body: Any = None, key: str | None = None) -> Any:
    data = json.dumps(body).encode() if body is not None else None
    req = urllib.request.Request(url, data=data, method=method)
    req.add_header("Content-Type", "application/json")
    if key:
        req.add_header("Authorization", f"Bearer {key}")
    with urllib.request.urlopen(req, timeout=30) as res:
        return json.loads(res.read())


class Service:
    """`tubes serve` in a temporary directory, with no settings (the README's command)."""

    def __init__(self, worker_concurrency: int | None) -> None:
        self.dir = Path(tempfile.mkdtemp(prefix="tubes-load-"))
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        env = {k: v for k, v in os.environ.items() if k not in ("REDIS_URL", "DATABASE_URL")}
        env = {k: v for k, v in env.items() if not k.startswith("TUBES_")}
        if worker_concurrency:
            env["TUBES_WORKER_CONCURRENCY"] = str(worker_concurrency)
        env["PYTHONUNBUFFERED"] = "1"
        self.log = (self.dir / "serve.log").open("wb")
        tubes = str(Path(sys.executable).with_name("tubes"))
        self.proc = subprocess.Popen(
            [tubes, "serve", "--port", str(self.port)],
            cwd=self.dir,
            env=env,
            stdout=self.log,
            stderr=subprocess.STDOUT,
        )
        deadline = time.monotonic() + 90
        while True:
            try:
                http_json("GET", self.url + "/api/v1/health")
                break
            except OSError:
                if self.proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError((self.dir / "serve.log").read_text()) from None
                time.sleep(0.3)
        text = (self.dir / "serve.log").read_text()
        self.key = text.split("Authorization: Bearer ", 1)[1].split()[0]

    def stop(self) -> None:
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.log.close()
        shutil.rmtree(self.dir, ignore_errors=True)


async def client_loop(
    host: str,
    port: int,
    path: str,
    stop_at: float,
    record_from: float,
    think_s: float,
    out: list[float],
    errors: list[str],
) -> None:
    reader, writer = await asyncio.open_connection(host, port)
    request = f"GET {path} HTTP/1.1\r\nHost: {host}:{port}\r\nAccept: application/json\r\n\r\n".encode()
    if think_s:
        await asyncio.sleep(random.uniform(0, think_s))  # spread the clients over the period
    try:
        while time.perf_counter() < stop_at:
            t0 = time.perf_counter()
            writer.write(request)
            status_line = await reader.readline()
            length = 0
            while True:
                line = await reader.readline()
                if line in (b"\r\n", b""):
                    break
                name, _, value = line.partition(b":")
                if name.strip().lower() == b"content-length":
                    length = int(value)
            await reader.readexactly(length)
            t1 = time.perf_counter()
            if not status_line.startswith(b"HTTP/1.1 200"):
                errors.append(status_line.decode(errors="replace").strip())
            elif t0 >= record_from:
                out.append(t1 - t0)
            if think_s:
                await asyncio.sleep(max(0.0, think_s - (t1 - t0)))
    except (OSError, asyncio.IncompleteReadError) as exc:
        errors.append(repr(exc))
    finally:
        writer.close()


async def run_load(
    url: str, job_id: str, clients: int, duration_s: float, warmup_s: float, think_s: float
) -> dict[str, Any]:
    from urllib.parse import urlsplit

    parts = urlsplit(url)
    host, port = parts.hostname or "127.0.0.1", parts.port or 80
    path = f"/api/v1/jobs/{job_id}"
    start = time.perf_counter()
    record_from = start + warmup_s
    stop_at = record_from + duration_s
    latencies: list[float] = []
    errors: list[str] = []
    await asyncio.gather(
        *(client_loop(host, port, path, stop_at, record_from, think_s, latencies, errors) for _ in range(clients))
    )
    lat_ms = sorted(x * 1000 for x in latencies)
    if not lat_ms:
        raise RuntimeError(f"no successful request; errors: {errors[:5]}")

    def pct(p: float) -> float:
        return round(lat_ms[min(len(lat_ms) - 1, int(p / 100 * len(lat_ms)))], 2)

    return {
        "requests": len(lat_ms),
        "errors": len(errors),
        "error_samples": errors[:3],
        "rps": round(len(lat_ms) / duration_s, 1),
        "p50_ms": pct(50),
        "p90_ms": pct(90),
        "p99_ms": pct(99),
        "max_ms": round(lat_ms[-1], 2),
        "mean_ms": round(statistics.fmean(lat_ms), 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--url", help="an existing server (default: start `tubes serve` in a temp dir)")
    parser.add_argument("--job-id", help="job to poll on an existing server")
    parser.add_argument("--key", help="API key of an existing server (to submit the busy job)")
    parser.add_argument("--clients", type=int, default=100)
    parser.add_argument("--duration", type=float, default=15.0, help="measured seconds")
    parser.add_argument("--warmup", type=float, default=2.0)
    parser.add_argument("--think-ms", type=float, default=100.0, help="pause between a client's requests")
    parser.add_argument("--worker-concurrency", type=int, default=None, help="embedded worker processes")
    parser.add_argument("--mc-n", type=int, default=200_000, help="Monte Carlo runs of the busy job")
    args = parser.parse_args()

    service = Service(args.worker_concurrency) if args.url is None else None
    url = args.url or service.url  # type: ignore[union-attr]
    key = args.key or (service.key if service else None)
    try:
        job_id = args.job_id
        if job_id is None:
            case = http_json("GET", url + "/api/v1/cases/ce5")
            case["job"] = {"n": args.mc_n, "seed": 1}
            job_id = http_json("POST", url + "/api/v1/jobs", {"kind": "montecarlo", "spec": case}, key)["id"]
            deadline = time.monotonic() + 60
            while http_json("GET", f"{url}/api/v1/jobs/{job_id}")["status"] != "running":
                if time.monotonic() > deadline:
                    raise RuntimeError("the busy job never started")
                time.sleep(0.2)
        load = run_load(url, job_id, args.clients, args.duration, args.warmup, args.think_ms / 1000)
        try:  # uvloop (a uvicorn[standard] dependency) halves the client's own CPU per request
            import uvloop

            result = uvloop.run(load)
        except ImportError:
            result = asyncio.run(load)
        job = http_json("GET", f"{url}/api/v1/jobs/{job_id}")
        if service is not None and key:
            http_json("DELETE", f"{url}/api/v1/jobs/{job_id}", key=key)
    finally:
        if service is not None:
            service.stop()
    print(
        json.dumps(
            {
                "benchmark": "api_latency",
                "endpoint": "GET /api/v1/jobs/{id}",
                "clients": args.clients,
                "think_ms": args.think_ms,
                "duration_s": args.duration,
                **result,
                "worker_busy": job["status"] == "running",
                "busy_job_progress": job["progress"],
                "server": "tubes serve (uvicorn, 1 process; SQLite store; embedded worker)" if service else url,
                "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "system": platform.system()},
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
