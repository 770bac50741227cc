"""Load test of GET /api/v1/jobs/{id}: N concurrent clients on loopback while a worker is busy.

By default it starts the service exactly as the README does (`tubes serve`: SQLite store, embedded
broker and worker, in a temporary directory), submits a long Monte Carlo job so that the worker is
computing throughout, and then runs the clients against that job's status. Prints one JSON object.

    python bench/load_api.py                      # 100 clients back to back (wrk), 3 runs of 15 s
    python bench/load_api.py --think-ms 100       # each client polls every 100 ms (asyncio client)
    python bench/load_api.py --status-cache-ttl 0 # without the status micro-cache
    python bench/load_api.py --url http://host:8000 --job-id ID   # an existing server
    python bench/load_api.py --per-job            # each client polls a job of its own (100 jobs)

Back-to-back clients are wrk's (Debian package `wrk`, one thread): written in C it costs a fraction
of the server's CPU per request, which matters on a 2-core machine that also runs the server and
the worker. Paced clients (a pause between requests) are a small asyncio HTTP/1.1 keep-alive
client, since wrk 4 cannot pace. Before the load, a sleeping probe measures how late this machine
wakes an idle process (on a shared virtual machine the hypervisor adds tens of milliseconds now
and then); no server can answer faster than that floor.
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

from machine import cpu_model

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

    def __init__(self, worker_concurrency: int | None, status_cache_ttl_s: float | None) -> None:
        self.dir = Path(tempfile.mkdtemp(prefix="tubes-load-"))
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        env = {k: v for k, v in os.environ.items() if k not in ("REDIS_URL", "DATABASE_URL")}
        env = {k: v for k, v in env.items() if not k.startswith("TUBES_")}
        if worker_concurrency:
            env["TUBES_WORKER_CONCURRENCY"] = str(worker_concurrency)
        if status_cache_ttl_s is not None:
            env["TUBES_STATUS_CACHE_TTL_S"] = str(status_cache_ttl_s)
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
    url: str, job_ids: list[str], clients: int, duration_s: float, warmup_s: float, think_s: float
) -> dict[str, Any]:
    """Client k polls job ``job_ids[k % len(job_ids)]``."""
    from urllib.parse import urlsplit

    parts = urlsplit(url)
    host, port = parts.hostname or "127.0.0.1", parts.port or 80
    start = time.perf_counter()
    record_from = start + warmup_s
    stop_at = record_from + duration_s
    latencies: list[float] = []
    errors: list[str] = []
    await asyncio.gather(
        *(
            client_loop(host, port, path, stop_at, record_from, think_s, latencies, errors)
            for path in (f"/api/v1/jobs/{job_ids[k % len(job_ids)]}" for k in range(clients))
        )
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


WRK_UNITS_MS = {"us": 1e-3, "ms": 1.0, "s": 1e3, "m": 6e4}


def _wrk_ms(text: str) -> float:
    """'4.61ms' -> 4.61; wrk prints us, ms, s or m."""
    for unit in ("us", "ms", "s", "m"):
        if text.endswith(unit):
            return round(float(text[: -len(unit)]) * WRK_UNITS_MS[unit], 2)
    raise ValueError(f"not a wrk duration: {text!r}")


WRK_ROTATE = """\
paths = {%s}
i = 0
request = function()
  i = i %% #paths + 1
  return wrk.format("GET", paths[i])
end
"""


def run_wrk(url: str, job_ids: list[str], clients: int, duration_s: float, threads: int = 1) -> dict[str, Any]:
    """One closed-loop wrk run (each connection sends its next request as soon as it has an answer).

    With several jobs, successive requests cycle through them (a wrk script): wrk cannot pin a
    connection to a path, but the server sees as many distinct jobs polled as there are ids.
    """
    target = f"{url}/api/v1/jobs/{job_ids[0]}"
    cmd = ["wrk", f"-t{threads}", f"-c{clients}", f"-d{duration_s:g}s", "--latency", "--timeout", "5s"]
    script: Path | None = None
    if len(job_ids) > 1:
        fd, name = tempfile.mkstemp(suffix=".lua")
        script = Path(name)
        with os.fdopen(fd, "w") as out_file:
            out_file.write(WRK_ROTATE % ", ".join(f'"/api/v1/jobs/{j}"' for j in job_ids))
        cmd += ["-s", str(script)]
    try:
        out = subprocess.run([*cmd, target], capture_output=True, text=True, check=True, timeout=duration_s + 60).stdout
    finally:
        if script is not None:
            script.unlink()
    result: dict[str, Any] = {"errors": 0}
    lines = out.splitlines()
    for i, line in enumerate(lines):
        words = line.split()
        if line.strip() == "Latency Distribution":
            for row in lines[i + 1 : i + 5]:
                pct, value = row.split()
                result[f"p{pct.rstrip('%')}_ms"] = _wrk_ms(value)
        elif words[:1] == ["Latency"]:
            result["mean_ms"], result["max_ms"] = _wrk_ms(words[1]), _wrk_ms(words[3])
        elif "requests in" in line:
            result["requests"] = int(words[0])
        elif line.startswith("Requests/sec:"):
            result["rps"] = round(float(words[1]), 1)
        elif line.strip().startswith("Socket errors:"):
            result["errors"] += sum(int(w.rstrip(",")) for w in words[3::2])
        elif line.strip().startswith("Non-2xx"):
            result["errors"] += int(words[-1])
    return result


def wake_up_stalls(duration_s: float = 5.0, late_ms: float = 10.0) -> dict[str, Any]:
    """How late this machine wakes a process sleeping 1 ms at a time: the floor under any p99."""
    stalls: list[float] = []
    end = time.perf_counter() + duration_s
    while (t0 := time.perf_counter()) < end:
        time.sleep(0.001)
        late = (time.perf_counter() - t0 - 0.001) * 1000
        if late > late_ms:
            stalls.append(late)
    return {
        "duration_s": duration_s,
        f"wake_ups_late_over_{late_ms:g}_ms": len(stalls),
        "max_late_ms": round(max(stalls, default=0.0), 1),
        "time_lost_share": round(sum(stalls) / 1000 / duration_s, 4),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--url", help="an existing server (default: start `tubes serve` in a temp dir)")
    parser.add_argument("--job-id", help="job to poll on an existing server")
    parser.add_argument("--key", help="API key of an existing server (to submit the busy job)")
    parser.add_argument("--clients", type=int, default=100)
    parser.add_argument("--duration", type=float, default=15.0, help="measured seconds")
    parser.add_argument("--warmup", type=float, default=2.0)
    parser.add_argument("--think-ms", type=float, default=0.0, help="pause between a client's requests")
    parser.add_argument("--repeat", type=int, default=3, help="runs (each after its own warm-up)")
    parser.add_argument("--client", choices=["auto", "wrk", "asyncio"], default="auto", help="auto: wrk if no pause")
    parser.add_argument("--status-cache-ttl", type=float, default=None, help="TUBES_STATUS_CACHE_TTL_S of the server")
    parser.add_argument("--worker-concurrency", type=int, default=None, help="embedded worker processes")
    parser.add_argument("--mc-n", type=int, default=200_000, help="Monte Carlo runs of the busy job")
    parser.add_argument("--per-job", action="store_true", help="each client polls a job of its own (queued)")
    args = parser.parse_args()

    client = args.client
    if client == "auto":
        client = "wrk" if args.think_ms == 0 and shutil.which("wrk") else "asyncio"
    if client == "wrk" and args.think_ms:
        parser.error("wrk cannot pause between requests: use --client asyncio with --think-ms")
    service = Service(args.worker_concurrency, args.status_cache_ttl) if args.url is None else None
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
        job_ids = [job_id]
        if args.per_job:
            # Queued behind the busy job: each client's own job, none of them cached for another.
            case = http_json("GET", url + "/api/v1/cases/ce5")
            case["job"] = {"n": args.mc_n, "seed": 2}
            job_ids = [
                http_json("POST", url + "/api/v1/jobs", {"kind": "montecarlo", "spec": case}, key)["id"]
                for _ in range(args.clients)
            ]
        stalls = wake_up_stalls()
        runs = []
        for _ in range(args.repeat):
            if client == "wrk":
                run_wrk(url, job_ids, args.clients, args.warmup)  # warm-up, not recorded
                runs.append(run_wrk(url, job_ids, args.clients, args.duration))
            else:
                runs.append(_run_asyncio(url, job_ids, args))
        job = http_json("GET", f"{url}/api/v1/jobs/{job_id}")
        if service is not None and key:
            for jid in dict.fromkeys([job_id, *job_ids]):
                http_json("DELETE", f"{url}/api/v1/jobs/{jid}", key=key)
    finally:
        if service is not None:
            service.stop()
    print(
        json.dumps(
            {
                "benchmark": "api_latency",
                "endpoint": "GET /api/v1/jobs/{id}",
                "clients": args.clients,
                "jobs_polled": len(job_ids),
                "think_ms": args.think_ms,
                "client": "wrk, 1 thread" if client == "wrk" else "asyncio (uvloop), 1 process",
                "duration_s": args.duration,
                "runs": runs,
                "p50_ms_median": statistics.median(r["p50_ms"] for r in runs),
                "p99_ms_median": statistics.median(r["p99_ms"] for r in runs),
                "p99_ms_worst": max(r["p99_ms"] for r in runs),
                "rps_median": statistics.median(r["rps"] for r in runs),
                "errors": sum(r["errors"] for r in runs),
                "status_cache_ttl_s": args.status_cache_ttl if args.status_cache_ttl is not None else "default",
                "machine_wake_up_stalls_before_load": stalls,
                "worker_busy": job["status"] == "running",
                "busy_job_progress": job["progress"],
                "server": "tubes serve (uvicorn, 1 process; SQLite store; embedded worker)" if service else url,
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


def _run_asyncio(url: str, job_ids: list[str], args: argparse.Namespace) -> dict[str, Any]:
    load = run_load(url, job_ids, args.clients, args.duration, args.warmup, args.think_ms / 1000)
    try:  # uvloop (a uvicorn[standard] dependency) halves the client's own CPU per request
        import uvloop

        return uvloop.run(load)
    except ImportError:
        return asyncio.run(load)


if __name__ == "__main__":
    main()
