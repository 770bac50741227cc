"""How soon a running job is seen alive, and how soon a cancel frees its worker (worker/pacing.py).

Starts `tubes serve` as the README does (embedded broker and worker, one worker process, SQLite),
submits a large Monte Carlo job, and while it runs polls its status for ``--watch`` seconds: the
age of its heartbeat (``timings.heartbeat_at``) and the gaps between progress rises. Then it
cancels the job and times how long until a simulate job submitted right after has finished (the
single worker slot is free only once the cancelled task has stopped). Prints one JSON object.

    python bench/pacing.py                 # n = 200,000, watch 20 s
    python bench/pacing.py --watch 5       # a quick check
"""

from __future__ import annotations

import argparse
import json
import os
import time
from datetime import datetime

from load_api import Service, http_json


def _age_s(stamp: str | None) -> float | None:
    if not stamp:
        return None
    return time.time() - datetime.fromisoformat(stamp.replace("Z", "+00:00")).timestamp()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n", type=int, default=200_000, help="Monte Carlo runs of the busy job")
    parser.add_argument("--watch", type=float, default=20.0, help="seconds of polling while it runs")
    args = parser.parse_args()
    service = Service(worker_concurrency=1, status_cache_ttl_s=0)
    url, key = service.url, service.key
    try:
        case = http_json("GET", url + "/api/v1/cases/ce5")
        busy = http_json(
            "POST", url + "/api/v1/jobs", {"kind": "montecarlo", "spec": {**case, "job": {"n": args.n}}}, key
        )
        job_url = f"{url}/api/v1/jobs/{busy['id']}"
        deadline = time.monotonic() + 120
        while http_json("GET", job_url)["status"] != "running":
            if time.monotonic() > deadline:
                raise RuntimeError("the busy job never started")
            time.sleep(0.1)
        claimed = time.monotonic()
        while http_json("GET", job_url)["progress"] <= 0:  # the engine's import and first piece
            if time.monotonic() > deadline:
                raise RuntimeError("the busy job never reported progress")
            time.sleep(0.1)
        first_progress_s = time.monotonic() - claimed
        ages: list[float] = []
        rises: list[float] = []
        last_progress, last_rise = -1.0, time.monotonic()
        end = time.monotonic() + args.watch
        while time.monotonic() < end:
            job = http_json("GET", job_url)
            age = _age_s(job["timings"]["heartbeat_at"])
            if age is not None:
                ages.append(age)
            if job["progress"] > last_progress:
                now = time.monotonic()
                if last_progress >= 0:
                    rises.append(now - last_rise)
                last_progress, last_rise = job["progress"], now
            time.sleep(0.1)
        t0 = time.monotonic()
        http_json("DELETE", job_url, key=key)
        nxt = http_json("POST", url + "/api/v1/jobs", {"kind": "simulate", "spec": case}, key)
        while http_json("GET", f"{url}/api/v1/jobs/{nxt['id']}")["status"] not in ("succeeded", "failed"):
            if time.monotonic() - t0 > 300:
                raise RuntimeError("the slot was never freed")
            time.sleep(0.05)
        freed_s = time.monotonic() - t0
    finally:
        service.stop()
    ages.sort()
    print(
        json.dumps(
            {
                "benchmark": "paced_work",
                "montecarlo_n": args.n,
                "watched_s": args.watch,
                "heartbeat_age_s": {
                    "p50": round(ages[len(ages) // 2], 2) if ages else None,
                    "max": round(ages[-1], 2) if ages else None,
                },
                "claim_to_first_progress_s": round(first_progress_s, 2),
                "progress_rise_gap_s": {"max": round(max(rises), 2) if rises else None, "rises": len(rises)},
                "cancel_to_next_job_done_s": round(freed_s, 2),
                "load_average_1m_at_end": round(os.getloadavg()[0], 2),
                "cpus": os.cpu_count(),
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
