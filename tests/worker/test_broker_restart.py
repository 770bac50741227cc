"""A broker that restarts empty loses no accepted job: the job store, not Redis, is the record.

The test runs a Redis server of its own (no persistence, like this machine's), so that killing it
touches nothing else.
"""

from __future__ import annotations

import shutil
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from service_stack import Stack, free_port, wait_job

pytestmark = pytest.mark.timeout(300)


class RedisServer:
    """redis-server on a free loopback port that keeps nothing on disk."""

    def __init__(self, workdir: Path) -> None:
        exe = shutil.which("redis-server")
        if exe is None:
            pytest.skip("redis-server is not installed")
        self.exe = exe
        self.workdir = workdir
        self.port = free_port()
        self.url = f"redis://127.0.0.1:{self.port}/0"
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> None:
        args = [self.exe, "--port", str(self.port), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no"]
        self.proc = subprocess.Popen(args, cwd=self.workdir, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        import redis

        client = redis.Redis.from_url(self.url, socket_connect_timeout=1)
        deadline = time.monotonic() + 10
        while True:
            try:
                client.ping()
                break
            except redis.ConnectionError:
                assert time.monotonic() < deadline, "redis-server did not start"
                time.sleep(0.1)
        client.close()

    def kill(self) -> None:
        assert self.proc is not None
        self.proc.kill()
        self.proc.wait(timeout=10)

    def queued_messages(self, queue: str) -> int:
        import redis

        client = redis.Redis.from_url(self.url)
        try:
            return int(client.llen(queue))
        finally:
            client.close()


@pytest.fixture()
def own_redis(tmp_path: Path) -> Iterator[RedisServer]:
    server = RedisServer(tmp_path)
    server.start()
    yield server
    if server.proc is not None and server.proc.poll() is None:
        server.kill()


def test_jobs_queued_in_a_broker_that_restarts_empty_still_run(
    own_redis: RedisServer, make_stack: Any, ce5: dict[str, Any]
) -> None:
    # own_redis first: fixtures are torn down in reverse, and the stack's clean-up talks to Redis.
    # A job still queued after 2 s is re-sent by the API's sweeper (default 600 s).
    stack: Stack = make_stack(None, own_redis.url, TUBES_REDISPATCH_QUEUED_AFTER_S="2")
    stack.start_api()
    with stack.client() as client:
        accepted = []
        for seed in (1, 2):
            res = client.post("/api/v1/jobs", json={"kind": "simulate", "spec": {**ce5, "job": {"seed": seed}}})
            assert res.status_code == 202, res.text
            accepted.append(res.json()["id"])
        assert own_redis.queued_messages(stack.queue) >= 2  # no worker yet: the messages wait in Redis

        own_redis.kill()
        assert client.get("/api/v1/health").status_code == 503
        # While the broker is down a submission is refused outright, never accepted and then lost.
        res = client.post("/api/v1/jobs", json={"kind": "simulate", "spec": ce5})
        assert res.status_code == 503, res.text

        own_redis.start()  # empty: the two messages are gone
        assert own_redis.queued_messages(stack.queue) == 0
        stack.start_worker(concurrency=1)
        for job_id in accepted:
            done = wait_job(client, job_id, timeout_s=120)
            assert done.job["status"] == "succeeded", (done.job, stack.logs())
        assert client.get("/api/v1/health").status_code == 200


def test_a_running_job_finishes_across_a_broker_restart(
    own_redis: RedisServer, make_stack: Any, ce5: dict[str, Any]
) -> None:
    stack: Stack = make_stack(None, own_redis.url, TUBES_REDISPATCH_QUEUED_AFTER_S="2")
    stack.start_api()
    stack.start_worker(concurrency=1)
    with stack.client() as client:
        spec = {**ce5, "job": {"n": 3000, "seed": 3, "altitudes_m": [3000]}}
        res = client.post("/api/v1/jobs", json={"kind": "montecarlo", "spec": spec})
        assert res.status_code == 202, res.text
        job_id = res.json()["id"]
        wait_job(client, job_id, until=("running", "succeeded", "failed"), interval_s=0.1)
        own_redis.kill()
        time.sleep(1.0)
        own_redis.start()
        done = wait_job(client, job_id, timeout_s=180)
        assert done.job["status"] == "succeeded", (done.job, stack.logs())
        assert done.job["attempts"] == 1, stack.logs()  # it ran through: nothing was thrown away
        # The worker reconnected: a job submitted after the restart runs too.
        res = client.post("/api/v1/jobs", json={"kind": "simulate", "spec": ce5})
        assert res.status_code == 202, res.text
        after = wait_job(client, res.json()["id"], timeout_s=120)
        assert after.job["status"] == "succeeded", (after.job, stack.logs())


def test_a_fanned_out_tube_finishes_across_a_broker_restart(
    own_redis: RedisServer, make_stack: Any, ce5: dict[str, Any]
) -> None:
    # One worker slot and eight parts (TUBES_TUBE_PARTS; by default one part per worker process):
    # while it solves one part, the other seven wait in Redis and are lost with it, and so is the
    # chord's counter. The store's part table brings all of them back.
    stack: Stack = make_stack(None, own_redis.url, TUBES_REDISPATCH_QUEUED_AFTER_S="2", TUBES_TUBE_PARTS="8")
    stack.start_worker(concurrency=1)
    stack.start_api()
    with stack.client() as client:
        spec = {**ce5, "job": {"altitudes_m": [3000], "population": 10, "generations": 3, "n": 30, "seed": 5}}
        res = client.post("/api/v1/jobs", json={"kind": "tube", "spec": spec})
        assert res.status_code == 202, res.text
        job_id = res.json()["id"]
        wait_job(client, job_id, until=("succeeded", "failed"), stop=lambda j: j["stage"].startswith("subproblems"))
        own_redis.kill()
        time.sleep(1.0)
        own_redis.start()
        done = wait_job(client, job_id, timeout_s=240)
        assert done.job["status"] == "succeeded", (done.job, stack.logs())
        assert done.job["attempts"] == 1, stack.logs()  # the parts were re-sent, the job was not re-run
        ring = next(
            f
            for f in client.get(f"/api/v1/jobs/{job_id}/result").json()["features"]
            if f["properties"].get("kind") == "ring"
        )
        assert ring["properties"]["altitude_m"] == 3000
