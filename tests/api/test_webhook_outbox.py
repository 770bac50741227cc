"""The webhook outbox in the job store, on SQLite and on PostgreSQL: a delivery is owed with the
state change that causes it, only for the events the job asked for, taken by one sender at a time
(a lease), and due again only at its retry time."""

from __future__ import annotations

import threading
import time
import uuid
from collections.abc import Iterator
from datetime import timedelta
from pathlib import Path

import pytest

from app.store import DeliveryRow, JobPartRow, JobRow, JobStore, utcnow

HOOK = {"url": "https://hooks.example.org/tubes", "events": ["started", "cancelled"]}


@pytest.fixture(params=["sqlite", "postgres"])
def store(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[JobStore]:
    url = request.getfixturevalue("pg_url") if request.param == "postgres" else f"sqlite:///{tmp_path / 's.sqlite'}"
    s = JobStore(url)
    s.create_schema()
    yield s
    with s.engine.begin() as conn:  # the PostgreSQL schema is shared by the session: leave it empty
        conn.execute(DeliveryRow.__table__.delete())
        conn.execute(JobPartRow.__table__.delete())
        conn.execute(JobRow.__table__.delete())
    s.dispose()


def new_job(store: JobStore, webhook: dict[str, object] | None = HOOK) -> str:
    job_id = str(uuid.uuid4())
    spec = {"case": {}, "settings": {"kind": "simulate"}, **({"webhook": webhook} if webhook else {})}
    store.create_job(job_id, "simulate", spec)
    return job_id


def test_deliveries_are_owed_for_the_events_asked_for(store: JobStore) -> None:
    job_id = new_job(store)
    plain = new_job(store, None)
    assert store.deliveries(job_id) == []
    for jid in (job_id, plain):
        assert store.claim(jid, "w", stale_after_s=60, max_attempts=3) is not None
        assert store.report_progress(jid, 0.5, "simulate")  # progress is no event
        assert store.succeed(jid, {"type": "FeatureCollection", "features": []})
    # succeeded is not among this job's events; started is; the job without a webhook owes nothing.
    assert [d.event for d in store.deliveries(job_id)] == ["started"]
    assert store.deliveries(plain) == []
    again = new_job(store)
    store.cancel(again)
    store.cancel(again)  # a second cancel changes nothing, and owes nothing more
    (d,) = store.deliveries(again)
    assert (d.event, d.status, d.attempts, d.url) == ("cancelled", "pending", 0, HOOK["url"])


def test_one_sender_takes_a_delivery_and_a_retry_waits_for_its_time(store: JobStore) -> None:
    job_id = new_job(store)
    store.claim(job_id, "w", stale_after_s=60, max_attempts=3)
    taken: list[list[str]] = []

    def take() -> None:
        taken.append([d.id for d in store.take_deliveries(lease_s=60)])

    threads = [threading.Thread(target=take) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(len(t) for t in taken) == [0, 0, 0, 1], taken
    (delivery_id,) = next(t for t in taken if t)
    (d,) = store.deliveries(job_id)
    assert d.status == "sending" and d.attempts == 1
    store.finish_delivery(delivery_id, delivered=False, status_code=503, error="HTTP 503",
                          retry_at=utcnow() + timedelta(seconds=30))  # fmt: skip
    assert store.take_deliveries(lease_s=60) == []  # not due before its retry time
    with store.engine.begin() as conn:
        conn.execute(DeliveryRow.__table__.update().values(next_attempt_at=utcnow() - timedelta(seconds=1)))
    (retry,) = store.take_deliveries(lease_s=60)
    assert retry.id == delivery_id and retry.attempts == 2 and retry.team == "default"
    store.finish_delivery(delivery_id, delivered=True, status_code=204)
    (d,) = store.deliveries(job_id)
    assert (d.status, d.attempts, d.last_status_code, d.last_error) == ("delivered", 2, 204, None)
    assert store.take_deliveries(lease_s=60) == []


def test_a_sender_that_died_mid_call_leaves_the_delivery_to_another(store: JobStore) -> None:
    job_id = new_job(store)
    store.claim(job_id, "w", stale_after_s=60, max_attempts=3)
    (first,) = store.take_deliveries(lease_s=0.01)
    time.sleep(0.05)  # the lease runs out: its sender is presumed dead
    (second,) = store.take_deliveries(lease_s=60)
    assert second.id == first.id and second.attempts == 2
