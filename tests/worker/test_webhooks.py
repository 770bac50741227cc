"""Webhooks end to end: real uvicorn, real Redis, a real Celery worker, and a real HTTP receiver.

The receiver is a small threaded HTTP server in the test; the signature is checked here with
hmac and hashlib directly (not with the service's own helper), as a receiver would.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import pytest
from service_stack import Stack, wait_job

pytestmark = pytest.mark.timeout(240)

SECRET = "receiver-shared-secret-0123456789"


@dataclass
class Hit:
    path: str
    headers: dict[str, str]
    body: bytes
    at: float


@dataclass
class Receiver:
    """Answers POSTs by path from a script of statuses (the last one repeats); records every hit."""

    script: dict[str, list[int]] = field(default_factory=dict)
    hits: list[Hit] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)
    port: int = 0

    def url(self, path: str) -> str:
        return f"http://127.0.0.1:{self.port}{path}"

    def on(self, path: str) -> list[Hit]:
        with self.lock:
            return [h for h in self.hits if h.path == path]

    def wait(self, path: str, count: int, timeout_s: float = 60.0) -> list[Hit]:
        deadline = time.monotonic() + timeout_s
        while len(self.on(path)) < count:
            assert time.monotonic() < deadline, f"{path}: {len(self.on(path))} of {count} calls after {timeout_s} s"
            time.sleep(0.05)
        return self.on(path)


@pytest.fixture()
def receiver() -> Iterator[Receiver]:
    rec = Receiver()

    class Handler(BaseHTTPRequestHandler):
        def do_POST(self) -> None:
            body = self.rfile.read(int(self.headers.get("Content-Length", "0")))
            with rec.lock:
                rec.hits.append(Hit(self.path, {k.lower(): v for k, v in self.headers.items()}, body, time.monotonic()))
                n = sum(1 for h in rec.hits if h.path == self.path)
                statuses = rec.script.get(self.path, [200])
                status = statuses[min(n, len(statuses)) - 1]
            self.send_response(status)
            if 300 <= status < 400:
                self.send_header("Location", "/landing")
            self.send_header("Content-Length", "0")
            self.end_headers()

        def log_message(self, *_: Any) -> None:
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    rec.port = server.server_address[1]
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield rec
    server.shutdown()
    server.server_close()


@pytest.fixture()
def stack(make_stack: Any, redis_url: str) -> Stack:
    s: Stack = make_stack(
        None,
        redis_url,
        TUBES_WEBHOOK_ALLOWED_HOSTS="127.0.0.1",
        TUBES_WEBHOOK_ALLOWED_NETWORKS="127.0.0.1/32",
        TUBES_WEBHOOK_SECRETS=f"default:{SECRET}",
        TUBES_WEBHOOK_BACKOFF_S="1.0",
        TUBES_WEBHOOK_MAX_ATTEMPTS="3",
    )
    s.start_worker(concurrency=1)
    s.start_api()
    return s


def submit(client: Any, ce5: dict[str, Any], url: str, events: list[str] | None = None) -> str:
    hook: dict[str, Any] = {"url": url} if events is None else {"url": url, "events": events}
    res = client.post("/api/v1/jobs", json={"kind": "simulate", "spec": {**ce5, "job": {"webhook": hook}}})
    assert res.status_code == 202, res.text
    return str(res.json()["id"])


def deliveries(client: Any, job_id: str, until: str, count: int, timeout_s: float = 60.0) -> list[dict[str, Any]]:
    deadline = time.monotonic() + timeout_s
    while True:
        data = client.get(f"/api/v1/jobs/{job_id}/deliveries").json()["data"]
        if len(data) >= count and all(d["status"] == until for d in data):
            return list(data)
        assert time.monotonic() < deadline, data
        time.sleep(0.2)


def test_webhook_body_is_signed_with_the_teams_secret(stack: Stack, receiver: Receiver, ce5: dict[str, Any]) -> None:
    with stack.client() as client:
        job_id = submit(client, ce5, receiver.url("/hook"), ["started", "succeeded"])
        assert wait_job(client, job_id).job["status"] == "succeeded"
        hits = receiver.wait("/hook", 2)
        events = []
        for hit in hits:
            timestamp, signature = hit.headers["x-tubes-timestamp"], hit.headers["x-tubes-signature"]
            expected = hmac.new(SECRET.encode(), timestamp.encode() + b"." + hit.body, hashlib.sha256).hexdigest()
            assert hmac.compare_digest(signature, f"sha256={expected}"), hit.headers
            assert abs(time.time() - int(timestamp)) < 120
            # The same signature does not fit another body: the receiver can tell a forgery.
            forged = hit.body.replace(b'"job_id"', b'"job_iD"')
            assert hmac.new(SECRET.encode(), timestamp.encode() + b"." + forged, hashlib.sha256).hexdigest() != expected
            doc = json.loads(hit.body)
            assert doc["job"]["id"] == job_id == doc["job_id"]
            assert hit.headers["x-tubes-event"] == doc["event"] and hit.headers["x-tubes-delivery"] == doc["delivery"]
            events.append(doc["event"])
        assert sorted(events) == ["started", "succeeded"]
        final = next(json.loads(h.body) for h in hits if json.loads(h.body)["event"] == "succeeded")
        assert final["job"]["status"] == "succeeded" and final["job"]["progress"] == 1.0
        listed = deliveries(client, job_id, "delivered", 2)
        assert {d["event"] for d in listed} == {"started", "succeeded"}
        assert all(d["attempts"] == 1 and d["last_status_code"] == 200 for d in listed)


def test_a_failing_receiver_gets_retries_with_back_off(stack: Stack, receiver: Receiver, ce5: dict[str, Any]) -> None:
    receiver.script = {"/flaky": [500, 503, 200], "/down": [500]}
    with stack.client() as client:
        flaky = submit(client, ce5, receiver.url("/flaky"))
        down = submit(client, ce5, receiver.url("/down"))
        assert wait_job(client, flaky).job["status"] == "succeeded"
        assert wait_job(client, down).job["status"] == "succeeded"
        (ok,) = deliveries(client, flaky, "delivered", 1)
        assert ok["attempts"] == 3 and ok["last_status_code"] == 200 and ok["event"] == "succeeded"
        (gave_up,) = deliveries(client, down, "failed", 1)
        assert gave_up["attempts"] == 3 and gave_up["last_status_code"] == 500  # TUBES_WEBHOOK_MAX_ATTEMPTS
        time.sleep(3.0)  # no fourth call comes later
        assert len(receiver.on("/down")) == 3
        hits = receiver.on("/flaky")
        first_gap, second_gap = hits[1].at - hits[0].at, hits[2].at - hits[1].at
        # Back-off 1 s, then 2 s (TUBES_WEBHOOK_BACKOFF_S doubled); the sender polls every 0.5 s.
        assert first_gap >= 0.9 and second_gap >= 1.9, (first_gap, second_gap)
        bodies = {h.body for h in hits}
        assert len(bodies) == 1, "a retry must carry the same body (only the timestamp and signature change)"


def test_redirects_are_not_followed(stack: Stack, receiver: Receiver, ce5: dict[str, Any]) -> None:
    receiver.script = {"/moved": [302]}
    with stack.client() as client:
        job_id = submit(client, ce5, receiver.url("/moved"))
        (d,) = deliveries(client, job_id, "failed", 1)
        assert d["attempts"] == 1 and d["last_status_code"] == 302 and "redirect" in d["last_error"]
        assert receiver.on("/landing") == []


def test_the_embedded_worker_of_tubes_serve_delivers_too(tmp_path: Any, receiver: Receiver, ce5: Any) -> None:
    import httpx
    from test_e2e import tubes_serve

    hooks = {
        "webhook_allowed_hosts": "127.0.0.1",
        "webhook_allowed_networks": "127.0.0.1/32",
        "webhook_secrets": f"default:{SECRET}",
        "worker_concurrency": "1",
    }
    with tubes_serve(tmp_path, **hooks) as (url, key, _, log_path):
        client = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {key}"}, timeout=30)
        job_id = submit(client, ce5, receiver.url("/embedded"), ["succeeded"])
        (hit,) = receiver.wait("/embedded", 1, timeout_s=120)
        assert json.loads(hit.body)["job"]["status"] == "succeeded", log_path.read_text()[-3000:]
        (d,) = deliveries(client, job_id, "delivered", 1)
        assert d["attempts"] == 1
        client.close()
