"""B1: a worker that dies after taking a job's message but before claiming the job.

The message then sits in Redis's unacknowledged set for the visibility timeout (hours), and the
job would wait for the queued-job re-send (TUBES_REDISPATCH_QUEUED_AFTER_S, 600 s). Reproduced
with real processes: worker A's pool process is stopped (SIGSTOP), so A's consumer takes the
message and hands it to a process that never runs it; then the whole of A is killed (SIGKILL).
The job must start on worker B within 30 s.
"""

from __future__ import annotations

import signal
import time
from typing import Any

import pytest
from processes import descendants, signal_all
from service_stack import Stack, wait_job

pytestmark = pytest.mark.timeout(240)


def _redis(url: str) -> Any:
    import redis

    return redis.Redis.from_url(url)


def test_a_job_taken_by_a_worker_that_died_before_claiming_starts_elsewhere(
    make_stack: Any, redis_url: str, ce5: dict[str, Any]
) -> None:
    stack: Stack = make_stack(
        None, redis_url, TUBES_WORKER_HEARTBEAT_S="0.5", TUBES_WORKER_TIMEOUT_S="4"
    )  # the re-send of queued jobs stays at its default, 600 s: it must not be what rescues the job
    doomed = stack.start_worker(concurrency=1, label="doomed")
    stack.start_api()
    pool = descendants(doomed.popen.pid)
    assert pool, "the worker has no pool process"
    signal_all(pool, signal.SIGSTOP)  # A's consumer still takes messages; nothing of A runs them

    client = _redis(redis_url)
    unacked_before = client.hlen("unacked")  # other tests' killed workers may have left some
    with stack.client() as http:
        res = http.post("/api/v1/jobs", json={"kind": "simulate", "spec": ce5})
        assert res.status_code == 202, res.text
        job_id = res.json()["id"]
        deadline = time.monotonic() + 20
        while client.llen(stack.queue) > 0 or client.hlen("unacked") <= unacked_before:
            assert time.monotonic() < deadline, "worker A never took the message"
            time.sleep(0.1)
        time.sleep(1.0)  # A has the message; give its receipt (if any) time to be written
        assert http.get(f"/api/v1/jobs/{job_id}").json()["status"] == "queued"

        doomed.kill_group(signal.SIGKILL)
        killed_at = time.monotonic()
        stack.start_worker(concurrency=1, label="rescuer")
        started = wait_job(http, job_id, until=("running", "succeeded", "failed"), timeout_s=30, interval_s=0.2)
        waited_s = time.monotonic() - killed_at
        assert started.job["status"] in ("running", "succeeded"), (started.job, stack.logs())
        assert waited_s < 30, waited_s
        done = wait_job(http, job_id, timeout_s=60)
        assert done.job["status"] == "succeeded", (done.job, stack.logs())
        assert done.job["attempts"] == 1  # never claimed by A: this is its first run
    client.close()
