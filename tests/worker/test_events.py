"""Server-sent events of a job, from two API processes on one store, with a real worker computing it."""

from __future__ import annotations

import itertools
import threading
import time
from typing import Any

import httpx
import pytest
from service_stack import API_KEY, Stack, wait_job
from sse import Event, read_events

pytestmark = pytest.mark.timeout(240)
AUTH = {"Authorization": f"Bearer {API_KEY}"}


def _subscribe(url: str, out: list[Event], comments: list[str], headers: dict[str, str] | None = None) -> None:
    with (
        httpx.Client(timeout=httpx.Timeout(60.0, read=60.0)) as http,
        http.stream("GET", url, headers={**AUTH, **(headers or {})}) as res,
    ):
        assert res.status_code == 200, res.read()
        assert res.headers["content-type"].startswith("text/event-stream")
        out.extend(read_events(res, comments))


def test_events_from_two_api_processes_follow_the_job_to_its_end(
    make_stack: Any, redis_url: str, ce5: dict[str, Any]
) -> None:
    stack: Stack = make_stack(None, redis_url, TUBES_EVENTS_KEEPALIVE_S="0.5")
    first_api = stack.start_api()
    second_api = stack.start_api()
    with stack.client() as http:
        res = http.post("/api/v1/jobs", json={"kind": "montecarlo", "spec": {**ce5, "job": {"n": 4000, "seed": 2}}})
        assert res.status_code == 202, res.text
        job = res.json()
        assert job["links"]["events"] == f"/api/v1/jobs/{job['id']}/events"
        streams: dict[str, tuple[list[Event], list[str]]] = {}
        threads = []
        for name, base in (("first", first_api), ("second", second_api), ("first-again", first_api)):
            events: list[Event] = []
            comments: list[str] = []
            streams[name] = (events, comments)
            t = threading.Thread(target=_subscribe, args=(base + job["links"]["events"], events, comments))
            t.start()
            threads.append(t)
        # Queued with no worker: the streams stay open on keep-alive comments.
        wait_job(http, job["id"], until=(), stop=lambda j: True)
        time.sleep(1.5)
        stack.start_worker(concurrency=1)
        for t in threads:
            t.join(timeout=180)
            assert not t.is_alive(), "a stream did not end after the job finished"
        final = wait_job(http, job["id"], timeout_s=5).job
        assert final["status"] == "succeeded", stack.logs()

    for name, (events, comments) in streams.items():
        assert events, name
        assert any(c.startswith(": keep-alive") for c in comments), name
        ids = [int(e.id or 0) for e in events]
        assert all(b > a for a, b in itertools.pairwise(ids)), (name, ids)
        progress = [e.data["progress"] for e in events]
        assert all(b >= a for a, b in itertools.pairwise(progress)), (name, progress)
        assert [e.event for e in events].count("final") == 1 and events[-1].event == "final", name
        last = events[-1].data
        assert last["status"] == "succeeded" and last["progress"] == 1.0 and last["links"]["result"], name
        assert events[0].data["status"] == "queued"
        running = [e.data for e in events if e.data["status"] == "running"]
        assert len(running) >= 3, (name, progress)  # progress arrives while it runs, not only at the end
        assert any(r["eta_s"] is not None for r in running), running
        assert {r["stage_name"] for r in running} <= {"starting", "running", "montecarlo"}, running
    # Both processes saw the same states under the same ids (the id is the job's version).
    first = {e.id: e.data["progress"] for e in streams["first"][0]}
    second = {e.id: e.data["progress"] for e in streams["second"][0]}
    common = set(first) & set(second)
    assert len(common) >= 2 and all(first[i] == second[i] for i in common)

    last_id = streams["first"][0][-1].id
    with httpx.Client(base_url=second_api, headers=AUTH, timeout=10) as http:
        # Resuming a finished job the client has in full: 204 (an EventSource stops reconnecting).
        assert http.get(job["links"]["events"], headers={"Last-Event-ID": str(last_id)}).status_code == 204
        # Resuming from an older id: the final state again, then the end.
        again: list[Event] = []
        _subscribe(second_api + job["links"]["events"], again, [], {"Last-Event-ID": "1"})
        assert [e.event for e in again] == ["final"] and again[0].id == last_id
        assert http.get("/api/v1/jobs/not-a-job/events").status_code == 404


def test_a_workers_status_change_reaches_a_poll_at_once_not_at_the_watchers_interval(
    make_stack: Any, redis_url: str, ce5: dict[str, Any]
) -> None:
    # Cached answers live 10 s and the watcher reads every 8 s: without the worker's notices
    # (app.changes) a poll would see the start and the end of the job seconds late, each by a lag
    # spread over those 8 s. With them, the watcher reads the store as soon as the status moves.
    stack: Stack = make_stack(None, redis_url, TUBES_EVENTS_INTERVAL_S="10", TUBES_STATUS_CACHE_TTL_S="10")
    stack.start_api()
    stack.start_worker(concurrency=1)
    from datetime import datetime

    seen: dict[str, float] = {}
    with stack.client() as http:
        res = http.post("/api/v1/jobs", json={"kind": "montecarlo", "spec": {**ce5, "job": {"n": 3000, "seed": 5}}})
        assert res.status_code == 202, res.text
        job_id = res.json()["id"]
        deadline = time.monotonic() + 120
        while "succeeded" not in seen:
            job = http.get(f"/api/v1/jobs/{job_id}").json()
            seen.setdefault(job["status"], time.time())
            assert job["status"] not in ("failed", "cancelled"), job
            assert time.monotonic() < deadline, f"job not done: {job}\n{stack.logs()}"
            time.sleep(0.05)
        timings = http.get(f"/api/v1/jobs/{job_id}").json()["timings"]
    started = datetime.fromisoformat(timings["started_at"]).timestamp()
    finished = datetime.fromisoformat(timings["finished_at"]).timestamp()
    assert "running" in seen, f"the job's run ({finished - started:.1f} s) was never seen: {seen}"
    assert seen["running"] - started < 1.5, (seen["running"] - started, stack.logs())
    assert seen["succeeded"] - finished < 1.5, (seen["succeeded"] - finished, stack.logs())
