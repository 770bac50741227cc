"""Several hosts: two worker pools with their own host names and data directories, sharing one
Redis and one PostgreSQL (nothing else), one of them killed mid-tube: the other finishes the tube."""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Any

import pytest
from geojson_checks import check_feature_collection
from service_stack import Stack, wait_job

# About 3 minutes on 2 busy cores (one host does most of a 16 x 40 x 8 tube alone): in the slow set.
pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]


def test_a_tube_finishes_when_one_of_two_hosts_dies(
    make_stack: Any, redis_url: str, pg_url: str, tmp_path: Path, ce5: dict[str, Any]
) -> None:
    from app.store import JobStore

    stack: Stack = make_stack(pg_url, redis_url, TUBES_WORKER_HEARTBEAT_S="0.5", TUBES_WORKER_TIMEOUT_S="4")
    hosts = {}
    for name in ("alpha", "beta"):
        data_dir = tmp_path / f"host-{name}"
        data_dir.mkdir()
        # Hostname as Celery sees it (alpha-xxxx@<machine>) and a data directory of its own: what
        # they share is only what the service needs them to share, the broker and the store.
        hosts[name] = stack.start_worker(
            concurrency=1, label=name, TUBES_DATA_DIR=str(data_dir), NUMBA_CACHE_DIR=str(data_dir / "numba")
        )
    stack.start_api()
    with stack.client() as client:
        spec = {**ce5, "job": {"altitudes_m": [3000], "population": 16, "generations": 40, "n": 30, "seed": 4}}
        res = client.post("/api/v1/jobs", json={"kind": "tube", "spec": spec})
        assert res.status_code == 202, res.text
        job_id = res.json()["id"]
        store = JobStore(pg_url)
        try:
            # Kill alpha once it is running parts of this tube (the job is past its plan).
            wait_job(
                client, job_id, timeout_s=180, interval_s=0.2,
                stop=lambda j: j["stage"] == "subproblems"
                and any((w or "").startswith("alpha-") for w in store.part_workers(job_id).values()),
            )  # fmt: skip
            hosts["alpha"].kill_group(signal.SIGKILL)
            done = wait_job(client, job_id, timeout_s=360)
            assert done.job["status"] == "succeeded", (done.job, stack.logs())
            assert done.job["attempts"] == 1
            check_feature_collection(
                client.get(f"/api/v1/jobs/{job_id}/result").json(),
                ce5["deployment"]["longitude_deg"], ce5["deployment"]["latitude_deg"],
            )  # fmt: skip
            workers = store.part_workers(job_id)
        finally:
            store.dispose()
    # Every part has its result; the last runner of each is alpha (finished before the kill) or beta.
    assert len(workers) == 2  # one part per live worker process
    assert {(w or "").split("-")[0] for w in workers.values()} <= {"alpha", "beta"}
    assert any((w or "").startswith("beta-") for w in workers.values())
