"""The sweeper's sends, read back from the real (embedded) broker: what it re-sends, and what not."""

from __future__ import annotations

import uuid
from typing import Any

from api_support import age_heartbeat
from fastapi.testclient import TestClient

from app.jobs import TASK_RUN_JOB, TASK_TUBE_ASSEMBLE, JobService
from app.store import FANOUT_STAGE


def _drain(service: JobService) -> list[tuple[str, list[Any]]]:
    """Every message waiting in the job queue, as (task name, args)."""
    out = []
    with service.celery.connection_for_read() as conn:
        queue = conn.SimpleQueue(service.settings.queue, no_ack=True)
        try:
            while True:
                try:
                    message = queue.get(timeout=0.5)
                except queue.Empty:
                    break
                args, _kwargs, _embed = message.decode()
                out.append((message.headers["task"], list(args)))
        finally:
            queue.close()
    return out


def test_a_lost_assembly_is_sent_again_without_rerunning_the_job(client: TestClient) -> None:
    service: JobService = client.app.state.service  # type: ignore[attr-defined]
    store = service.store
    stale_s = service.settings.heartbeat_timeout_s + 5
    job_id = str(uuid.uuid4())
    store.create_job(job_id, "tube", {"name": "x"})
    assert store.claim(job_id, "w", stale_after_s=60, max_attempts=3) is not None
    store.init_parts(job_id, [[{}], [{}]])
    store.set_part_tasks(job_id, {0: "t0", 1: "t1"})
    store.report_progress(job_id, 0.05, FANOUT_STAGE)
    for idx in (0, 1):
        store.claim_part(job_id, idx, stale_after_s=60)
        store.save_part(job_id, idx, [])
    assert _drain(service) == []

    age_heartbeat(service.store, job_id, stale_s)  # all parts done, and nobody has assembled for a heartbeat timeout
    service.sweep_once()
    assert _drain(service) == [(TASK_TUBE_ASSEMBLE, [None, job_id])]
    job = store.get_job(job_id, full=False)
    assert job is not None and job.status == "running" and job.attempts == 1
    service.sweep_once()
    assert _drain(service) == []  # not again before another heartbeat timeout


def test_a_job_whose_worker_died_is_sent_again(client: TestClient) -> None:
    service: JobService = client.app.state.service  # type: ignore[attr-defined]
    job_id = str(uuid.uuid4())
    service.store.create_job(job_id, "simulate", {"name": "x"})
    assert service.store.claim(job_id, "w", stale_after_s=60, max_attempts=3) is not None
    age_heartbeat(service.store, job_id, service.settings.heartbeat_timeout_s + 5)
    assert service.sweep_once() == [job_id]
    assert _drain(service) == [(TASK_RUN_JOB, [job_id])]
    job = service.store.get_job(job_id, full=False)
    assert job is not None and job.status == "queued" and job.stage == "requeued"
