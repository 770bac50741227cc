"""A PostgreSQL outage (a private server of the test's own, stopped and started again).

B2: idle workers that take queued tasks while the database is down must not acknowledge them
after a failed claim (the jobs would wait for the 600 s re-send); after the outage the queue
drains normally and nothing is lost. B3: meanwhile every API call that reads the database is a
503 with Retry-After, never a 500, and /health names what is down without the driver's message.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Iterator
from typing import Any

import pytest
from private_postgres import PrivatePostgres
from processes import descendants, signal_all
from service_stack import Stack, wait_job

pytestmark = pytest.mark.timeout(300)
N_JOBS = 8
OUTAGE_S = 8.0


@pytest.fixture()
def private_pg() -> Iterator[PrivatePostgres]:
    server = PrivatePostgres()
    server.start()
    yield server
    server.destroy()


def _api_calls_during_outage(stack: Stack, job_id: str, spec: dict[str, Any]) -> dict[str, int]:
    import httpx

    seen: dict[str, int] = {}
    unknown = "00000000-0000-4000-8000-000000000000"
    with stack.client() as http:
        calls = {
            "list": lambda: http.get("/api/v1/jobs"),
            "status": lambda: http.get(f"/api/v1/jobs/{unknown}"),
            "result": lambda: http.get(f"/api/v1/jobs/{job_id}/result"),
            "map": lambda: http.get(f"/api/v1/jobs/{job_id}/map.html"),
            "cancel": lambda: http.delete(f"/api/v1/jobs/{unknown}"),
            "submit": lambda: http.post("/api/v1/jobs", json={"kind": "simulate", "spec": spec}),
        }
        for name, call in calls.items():
            res: httpx.Response = call()
            seen[name] = res.status_code
            if res.status_code == 503:
                assert int(res.headers["retry-after"]) > 0, name
        health = http.get("/api/v1/health")
        seen["health"] = health.status_code
        body = health.text
        assert health.json()["database"] == "unavailable", body
        for leak in ("127.0.0.1", str(stack.store_url.rsplit(":", 1)[-1].split("/")[0]), "psycopg", "connection"):
            assert leak not in body, (leak, body)
    return seen


# "patient": the worker's store waits the outage out; "hands back": it gives up after 1 s and the
# task goes back to the queue unacknowledged (celery Reject, requeue), again and again until it is over.
@pytest.mark.parametrize("db_retry_s", ["300", "1"], ids=["patient", "hands back"])
def test_a_database_outage_loses_no_task_and_answers_503(
    private_pg: PrivatePostgres, make_stack: Any, redis_url: str, ce5: dict[str, Any], db_retry_s: str
) -> None:
    # The queued-job re-send stays at its default, 600 s: it must not be what saves the jobs.
    stack: Stack = make_stack(private_pg.url, redis_url, TUBES_WORKER_DB_RETRY_S=db_retry_s)
    worker = stack.start_worker(concurrency=1)
    stack.start_api()
    with stack.client() as http:
        warm = http.post("/api/v1/jobs", json={"kind": "simulate", "spec": ce5}).json()["id"]
        assert wait_job(http, warm, timeout_s=90).job["status"] == "succeeded", stack.logs()
        # The worker has its store now (it waits at start-up for a database that is not there).
        # Hold it while the jobs are queued, so that it meets the outage with all of them waiting.
        held = [worker.popen.pid, *descendants(worker.popen.pid)]
        signal_all(held, signal.SIGSTOP)
        ids = []
        for _ in range(N_JOBS):
            res = http.post("/api/v1/jobs", json={"kind": "simulate", "spec": ce5})
            assert res.status_code == 202, res.text
            ids.append(res.json()["id"])

    private_pg.stop()
    signal_all(held, signal.SIGCONT)  # an idle worker with a full queue and no database
    outage_started = time.monotonic()
    seen = _api_calls_during_outage(stack, ids[0], ce5)
    assert all(code == 503 for code in seen.values()), str(seen)
    time.sleep(max(0.0, OUTAGE_S - (time.monotonic() - outage_started)))
    private_pg.start()
    restarted = time.monotonic()

    with stack.client() as http:
        finished = {}
        for job_id in ids:
            left_s = 60 - (time.monotonic() - restarted)
            job = wait_job(http, job_id, timeout_s=max(left_s, 1.0), interval_s=0.25).job
            finished[job_id] = job["status"]
        assert list(finished.values()) == ["succeeded"] * N_JOBS, (finished, stack.logs())
        assert all(http.get(f"/api/v1/jobs/{j}").json()["attempts"] == 1 for j in ids)
    assert time.monotonic() - restarted < 60
