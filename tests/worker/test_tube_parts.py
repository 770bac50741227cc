"""A tube job through the service: one part per worker process, each lock-stepping its share of the
subproblems (one simulation batch per round), as `tubes tube` does with one group per core.

Real parts: the store on SQLite files, Redis, Celery workers and `tubes tube` as subprocesses.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from datetime import timedelta
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from service_stack import API_KEY, Stack, wait_job
from sqlalchemy import update

from app.config import Settings, get_settings
from app.jobs import make_celery
from app.preflight import ResolvedJob
from app.store import JobStore, WorkerRow, utcnow
from worker.context import WorkerContext
from worker.execution import _start_tube, tube_part_count

pytestmark = pytest.mark.timeout(300)

SMALL_TUBE = {"altitudes_m": [5000, 1000], "population": 10, "generations": 3, "n": 20, "seed": 7}


def _settings(tmp_path: Path, **overrides: Any) -> Settings:
    values: dict[str, Any] = {
        "data_dir": tmp_path / "var", "database_url": f"sqlite:///{tmp_path / 'tubes.sqlite'}", "redis_url": None,
        "api_keys": [API_KEY], "sweep_interval_s": 0, "embedded_worker": False, **overrides,
    }  # fmt: skip
    return get_settings(**values)


def _rings(geojson: dict[str, Any]) -> dict[float, list[list[float]]]:
    return {
        float(f["properties"]["altitude_m"]): f["geometry"]["coordinates"][0]
        for f in geojson["features"]
        if f["properties"].get("kind") == "ring"
    }


def test_the_live_workers_pool_processes_are_summed(tmp_path: Path) -> None:
    store = JobStore(f"sqlite:///{tmp_path / 'tubes.sqlite'}")
    store.create_schema()
    assert store.live_worker_processes(12.0) == 0
    store.worker_beat("a#1", "a", 101, 2)
    store.worker_beat("b#1", "b", 102, 3)
    store.worker_beat("c#1", "c", 103)  # an older worker that does not say its pool size: one process
    assert store.live_worker_processes(12.0) == 6
    store.worker_beat("b#1", "b", 102, 1)  # a heartbeat carries the current size
    assert store.live_worker_processes(12.0) == 4
    with store.engine.begin() as conn:
        conn.execute(
            update(WorkerRow).where(WorkerRow.instance == "a#1").values(heartbeat_at=utcnow() - timedelta(seconds=60))
        )
    assert store.live_worker_processes(12.0) == 2  # a silent worker's processes are not there to take a part
    store.dispose()


def test_the_part_count_is_the_setting_else_the_live_processes_else_this_hosts(tmp_path: Path) -> None:
    store = JobStore(f"sqlite:///{tmp_path / 'tubes.sqlite'}")
    store.create_schema()

    def count(n_subproblems: int = 40, **overrides: Any) -> int:
        return tube_part_count(WorkerContext(_settings(tmp_path, **overrides), store), n_subproblems)

    assert count(worker_concurrency=3) == 3  # nobody has said they are alive yet: this host's pool
    store.worker_beat("a#1", "a", 101, 2)
    store.worker_beat("b#1", "b", 102, 1)
    assert count() == 3 and count(worker_concurrency=7) == 3
    assert count(tube_parts=5) == 5  # TUBES_TUBE_PARTS wins
    assert count(8, tube_parts=20) == 8  # never more parts than subproblems
    store.dispose()


def _submitted_tube(tmp_path: Path, settings: Settings, ce5: dict[str, Any], job: dict[str, Any]) -> str:
    from app.api.main import create_app

    with TestClient(create_app(settings)) as client:
        res = client.post(
            "/api/v1/jobs", json={"kind": "tube", "spec": {**ce5, "job": job}},
            headers={"Authorization": f"Bearer {API_KEY}"},
        )  # fmt: skip
    assert res.status_code == 202, res.text
    return str(res.json()["id"])


def test_a_replanned_tube_keeps_the_parts_it_made_first(tmp_path: Path, ce5: dict[str, Any]) -> None:
    """The planner died after making the parts and the pool changed size: the re-run must not re-split."""
    first = _settings(tmp_path, tube_parts=2)
    job_id = _submitted_tube(tmp_path, first, ce5, {"altitudes_m": [3000], "population": 10, "generations": 1, "n": 0})
    store = JobStore(first.store_url)
    job = store.claim(job_id, "test", stale_after_s=60, max_attempts=3)
    assert job is not None
    resolved = ResolvedJob.from_stored(job.spec)
    celery = make_celery(first)
    for parts in (2, 3):
        ctx = WorkerContext(_settings(tmp_path, tube_parts=parts), store)
        _start_tube(ctx, celery, job, resolved.case, resolved.settings)  # type: ignore[arg-type]
    assert store.part_count(job_id) == 2
    with store._session() as session:
        from sqlalchemy import select

        from app.store import JobPartRow

        payloads = session.execute(select(JobPartRow.payload).where(JobPartRow.job_id == job_id)).scalars().all()
    indices = sorted(sub["index"] for payload in payloads for sub in payload)
    assert indices == list(range(8))  # every subproblem in exactly one part
    assert sorted(len(p) for p in payloads) == [4, 4]  # round robin, as `tubes tube` splits
    store.dispose()


def test_the_service_draws_the_cli_rings_in_one_part_per_process(
    make_stack: Any, redis_url: str, ce5: dict[str, Any], tmp_path: Path
) -> None:
    """Same spec, same seed: identical ring coordinates from `tubes tube` and from a 2-process worker."""
    spec_path = tmp_path / "spec.json"
    spec = {**ce5, "job": SMALL_TUBE}
    spec_path.write_text(json.dumps(spec))
    out = tmp_path / "cli"
    tubes = str(Path(sys.executable).with_name("tubes"))
    cli = subprocess.run([tubes, "tube", str(spec_path), "--out", str(out), "--workers", "2"],
                         capture_output=True, text=True, timeout=240, check=False)  # fmt: skip
    assert cli.returncode == 0, cli.stderr[-3000:]
    cli_rings = _rings(json.loads((out / "tube.geojson").read_text()))
    cli_metrics = json.loads((out / "metrics.json").read_text())

    stack: Stack = make_stack(None, redis_url)
    stack.start_worker(concurrency=2, label="pool")
    stack.start_api()
    with stack.client() as client:
        res = client.post("/api/v1/jobs", json={"kind": "tube", "spec": spec})
        assert res.status_code == 202, res.text
        done = wait_job(client, res.json()["id"], timeout_s=180)
        assert done.job["status"] == "succeeded", (done.job, stack.logs())
        result = client.get(f"/api/v1/jobs/{done.job['id']}/result").json()
    assert result["properties"]["method"] == cli_metrics["method"] == "moead"
    service_rings = _rings(result)
    assert sorted(service_rings) == sorted(cli_rings) == [1000.0, 5000.0]
    for h, ring in cli_rings.items():
        assert service_rings[h] == ring, f"the rings at {h} m differ"
    # The same two round-robin groups as the CLI's two processes: the same cache, the same count.
    assert done.job["simulations_used"] == cli_metrics["simulations"]
    store = JobStore(stack.store_url)
    workers = store.part_workers(done.job["id"])
    # The worker's heartbeat carries the pool size it resolved from its command line's --concurrency.
    assert store.live_worker_processes(12.0) == 2
    store.dispose()
    assert len(workers) == 2, workers  # 16 subproblems in two parts, not 16 tasks
    assert len(set(workers.values())) == 2, f"both pool processes should have taken a part: {workers}"


def test_a_cancel_is_seen_inside_a_part_within_seconds(make_stack: Any, ce5: dict[str, Any]) -> None:
    """Embedded broker (no revoke): the part itself must notice the cancel and free its process."""
    stack: Stack = make_stack(None, None)
    stack.start_worker(concurrency=1, label="solo")
    stack.start_api()
    with stack.client() as client:
        # One part of 8 paper-sized subproblems: minutes of work in one lock-step loop.
        big = {**ce5, "job": {"altitudes_m": [3000], "population": 200, "generations": 100, "n": 0, "seed": 3}}
        res = client.post("/api/v1/jobs", json={"kind": "tube", "spec": big})
        assert res.status_code == 202, res.text
        big_id = res.json()["id"]
        wait_job(client, big_id, timeout_s=120, interval_s=0.1,
                 stop=lambda j: j["stage"] == "subproblems" and j["progress"] > 0.03)  # fmt: skip
        assert client.delete(f"/api/v1/jobs/{big_id}").json()["status"] == "cancelled"
        t0 = time.monotonic()
        res = client.post("/api/v1/jobs", json={"kind": "simulate", "spec": ce5})
        nxt = wait_job(client, res.json()["id"], timeout_s=60)
        freed_s = time.monotonic() - t0
        assert nxt.job["status"] == "succeeded", (nxt.job, stack.logs())
        assert freed_s < 15, f"the cancelled part held the only pool process for {freed_s:.1f} s"
        assert client.get(f"/api/v1/jobs/{big_id}").json()["status"] == "cancelled"


def test_pool_processes_share_the_cores_and_a_lone_step_takes_them_all() -> None:
    import numba

    from worker.context import all_cores, reset_context

    cores = os.cpu_count() or 1
    before = numba.get_num_threads()
    try:
        reset_context(2)  # what each of two pool processes runs at worker_process_init
        assert numba.get_num_threads() == max(1, min(cores // 2, numba.config.NUMBA_NUM_THREADS))
        with all_cores():  # the plan, the assembly's Monte Carlo check
            assert numba.get_num_threads() == min(cores, numba.config.NUMBA_NUM_THREADS)
        assert numba.get_num_threads() == max(1, min(cores // 2, numba.config.NUMBA_NUM_THREADS))
    finally:
        numba.set_num_threads(before)
