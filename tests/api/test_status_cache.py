"""The status micro-cache (app.api.status_cache): what it may serve, to whom, and for how long.

The app is real (a SQLite store, the embedded broker); the changes a worker would make are made
through the same JobStore methods the worker calls.
"""

from __future__ import annotations

import time
from typing import Any

from api_support import AUTH
from fastapi.testclient import TestClient

from app.api.status_cache import StatusCache
from app.schemas.jobs import JobPublic


def _submit(client: TestClient, spec: dict[str, Any]) -> str:
    res = client.post("/api/v1/jobs", json={"kind": "simulate", "spec": spec}, headers=AUTH)
    assert res.status_code == 202, res.text
    return str(res.json()["id"])


def _run_as_worker(client: TestClient, job_id: str, progress: float) -> None:
    store = client.app.state.store  # type: ignore[attr-defined]
    assert store.claim(job_id, "test-worker", stale_after_s=60, max_attempts=3) is not None
    assert store.report_progress(job_id, progress, "simulate")


def test_entries_expire_are_bounded_and_can_be_dropped() -> None:
    cache = StatusCache(ttl_s=0.05, max_entries=2)
    cache.put("a", b"1", time.monotonic())
    assert cache.get("a") == b"1"
    time.sleep(0.06)
    assert cache.get("a") is None  # expired: this caller must read the store
    for key in "abc":
        cache.put(key, key.encode(), time.monotonic())
    assert len(cache) == 2 and cache.get("a") is None and cache.get("c") == b"c"
    cache.invalidate("c")
    assert cache.get("c") is None
    off = StatusCache(ttl_s=0)
    off.put("a", b"1", time.monotonic())
    assert not off.enabled and off.get("a") is None


def test_one_poll_refreshes_an_expired_entry_while_the_others_get_the_last_answer() -> None:
    cache = StatusCache(ttl_s=0.05, max_refresh_s=0.2)
    cache.put("a", b"old", time.monotonic())
    time.sleep(0.06)
    assert cache.get("a") is None  # the refresher
    assert [cache.get("a") for _ in range(3)] == [b"old"] * 3  # the polls meanwhile
    assert cache.stale_hits == 3
    time.sleep(0.21)
    assert cache.get("a") is None  # the refresh never came back: another poll tries
    cache.put("a", b"new", time.monotonic())
    assert cache.get("a") == b"new"


def test_a_watched_entry_is_served_late_rather_than_read_by_every_poll() -> None:
    # The watcher renews the entries of polled jobs in one batched read; on a busy machine that
    # read can land after the TTL, and then no poll must start a read of its own meanwhile.
    cache = StatusCache(ttl_s=0.05, max_refresh_s=0.3)
    cache.put("w", b"watched", time.monotonic(), watched=True)
    cache.put("p", b"polled", time.monotonic())
    time.sleep(0.06)
    assert cache.get("p") is None  # a poll's own answer: this caller refreshes it
    assert [cache.get("w") for _ in range(5)] == [b"watched"] * 5
    assert "w" in cache.hot(10.0)  # still renewed by the watcher
    time.sleep(0.3)
    assert cache.get("w") is None  # the watcher has stopped renewing it: a poll reads the store again
    cache.invalidate("w")  # a write through this process is seen at once, watched or not
    assert cache.get("w") is None


def test_an_older_read_never_replaces_a_newer_one() -> None:
    cache = StatusCache(ttl_s=5.0)
    slow_read_started = time.monotonic()
    cache.put("a", b"progress 0.4", time.monotonic())
    cache.put("a", b"progress 0.3", slow_read_started)  # a read that started earlier, came back later
    assert cache.get("a") == b"progress 0.4"
    cache.invalidate("a")  # a cancel went through
    cache.put("a", b"running", slow_read_started)  # a poll that read before the cancel
    assert cache.get("a") is None


def test_a_poll_within_the_ttl_is_the_cached_answer_and_a_later_one_is_fresh(
    make_client: Any, ce5: dict[str, Any]
) -> None:
    client = make_client(status_cache_ttl_s=0.5)
    job_id = _submit(client, ce5)
    first = client.get(f"/api/v1/jobs/{job_id}")
    assert first.status_code == 200 and first.json()["status"] == "queued"
    JobPublic.model_validate_json(first.content)
    _run_as_worker(client, job_id, 0.4)

    hits = client.app.state.status_cache.hits  # type: ignore[attr-defined]
    second = client.get(f"/api/v1/jobs/{job_id}")
    # Served from the cache: the first answer, or already the worker's change if the app's batched
    # refresh of polled jobs (every 0.25 s here) ran in between; never a request through the route.
    assert second.json()["status"] in ("queued", "running")
    assert second.headers["content-type"] == "application/json"
    assert client.app.state.status_cache.hits == hits + 1  # type: ignore[attr-defined]

    time.sleep(0.55)
    fresh = client.get(f"/api/v1/jobs/{job_id}").json()
    assert fresh["status"] == "running" and fresh["progress"] == 0.4


def test_cancel_is_seen_at_once_by_the_next_poll(make_client: Any, ce5: dict[str, Any]) -> None:
    client = make_client(status_cache_ttl_s=5.0)
    job_id = _submit(client, ce5)
    assert client.get(f"/api/v1/jobs/{job_id}").json()["status"] == "queued"
    assert client.delete(f"/api/v1/jobs/{job_id}", headers=AUTH).status_code == 200
    assert client.get(f"/api/v1/jobs/{job_id}").json()["status"] == "cancelled"


def test_with_keyed_reads_a_cached_answer_still_needs_a_valid_key(make_client: Any, ce5: dict[str, Any]) -> None:
    client = make_client(status_cache_ttl_s=5.0, read_requires_key=True)
    job_id = _submit(client, ce5)
    url = f"/api/v1/jobs/{job_id}"
    assert client.get(url, headers=AUTH).status_code == 200  # now cached
    assert client.get(url).status_code == 401
    assert client.get(url, headers={"Authorization": "Bearer wrong"}).status_code == 401
    assert client.get(url, headers={"Authorization": "Basic " + AUTH["Authorization"][7:]}).status_code == 401
    assert client.get(url, headers=AUTH).status_code == 200


def test_cached_answers_carry_the_cors_headers(make_client: Any, ce5: dict[str, Any]) -> None:
    origin = "https://ops.example"
    client = make_client(status_cache_ttl_s=5.0, cors_origins=[origin])
    job_id = _submit(client, ce5)
    for _ in range(2):  # the first fills the cache, the second is a hit
        res = client.get(f"/api/v1/jobs/{job_id}", headers={"Origin": origin})
        assert res.status_code == 200 and res.headers["access-control-allow-origin"] == origin
    assert client.app.state.status_cache.hits >= 1  # type: ignore[attr-defined]


def test_unknown_ids_and_other_paths_are_not_cached(make_client: Any, ce5: dict[str, Any]) -> None:
    client = make_client(status_cache_ttl_s=5.0)
    for _ in range(2):
        res = client.get("/api/v1/jobs/no-such-job")
        assert res.status_code == 404 and "no-such-job" in res.json()["detail"]
    job_id = _submit(client, ce5)
    client.get(f"/api/v1/jobs/{job_id}")
    assert client.get(f"/api/v1/jobs/{job_id}/result").status_code == 409  # not the status answer
    assert client.post(f"/api/v1/jobs/{job_id}", headers=AUTH).status_code == 405


def test_a_zero_ttl_turns_the_cache_off(make_client: Any, ce5: dict[str, Any]) -> None:
    client = make_client(status_cache_ttl_s=0)
    job_id = _submit(client, ce5)
    assert client.get(f"/api/v1/jobs/{job_id}").json()["status"] == "queued"
    _run_as_worker(client, job_id, 0.25)
    assert client.get(f"/api/v1/jobs/{job_id}").json()["progress"] == 0.25
    assert client.app.state.status_cache.hits == 0  # type: ignore[attr-defined]


def test_a_polled_active_job_is_refreshed_for_the_next_poll_by_one_batched_read(
    make_client: Any, ce5: dict[str, Any]
) -> None:
    client = make_client(status_cache_ttl_s=2.0, events_interval_s=0.1)
    ids = [_submit(client, ce5) for _ in range(3)]
    for job_id in ids:
        assert client.get(f"/api/v1/jobs/{job_id}").json()["status"] == "queued"
    watcher = client.app.state.watcher  # type: ignore[attr-defined]
    reads = watcher.reads
    for job_id in ids:
        _run_as_worker(client, job_id, 0.3)
    time.sleep(0.5)  # several refresh rounds, far less than the 2 s TTL
    hits = client.app.state.status_cache.hits  # type: ignore[attr-defined]
    for job_id in ids:
        polled = client.get(f"/api/v1/jobs/{job_id}").json()
        assert polled["status"] == "running" and polled["progress"] == 0.3
    assert client.app.state.status_cache.hits == hits + 3  # type: ignore[attr-defined]  # none went to the route
    rounds = watcher.reads - reads
    assert 2 <= rounds <= 10, rounds  # one query per round for all three jobs, not one per job and poll


def test_cached_polls_skip_the_middleware_stack_unless_a_layer_has_work(make_client: Any, ce5: dict[str, Any]) -> None:
    # TubesAPI.__call__ answers a hit before FastAPI's stack; a request that needs CORS headers
    # goes through the stack, where StatusCacheMiddleware answers it inside CORS.
    origin = "https://ops.example"
    client = make_client(status_cache_ttl_s=5.0, cors_origins=[origin])
    job_id = _submit(client, ce5)
    url = f"/api/v1/jobs/{job_id}"
    first = client.get(url)
    assert first.status_code == 200
    app: Any = client.app
    stack = app.middleware_stack
    entered: list[str] = []

    async def counting(scope: Any, receive: Any, send: Any) -> None:
        entered.append(scope["path"])
        await stack(scope, receive, send)

    app.middleware_stack = counting
    hits = app.state.status_cache.hits
    second = client.get(url)
    assert second.content == first.content and second.headers["content-type"] == "application/json"
    assert int(second.headers["content-length"]) == len(first.content)
    assert entered == [] and app.state.status_cache.hits == hits + 1  # the fast path
    cors = client.get(url, headers={"Origin": origin})
    assert cors.status_code == 200 and cors.headers["access-control-allow-origin"] == origin
    assert entered == [url] and app.state.status_cache.hits == hits + 2  # a hit too, inside CORS
    assert client.get(url + "/deliveries").status_code == 200 and len(entered) == 2  # not a status poll


def test_a_status_change_is_seen_through_the_fast_path_within_the_bound(make_client: Any, ce5: dict[str, Any]) -> None:
    # The bound of a cached answer: the TTL, or max_refresh_s (2 s) for an entry the watcher renews
    # when its batched read comes late. A hit that was never renewed would fail this.
    client = make_client(status_cache_ttl_s=0.3, events_interval_s=0.1)
    job_id = _submit(client, ce5)
    url = f"/api/v1/jobs/{job_id}"
    assert client.get(url).json()["status"] == "queued"
    assert client.get(url).json()["status"] == "queued"  # a hit
    _run_as_worker(client, job_id, 0.6)
    changed_at = time.monotonic()
    while (polled := client.get(url).json())["progress"] != 0.6:
        assert time.monotonic() - changed_at < 2.0, polled
        time.sleep(0.01)
    assert polled["status"] == "running"
    assert client.app.state.status_cache.hits >= 2  # type: ignore[attr-defined]


def test_the_poll_that_finds_its_entry_expired_reads_the_store(make_client: Any, ce5: dict[str, Any]) -> None:
    # The fast path and the middleware ask the cache once between them: the miss that makes this
    # request the entry's refresher must not turn into a stale hit at the second look.
    from app.api.status_cache import _Entry

    client = make_client(status_cache_ttl_s=0.3)
    job_id = _submit(client, ce5)
    url = f"/api/v1/jobs/{job_id}"
    fresh = client.get(url)
    cache = client.app.state.status_cache  # type: ignore[attr-defined]
    cache._store(job_id, _Entry(b'{"stale": true}', time.monotonic() - 1.0))  # expired, not being refreshed
    stale_hits = cache.stale_hits
    assert client.get(url).json()["id"] == job_id == fresh.json()["id"]  # the route's answer
    assert cache.stale_hits == stale_hits
