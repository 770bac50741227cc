"""Server-sent events under load: N subscribers on one job, how late each progress event arrives.

Starts API processes (uvicorn through `app.server.run`, SQLite store, no worker) in a temporary
directory, submits one job, opens the subscribers (raw asyncio HTTP connections, split evenly over
the API processes), then plays the worker itself: it claims the job in the store and writes a
progress value every ``--write-interval-s``, noting the wall-clock time of each commit, and ends
the job. Every subscriber records when each progress value reached it. Prints one JSON object:
the delay from store write to delivery (p50, p99, max over every subscriber and event), how many
events were delivered of those written, and whether every one arrived within 1 s.

    python bench/sse.py                              # 100 subscribers, 1 API process, 30 writes
    python bench/sse.py --subscribers 300 --api-processes 2
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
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

from machine import cpu_model

REPO = Path(__file__).resolve().parents[1]
KEY = "bench-sse-key"


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def start_api(workdir: Path, store_url: str, interval_s: float | None) -> tuple[subprocess.Popen[bytes], str]:
    port = free_port()
    env = {k: v for k, v in os.environ.items() if k not in ("REDIS_URL", "DATABASE_URL") and not k.startswith("TUBES_")}
    env.update(
        {"DATABASE_URL": store_url, "TUBES_DATA_DIR": str(workdir / "var"), "TUBES_API_KEYS": KEY,
         "TUBES_EMBEDDED_WORKER": "false", "TUBES_SWEEP_INTERVAL_S": "0", "PYTHONUNBUFFERED": "1"}
    )  # fmt: skip
    if interval_s is not None:
        env["TUBES_EVENTS_INTERVAL_S"] = str(interval_s)
    log = (workdir / f"api-{port}.log").open("wb")
    proc = subprocess.Popen(
        [sys.executable, "-c", f"from app.server import run; run('127.0.0.1', {port})"],
        cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 90
    while True:
        try:
            urllib.request.urlopen(url + "/api/v1/health", timeout=2)
            return proc, url
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError((workdir / f"api-{port}.log").read_text()) from None
            time.sleep(0.3)


async def subscriber(url: str, job_id: str, received: dict[float, float], ready: asyncio.Event) -> None:
    """One SSE client: progress value -> time.time() when its event was complete."""
    host, port = url.removeprefix("http://").split(":")
    reader, writer = await asyncio.open_connection(host, int(port))
    writer.write(
        f"GET /api/v1/jobs/{job_id}/events HTTP/1.1\r\nHost: {host}:{port}\r\nAccept: text/event-stream\r\n"
        f"Authorization: Bearer {KEY}\r\n\r\n".encode()
    )
    data: list[str] = []
    try:
        while True:
            line = await reader.readline()
            if not line:
                return
            text = line.decode().rstrip("\r\n")
            if text.startswith("data: "):
                data.append(text[6:])
            elif text == "" and data:
                now = time.time()
                event = json.loads("".join(data))
                data = []
                received.setdefault(float(event["progress"]), now)
                ready.set()
                if event["status"] in ("succeeded", "failed", "cancelled"):
                    return
            # chunk sizes, headers, `retry:` and keep-alive comments are skipped
    finally:
        writer.close()


async def run(args: argparse.Namespace, urls: list[str], job_id: str, store: Any) -> dict[str, Any]:
    received: list[dict[float, float]] = [{} for _ in range(args.subscribers)]
    readies = [asyncio.Event() for _ in range(args.subscribers)]
    tasks = [
        asyncio.create_task(subscriber(urls[i % len(urls)], job_id, received[i], readies[i]))
        for i in range(args.subscribers)
    ]
    await asyncio.wait_for(asyncio.gather(*(r.wait() for r in readies)), timeout=60)  # all have the first state
    loop = asyncio.get_running_loop()
    assert await loop.run_in_executor(None, lambda: store.claim(job_id, "bench", stale_after_s=60, max_attempts=3))
    written: dict[float, float] = {}
    for k in range(1, args.writes + 1):
        fraction = round(k / (args.writes + 1), 6)
        await loop.run_in_executor(None, store.report_progress, job_id, fraction, "montecarlo: simulate")
        written[fraction] = time.time()
        await asyncio.sleep(args.write_interval_s)
    await loop.run_in_executor(None, lambda: store.succeed(job_id, {"type": "FeatureCollection", "features": []}))
    written[1.0] = time.time()
    await asyncio.wait_for(asyncio.gather(*tasks), timeout=60)
    delays = [got[p] - t for got in received for p, t in written.items() if p in got]
    missing = sum(1 for got in received for p in written if p not in got)
    delays_ms = sorted(d * 1000 for d in delays)

    def pct(q: float) -> float:
        return round(delays_ms[min(len(delays_ms) - 1, int(q / 100 * len(delays_ms)))], 1)

    return {
        "events_written": len(written),
        "deliveries": len(delays),
        "deliveries_expected": len(written) * args.subscribers,
        "missing": missing,
        "delay_p50_ms": pct(50),
        "delay_p99_ms": pct(99),
        "delay_max_ms": round(delays_ms[-1], 1),
        "delay_mean_ms": round(statistics.fmean(delays_ms), 1),
        "all_within_1s": missing == 0 and delays_ms[-1] < 1000,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--subscribers", type=int, default=100)
    parser.add_argument("--api-processes", type=int, default=1)
    parser.add_argument("--writes", type=int, default=30, help="progress writes (plus the final state)")
    parser.add_argument("--write-interval-s", type=float, default=0.5, help="the workers' progress cadence")
    parser.add_argument("--events-interval-s", type=float, default=None, help="TUBES_EVENTS_INTERVAL_S (0.25)")
    parser.add_argument("--database-url", help="store URL (default: a SQLite file in the temp dir)")
    args = parser.parse_args()

    sys.path.insert(0, str(REPO))
    from app.store import JobStore

    workdir = Path(tempfile.mkdtemp(prefix="tubes-sse-"))
    store_url = args.database_url or f"sqlite:///{workdir / 'tubes.sqlite'}"
    procs: list[subprocess.Popen[bytes]] = []
    try:
        urls = []
        for _ in range(args.api_processes):
            proc, url = start_api(workdir, store_url, args.events_interval_s)
            procs.append(proc)
            urls.append(url)
        case = json.loads(urllib.request.urlopen(urls[0] + "/api/v1/cases/ce5").read())
        req = urllib.request.Request(
            urls[0] + "/api/v1/jobs", data=json.dumps({"kind": "simulate", "spec": case}).encode(), method="POST",
            headers={"Content-Type": "application/json", "Authorization": f"Bearer {KEY}"},
        )  # fmt: skip
        job_id = json.loads(urllib.request.urlopen(req).read())["id"]
        store = JobStore(store_url)
        try:
            result = asyncio.run(run(args, urls, job_id, store))
        finally:
            store.dispose()
    finally:
        for proc in procs:
            proc.send_signal(signal.SIGTERM)
        for proc in procs:
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
        shutil.rmtree(workdir, ignore_errors=True)
    print(
        json.dumps(
            {
                "benchmark": "sse_delivery",
                "endpoint": "GET /api/v1/jobs/{id}/events",
                "subscribers": args.subscribers,
                "api_processes": args.api_processes,
                "write_interval_s": args.write_interval_s,
                "events_interval_s": args.events_interval_s if args.events_interval_s is not None else 0.25,
                "store": "sqlite" if args.database_url is None else args.database_url.split(":")[0],
                **result,
                "machine": {
                    "cpus": os.cpu_count(),
                    "cpu_model": cpu_model(),
                    "python": platform.python_version(),
                    "load_average_1m_at_end": round(os.getloadavg()[0], 2),
                },
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
