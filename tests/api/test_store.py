"""The job store on SQLite and on PostgreSQL: transitions are compare-and-set, progress only rises,
dead workers' jobs are re-queued up to the attempt limit."""

from __future__ import annotations

import threading
import time
import uuid
from collections.abc import Iterator
from datetime import timedelta
from pathlib import Path

import pytest
from api_support import age_heartbeat
from sqlalchemy import update
from sqlalchemy.exc import OperationalError

from app.store import IdempotencyConflictError, JobPartRow, JobRow, JobStore, utcnow


@pytest.fixture(params=["sqlite", "postgres"])
def store(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[JobStore]:
    url = request.getfixturevalue("pg_url") if request.param == "postgres" else f"sqlite:///{tmp_path / 's.sqlite'}"
    s = JobStore(url)
    s.create_schema()
    s.create_schema()  # idempotent
    yield s
    with s.engine.begin() as conn:  # the PostgreSQL schema is shared by the session: leave it empty
        conn.execute(JobPartRow.__table__.delete())
        conn.execute(JobRow.__table__.delete())
    s.dispose()


def new_job(store: JobStore, kind: str = "simulate", **kwargs: object) -> str:
    job_id = str(uuid.uuid4())
    record, created = store.create_job(job_id, kind, {"name": "x"}, **kwargs)  # type: ignore[arg-type]
    assert created and record.status == "queued"
    return job_id


def test_exactly_one_of_many_claimers_wins(store: JobStore) -> None:
    job_id = new_job(store)
    wins: list[str] = []

    def claim(name: str) -> None:
        if store.claim(job_id, name, stale_after_s=60, max_attempts=3) is not None:
            wins.append(name)

    threads = [threading.Thread(target=claim, args=(f"w{i}",)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(wins) == 1
    job = store.get_job(job_id)
    assert job is not None and job.status == "running" and job.attempts == 1 and job.worker == wins[0]
    assert job.spec == {"name": "x"}


def test_progress_never_goes_backwards(store: JobStore) -> None:
    job_id = new_job(store)
    store.claim(job_id, "w", stale_after_s=60, max_attempts=3)
    seen = []
    for value in (0.1, 0.4, 0.2, 0.4, 0.9, 0.0, 1.5, -1):
        store.report_progress(job_id, value, "s")
        job = store.get_job(job_id, full=False)
        assert job is not None
        seen.append(job.progress)
    assert seen == [0.1, 0.4, 0.4, 0.4, 0.9, 0.9, 1.0, 1.0]


def test_only_running_jobs_take_progress_or_results(store: JobStore) -> None:
    job_id = new_job(store)
    assert not store.report_progress(job_id, 0.5, "s")  # not claimed yet
    assert not store.succeed(job_id, {"type": "FeatureCollection", "features": []})
    store.claim(job_id, "w", stale_after_s=60, max_attempts=3)
    cancelled = store.cancel(job_id)
    assert cancelled is not None and cancelled.status == "cancelled"
    assert not store.succeed(job_id, {"type": "FeatureCollection", "features": []})  # a late worker
    assert store.heartbeat(job_id) == "cancelled"  # and that is how the worker learns it
    assert store.get_job(job_id).status == "cancelled"  # type: ignore[union-attr]


def test_sweeper_requeues_a_dead_workers_job_until_the_attempt_limit(store: JobStore) -> None:
    job_id = new_job(store)
    store.mark_dispatched(job_id, ["t1"])
    for attempt in (1, 2, 3):
        job = store.claim(job_id, f"w{attempt}", stale_after_s=10, max_attempts=3)
        assert job is not None and job.attempts == attempt
        store.report_progress(job_id, 0.2 * attempt, "s")
        requeued, lost = store.sweep(stale_after_s=10, max_attempts=3, redispatch_after_s=600)
        assert (requeued, lost) == ([], [])  # alive: heartbeat is fresh
        age_heartbeat(store, job_id, 30)  # the worker died
        requeued, _ = store.sweep(stale_after_s=10, max_attempts=3, redispatch_after_s=600)
        if attempt < 3:
            assert requeued == [job_id]
            job = store.get_job(job_id, full=False)
            assert job is not None and job.status == "queued" and job.stage == "requeued"
            assert job.progress == pytest.approx(0.2 * attempt)  # kept: never backwards
    job = store.get_job(job_id, full=False)
    assert job is not None and job.status == "failed" and "3 attempts" in (job.error or "")
    assert store.claim(job_id, "w4", stale_after_s=10, max_attempts=3) is None


def test_a_stale_running_job_can_be_claimed_directly(store: JobStore) -> None:
    """A redelivered message (worker child lost) takes over a job whose heartbeat stopped."""
    job_id = new_job(store)
    store.claim(job_id, "w1", stale_after_s=10, max_attempts=3)
    assert store.claim(job_id, "w2", stale_after_s=10, max_attempts=3) is None  # still alive
    age_heartbeat(store, job_id, 30)
    job = store.claim(job_id, "w2", stale_after_s=10, max_attempts=3)
    assert job is not None and job.worker == "w2" and job.attempts == 2


def test_lost_queued_messages_are_resent(store: JobStore) -> None:
    job_id = new_job(store)
    store.mark_dispatched(job_id, ["t1"])
    assert store.sweep(stale_after_s=10, max_attempts=3, redispatch_after_s=600) == ([], [])
    time.sleep(0.05)
    assert store.sweep(stale_after_s=10, max_attempts=3, redispatch_after_s=0.01) == ([], [job_id])


def test_idempotency_key_is_per_owner_and_per_body(store: JobStore) -> None:
    _, created = store.create_job("a", "simulate", {}, owner="o1", idempotency_key="k", request_hash="h1")
    assert created
    again, created = store.create_job("b", "simulate", {}, owner="o1", idempotency_key="k", request_hash="h1")
    assert not created and again.id == "a"
    with pytest.raises(IdempotencyConflictError):
        store.create_job("c", "simulate", {}, owner="o1", idempotency_key="k", request_hash="h2")
    other, created = store.create_job("d", "simulate", {}, owner="o2", idempotency_key="k", request_hash="h1")
    assert created and other.id == "d"


def test_list_filters_and_counts(store: JobStore) -> None:
    ids = [new_job(store, kind) for kind in ("simulate", "tube", "tube")]
    store.claim(ids[1], "w", stale_after_s=60, max_attempts=3)
    records, total = store.list_jobs(kind="tube")
    assert total == 2 and {r.id for r in records} == set(ids[1:])
    records, total = store.list_jobs(status="running")
    assert [r.id for r in records] == [ids[1]] and total == 1
    records, total = store.list_jobs(limit=1, offset=1)
    assert total == 3 and len(records) == 1
    assert records[0].result is None and records[0].spec is None  # list never loads the big columns


def test_parts_are_claimed_once_swept_when_dead_and_assembled_once(store: JobStore) -> None:
    job_id = new_job(store, "tube")
    store.claim(job_id, "w", stale_after_s=10, max_attempts=3)
    store.init_parts(job_id, [[{"i": 0}], [{"i": 1}]])
    store.init_parts(job_id, [[{"i": 0}], [{"i": 1}]])  # a re-run adds nothing
    store.set_part_tasks(job_id, {0: "t0", 1: "t1"})
    assert store.part_count(job_id) == 2 and store.parts_not_done(job_id) == [0, 1]
    assert store.claim_part(job_id, 0, stale_after_s=10, worker="w:1") == [{"i": 0}]
    assert store.claim_part(job_id, 0, stale_after_s=10, worker="w:2") is None
    assert store.report_part_progress(job_id, 0, 0.5, "subproblems", base=0.0, weight=1.0)
    assert store.get_job(job_id, full=False).progress == pytest.approx(0.25)  # type: ignore[union-attr]
    store.save_part(job_id, 0, [{"r": 0}])
    # Part 1's worker dies after claiming it.
    assert store.claim_part(job_id, 1, stale_after_s=10, worker="w:3") is not None
    with store.engine.begin() as conn:
        conn.execute(
            update(JobPartRow)
            .where(JobPartRow.job_id == job_id, JobPartRow.idx == 1)
            .values(heartbeat_at=utcnow() - timedelta(seconds=30))
        )
    resend = store.sweep_parts(stale_after_s=10, max_attempts=3, redispatch_after_s=600)
    assert resend == [(job_id, 1, "t1")]  # re-sent under the chord member's task id
    assert store.claim_part(job_id, 1, stale_after_s=10, worker="w:4") is not None
    store.save_part(job_id, 1, [{"r": 1}])
    assert store.parts_not_done(job_id) == [] and store.part_results(job_id) == {0: [{"r": 0}], 1: [{"r": 1}]}
    assert store.part_workers(job_id) == {0: "w:1", 1: "w:4"}
    assert store.claim_assembly(job_id)
    assert not store.claim_assembly(job_id)  # the chord and a recovery cannot both assemble
    store.report_progress(job_id, 0.95, "assembling: montecarlo")
    assert not store.claim_assembly(job_id)


def test_a_fanned_out_job_is_alive_while_its_parts_are(store: JobStore) -> None:
    job_id = new_job(store, "tube")
    store.claim(job_id, "w", stale_after_s=10, max_attempts=3)
    store.init_parts(job_id, [[{}], [{}]])
    store.set_part_tasks(job_id, {0: "t0", 1: "t1"})
    store.report_progress(job_id, 0.02, "subproblems")
    age_heartbeat(store, job_id, 30)  # parts wait in the queue behind other work: no heartbeat
    assert store.sweep(stale_after_s=10, max_attempts=3, redispatch_after_s=600) == ([], [])
    for idx in (0, 1):
        store.claim_part(job_id, idx, stale_after_s=10)
        store.save_part(job_id, idx, [])
    age_heartbeat(store, job_id, 30)  # all parts done but nobody assembles: the assembly was lost
    assert store.sweep(stale_after_s=10, max_attempts=3, redispatch_after_s=600) == ([], [])
    assert store.sweep_unassembled(stale_after_s=10) == [job_id]  # send the assembly again...
    assert store.sweep_unassembled(stale_after_s=10) == []  # ...once per heartbeat timeout
    job = store.get_job(job_id, full=False)
    assert job is not None and job.status == "running" and job.attempts == 1
    assert store.claim_assembly(job_id)
    age_heartbeat(store, job_id, 30)  # the assembling worker died: that is a dead job again
    assert store.sweep_unassembled(stale_after_s=10) == []
    requeued, _ = store.sweep(stale_after_s=10, max_attempts=3, redispatch_after_s=600)
    assert requeued == [job_id]


def test_a_part_that_keeps_killing_workers_fails_its_job(store: JobStore) -> None:
    job_id = new_job(store, "tube")
    store.claim(job_id, "w", stale_after_s=10, max_attempts=2)
    store.init_parts(job_id, [[{}]])
    store.set_part_tasks(job_id, {0: "t0"})
    for _ in range(2):
        assert store.claim_part(job_id, 0, stale_after_s=10) is not None
        with store.engine.begin() as conn:
            conn.execute(update(JobPartRow).values(heartbeat_at=utcnow() - timedelta(seconds=30)))
        store.sweep_parts(stale_after_s=10, max_attempts=2, redispatch_after_s=600)
    job = store.get_job(job_id, full=False)
    assert job is not None and job.status == "failed" and "subproblem group 0" in (job.error or "")


def test_start_up_waits_for_a_database_that_is_not_there_yet() -> None:
    # A PostgreSQL database created 1.5 s after start-up, as by a postgres container initialising.
    import sqlalchemy as sa
    from api_support import PG_URL

    name = f"tubes_wait_{uuid.uuid4().hex[:10]}"
    admin = sa.create_engine(PG_URL, isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as conn:
            conn.execute(sa.text("SELECT 1"))
    except sa.exc.OperationalError as exc:
        pytest.skip(f"no PostgreSQL at {PG_URL}: {exc}")

    def create() -> None:
        with admin.connect() as conn:
            conn.execute(sa.text(f"CREATE DATABASE {name}"))

    store = JobStore(PG_URL.rsplit("/", 1)[0] + f"/{name}")
    timer = threading.Timer(1.5, create)
    timer.start()
    t0 = time.monotonic()
    try:
        store.create_schema(wait_s=30)
        assert time.monotonic() - t0 >= 1.4
        assert new_job(store)
    finally:
        timer.cancel()
        timer.join()
        store.dispose()
        with admin.connect() as conn:
            conn.execute(sa.text(f"DROP DATABASE IF EXISTS {name}"))
        admin.dispose()


def test_start_up_gives_up_on_an_unreachable_database() -> None:
    store = JobStore("postgresql+psycopg://postgres@127.0.0.1:1/none?connect_timeout=1")
    t0 = time.monotonic()
    with pytest.raises(OperationalError, match=r"(?i)connect|refused"):
        store.create_schema(wait_s=1.0)
    assert 1.0 <= time.monotonic() - t0 < 10
    store.dispose()
