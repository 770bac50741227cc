"""A PostgreSQL outage with jobs queued: how many are lost, and how long until all have finished.

Runs a private PostgreSQL (initdb under /tmp, a free port; the machine's own is never touched),
the API and one Celery worker (real processes, as the tests start them: tests/worker/service_stack),
submits ``--jobs`` simulate jobs while the worker is held (SIGSTOP) so that they are all queued,
stops PostgreSQL, lets the worker go on (it takes tasks with no database behind it), starts
PostgreSQL again after ``--outage-s``, and waits for every job. Prints one JSON object.

    python bench/db_outage.py --redis-url redis://127.0.0.1:6379/5 --jobs 20 --outage-s 10
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import signal
import sys
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any

from machine import cpu_model

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "worker"))
sys.path.insert(0, str(REPO))

from private_postgres import PrivatePostgres  # noqa: E402
from processes import descendants, signal_all  # noqa: E402
from service_stack import Stack, wait_job  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--jobs", type=int, default=20)
    parser.add_argument("--outage-s", type=float, default=10.0)
    parser.add_argument("--concurrency", type=int, default=1, help="worker pool processes")
    parser.add_argument("--redis-url", default=os.environ.get("TUBES_TEST_REDIS_URL", "redis://127.0.0.1:6379/15"))
    parser.add_argument("--deadline-s", type=float, default=180.0, help="give up waiting after the restart")
    args = parser.parse_args()

    workdir = Path(tempfile.mkdtemp(prefix="tubes-outage-"))
    pg = PrivatePostgres()
    pg.start()
    stack = Stack(name=uuid.uuid4().hex[:8], workdir=workdir, store_url=pg.url, redis_url=args.redis_url)
    codes: dict[str, int] = {}
    try:
        worker = stack.start_worker(concurrency=args.concurrency)
        stack.start_api()
        with stack.client() as http:
            case = http.get("/api/v1/cases/ce5").json()
            warm = http.post("/api/v1/jobs", json={"kind": "simulate", "spec": case}).json()["id"]
            assert wait_job(http, warm, timeout_s=120).job["status"] == "succeeded", stack.logs()
            held = [worker.popen.pid, *descendants(worker.popen.pid)]
            signal_all(held, signal.SIGSTOP)
            ids = [
                http.post("/api/v1/jobs", json={"kind": "simulate", "spec": case}).json()["id"]
                for _ in range(args.jobs)
            ]
            pg.stop()
            stopped = time.monotonic()
            signal_all(held, signal.SIGCONT)
            for name, path in (("status", f"/api/v1/jobs/{ids[-1]}?x=1"), ("list", "/api/v1/jobs"),
                               ("health", "/api/v1/health")):  # fmt: skip
                codes[name] = http.get(path).status_code
            time.sleep(max(0.0, args.outage_s - (time.monotonic() - stopped)))
            pg.start()
            restarted = time.monotonic()
            finished_after: list[float] = []
            status: dict[str, str] = {}
            for job_id in ids:
                left = args.deadline_s - (time.monotonic() - restarted)
                try:
                    job = wait_job(http, job_id, timeout_s=max(left, 1.0), interval_s=0.2).job
                    status[job_id] = job["status"]
                    finished_after.append(time.monotonic() - restarted)
                except AssertionError:
                    status[job_id] = "still " + http.get(f"/api/v1/jobs/{job_id}").json()["status"]
            attempts = [http.get(f"/api/v1/jobs/{j}").json()["attempts"] for j in ids]
    finally:
        stack.stop()
        pg.destroy()
        shutil.rmtree(workdir, ignore_errors=True)
    values = list(status.values())
    result: dict[str, Any] = {
        "benchmark": "db_outage",
        "jobs": args.jobs,
        "outage_s": args.outage_s,
        "worker_concurrency": args.concurrency,
        "succeeded": values.count("succeeded"),
        "failed": values.count("failed"),
        "lost": sum(1 for v in values if v.startswith("still")),
        "all_finished_within_s_of_restart": round(max(finished_after), 1) if finished_after else None,
        "max_attempts": max(attempts),
        "api_during_outage": codes,
        "machine": {
            "cpus": os.cpu_count(),
            "cpu_model": cpu_model(),
            "python": platform.python_version(),
            "load_average_1m_at_end": round(os.getloadavg()[0], 2),
        },
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
