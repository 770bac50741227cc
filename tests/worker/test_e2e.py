"""Jobs end to end over HTTP: real uvicorn, real Redis, real Celery worker processes, SQLite and PostgreSQL.

Budgets are small (a simulate job, Monte Carlo with tens to hundreds of runs, tubes of 8 small
subproblems) so that the whole module runs in about two minutes on two cores.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from geojson_checks import check_feature_collection
from service_stack import Stack, free_port, wait_job

pytestmark = pytest.mark.timeout(300)


def spec_with(ce5: dict[str, Any], **job: Any) -> dict[str, Any]:
    return {**ce5, "job": job} if job else dict(ce5)


def submit(client: httpx.Client, kind: str, spec: dict[str, Any]) -> str:
    res = client.post("/api/v1/jobs", json={"kind": kind, "spec": spec})
    assert res.status_code == 202, res.text
    job_id = res.json()["id"]
    assert res.headers["location"] == f"/api/v1/jobs/{job_id}"
    return str(job_id)


def assert_monotone(values: list[float]) -> None:
    assert all(b >= a for a, b in itertools.pairwise(values)), f"progress went backwards: {values}"


def origin(ce5: dict[str, Any]) -> tuple[float, float]:
    return ce5["deployment"]["longitude_deg"], ce5["deployment"]["latitude_deg"]


@pytest.fixture(params=["sqlite", "postgres"])
def store_url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    if request.param == "postgres":
        return str(request.getfixturevalue("pg_url"))
    return f"sqlite:///{tmp_path / 'tubes.sqlite'}"


def test_simulate_and_montecarlo_end_to_end(
    make_stack: Any, redis_url: str, store_url: str, ce5: dict[str, Any]
) -> None:
    stack: Stack = make_stack(store_url, redis_url)
    stack.start_worker(concurrency=1)
    stack.start_api()
    with stack.client() as client:
        sim_id = submit(client, "simulate", spec_with(ce5))
        mc_id = submit(client, "montecarlo", spec_with(ce5, n=40, seed=7, altitudes_m=[5000, 3000]))
        sim = wait_job(client, sim_id, timeout_s=120)
        mc = wait_job(client, mc_id, timeout_s=120)
        assert sim.job["status"] == "succeeded", (sim.job, stack.logs())
        assert mc.job["status"] == "succeeded", (mc.job, stack.logs())
        for polled in (sim, mc):
            assert_monotone(polled.progress)
            assert polled.job["progress"] == 1.0
            assert polled.job["attempts"] == 1
            assert polled.job["timings"]["run_s"] > 0
        assert sim.job["simulations_used"] == 1
        assert mc.job["simulations_used"] == 41  # 40 sampled runs and the nominal

        sim_fc = client.get(f"/api/v1/jobs/{sim_id}/result").json()
        counts = check_feature_collection(sim_fc, *origin(ce5))
        assert counts == {"LineString": 1, "Point": 1}
        res = client.get(f"/api/v1/jobs/{mc_id}/result")
        assert res.headers["content-type"].startswith("application/geo+json")
        counts = check_feature_collection(res.json(), *origin(ce5))
        assert counts.get("Polygon", 0) >= 2 and counts.get("MultiPoint", 0) >= 2, counts

        kml = client.get(f"/api/v1/jobs/{mc_id}/result", params={"format": "kml"})
        assert kml.status_code == 200
        placemarks = ET.fromstring(kml.text).findall(".//{http://www.opengis.net/kml/2.2}Placemark")
        assert len(placemarks) == len(res.json()["features"])
        csv_text = client.get(f"/api/v1/jobs/{mc_id}/result", params={"format": "csv"}).text
        rows = csv_text.strip().splitlines()
        assert rows[0].startswith("feature,kind,altitude_m") and len(rows) > 3 * 40


def test_worker_killed_mid_job_is_rerun_and_completes(make_stack: Any, redis_url: str, ce5: dict[str, Any]) -> None:
    stack: Stack = make_stack(None, redis_url)
    first = stack.start_worker(concurrency=1, label="doomed")
    stack.start_api()
    with stack.client() as client:
        job_id = submit(client, "montecarlo", spec_with(ce5, n=4000, seed=3, altitudes_m=[3000]))
        running = wait_job(client, job_id, until=("running", "succeeded", "failed"), interval_s=0.1)
        assert running.job["status"] == "running", running.job
        time.sleep(1.0)  # let it get into the simulations
        before = wait_job(client, job_id, until=(), stop=lambda j: True)
        assert before.job["status"] == "running", "the job finished before the worker could be killed"
        first.kill_group(signal.SIGKILL)  # the main process and its pool child, no warm shutdown

        # Nothing is running it now; the sweeper sees the heartbeat stop and re-queues it.
        requeued = wait_job(client, job_id, until=("queued", "succeeded", "failed"), timeout_s=30)
        assert requeued.job["status"] == "queued", requeued.job
        stack.start_worker(concurrency=1, label="rescuer")
        done = wait_job(client, job_id, timeout_s=120)
        assert done.job["status"] == "succeeded", (done.job, stack.logs())
        assert done.job["attempts"] == 2
        assert_monotone(running.progress + before.progress + requeued.progress + done.progress)
        check_feature_collection(client.get(f"/api/v1/jobs/{job_id}/result").json(), *origin(ce5))


def test_cancel_revokes_a_running_job(make_stack: Any, redis_url: str, ce5: dict[str, Any]) -> None:
    stack: Stack = make_stack(None, redis_url)
    stack.start_worker(concurrency=1)
    stack.start_api()
    with stack.client() as client:
        long_id = submit(client, "montecarlo", spec_with(ce5, n=20000, seed=1, altitudes_m=[3000]))
        wait_job(client, long_id, until=("running", "succeeded", "failed"), interval_s=0.1)
        res = client.delete(f"/api/v1/jobs/{long_id}")
        assert res.status_code == 200, res.text
        assert res.json()["status"] == "cancelled"
        assert client.delete(f"/api/v1/jobs/{long_id}").json()["status"] == "cancelled"  # idempotent
        # The single worker slot is free again only if the cancelled task really stopped.
        t0 = time.monotonic()
        next_id = submit(client, "simulate", spec_with(ce5))
        nxt = wait_job(client, next_id, timeout_s=60)
        assert nxt.job["status"] == "succeeded", (nxt.job, stack.logs())
        assert time.monotonic() - t0 < 60
        final = client.get(f"/api/v1/jobs/{long_id}").json()
        assert final["status"] == "cancelled" and final["progress"] < 1.0
        assert client.get(f"/api/v1/jobs/{long_id}/result").status_code == 409


def test_tube_fans_out_over_the_workers(make_stack: Any, redis_url: str, ce5: dict[str, Any]) -> None:
    from app.schemas.results import RESULT_MODELS
    from app.store import JobStore

    stack: Stack = make_stack(None, redis_url)
    stack.start_worker(concurrency=1, label="a")
    stack.start_worker(concurrency=1, label="b")
    stack.start_api()
    with stack.client() as client:
        spec = spec_with(ce5, altitudes_m=[3000], population=10, generations=3, n=30, seed=5)
        job_id = submit(client, "tube", spec)
        done = wait_job(client, job_id, timeout_s=180)
        assert done.job["status"] == "succeeded", (done.job, stack.logs())
        assert_monotone(done.progress)
        assert done.job["simulations_used"] > 8 * 10
        fc = client.get(f"/api/v1/jobs/{job_id}/result").json()
        counts = check_feature_collection(fc, *origin(ce5))
        rings = [f for f in fc["features"] if f["properties"].get("kind") == "ring"]
        assert len(rings) == 1 and counts["Polygon"] >= 1  # the ring, then the probability regions
        RESULT_MODELS["tube"].model_validate(fc)  # the documented model (OpenAPI) holds a real tube
        metrics = client.get(f"/api/v1/jobs/{job_id}/metrics").json()["metrics"]
        assert [m["altitude_m"] for m in metrics["altitudes"]] == [3000]
        assert metrics["simulations"] == done.job["simulations_used"]
        ring = next(f for f in fc["features"] if f["properties"].get("kind") == "ring")
        assert ring["properties"]["altitude_m"] == 3000
    store = JobStore(stack.store_url)
    workers = store.part_workers(job_id)
    store.dispose()
    # 8 subproblems at one altitude in one part per live worker process (two workers of one), each
    # part lock-stepping its four subproblems.
    assert len(workers) == 2, workers
    assert len({w for w in workers.values()}) == 2, f"the chord did not spread over the workers: {workers}"


def test_the_default_faces_tube_end_to_end(make_stack: Any, redis_url: str, ce5: dict[str, Any]) -> None:
    """A tube job with no method: the faces method in one worker process, through Redis and Celery.

    Its result is one Polygon or MultiPolygon ring per altitude plus the slider's levels, within its
    budget; metrics.json says the method, that refinement converged and what the interior check saw.
    """
    from app.schemas.results import RESULT_MODELS

    stack: Stack = make_stack(None, redis_url)
    stack.start_worker(concurrency=1)
    stack.start_api()
    with stack.client() as client:
        spec = spec_with(ce5, altitudes_m=[5000, 1000], n=100, seed=2, budget=4000, tolerance_m=5.0)
        job_id = submit(client, "tube", spec)
        done = wait_job(client, job_id, timeout_s=180)
        assert done.job["status"] == "succeeded", (done.job, stack.logs())
        assert_monotone(done.progress)
        fc = client.get(f"/api/v1/jobs/{job_id}/result").json()
        check_feature_collection(fc, *origin(ce5))
        RESULT_MODELS["tube"].model_validate(fc)
        assert fc["properties"]["method"] == "faces"
        rings = [f for f in fc["features"] if f["properties"].get("kind") == "ring"]
        assert sorted(f["properties"]["altitude_m"] for f in rings) == [1000, 5000]
        assert all(f["geometry"]["type"] in ("Polygon", "MultiPolygon") for f in rings)
        levels = [f for f in fc["features"] if f["properties"].get("kind") == "ring_level"]
        assert len(levels) >= 2 and {1000.0, 5000.0} <= {f["properties"]["altitude_m"] for f in levels}
        metrics = client.get(f"/api/v1/jobs/{job_id}/metrics").json()["metrics"]
        assert metrics["method"] == "faces" and metrics["converged"] is True
        assert metrics["simulations"] == done.job["simulations_used"] <= 4000
        assert all(c["outside_over_1m"] == 0 for c in metrics["interior_check"])
        # The day's context reaches the metrics through the worker's paced model too.
        assert "provenance" in metrics and "provenance" in fc["properties"]


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(entry.name))
    return out


@contextlib.contextmanager
def tubes_serve(
    tmp_path: Path, stop_signal: int = signal.SIGTERM, **settings: str
) -> Iterator[tuple[str, str, subprocess.Popen[bytes], Path]]:
    """`tubes serve` with no settings but ``settings`` (TUBES_*): yields (url, printed key, process, log)."""
    env = {k: v for k, v in os.environ.items() if k not in ("REDIS_URL", "DATABASE_URL") and not k.startswith("TUBES_")}
    env.update({f"TUBES_{name.upper()}": value for name, value in settings.items()})
    env["PYTHONUNBUFFERED"] = "1"
    port = free_port()
    tubes = str(Path(sys.executable).with_name("tubes"))
    log_path = tmp_path / "serve.log"
    with log_path.open("wb") as log:
        proc = subprocess.Popen(
            [tubes, "serve", "--port", str(port)], cwd=tmp_path, env=env, stdout=log, stderr=subprocess.STDOUT
        )
    try:
        url = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 60
        while True:
            assert proc.poll() is None, log_path.read_text()
            try:
                if httpx.get(url + "/api/v1/health", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            assert time.monotonic() < deadline, log_path.read_text()
            time.sleep(0.3)
        key = log_path.read_text().split("Authorization: Bearer ", 1)[1].split()[0]
        yield url, key, proc, log_path
    finally:
        proc.send_signal(stop_signal)
        proc.wait(timeout=30)


def test_tubes_serve_with_no_settings_runs_jobs(tmp_path: Path, ce5: dict[str, Any]) -> None:
    """The README's command on a fresh machine: no Redis, no database server, no key configured."""
    with tubes_serve(tmp_path) as (url, key, proc, log_path):
        assert httpx.get(url + "/api/v1/health").json()["embedded"] is True
        body = {"kind": "simulate", "spec": ce5}
        assert httpx.post(url + "/api/v1/jobs", json=body).status_code == 401  # writes stay protected
        with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {key}"}, timeout=30) as client:
            job_id = submit(client, "simulate", ce5)
            done = wait_job(client, job_id, timeout_s=120)
            assert done.job["status"] == "succeeded", (done.job, log_path.read_text()[-4000:])
            assert client.get("/api/v1/jobs/no-such-job").status_code == 404
        # The access log keeps writes and errors but not the successful polls (QuietStatusPolls).
        log_text = log_path.read_text()
        assert '"POST /api/v1/jobs HTTP/1.1" 202' in log_text
        assert '"GET /api/v1/jobs/no-such-job HTTP/1.1" 404' in log_text
        assert f'"GET /api/v1/jobs/{job_id} HTTP/1.1" 200' not in log_text and len(done.statuses) >= 1
        assert (tmp_path / "var" / "tubes.sqlite").exists() and (tmp_path / "var" / "broker.sqlite").exists()
        workers = _children(proc.pid)
        assert workers, "no embedded worker process"
    deadline = time.monotonic() + 30
    while any(Path(f"/proc/{pid}").exists() for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(Path(f"/proc/{pid}").exists() for pid in workers), "the embedded worker outlived the server"


def test_embedded_cancel_stops_the_running_task(tmp_path: Path, ce5: dict[str, Any]) -> None:
    # The embedded broker cannot broadcast a revoke: the task itself must notice the cancel (at
    # its next progress report or heartbeat) and free its worker slot, the only one here.
    with tubes_serve(tmp_path, worker_concurrency="1") as (url, key, _, log_path):
        client = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {key}"}, timeout=30)
        long_id = submit(client, "montecarlo", spec_with(ce5, n=200_000, seed=1))
        wait_job(client, long_id, until=("running",), interval_s=0.1, timeout_s=120)
        assert client.delete(f"/api/v1/jobs/{long_id}").json()["status"] == "cancelled"
        t0 = time.monotonic()
        next_id = submit(client, "simulate", ce5)
        nxt = wait_job(client, next_id, timeout_s=60)
        freed_s = time.monotonic() - t0
        assert nxt.job["status"] == "succeeded", (nxt.job, log_path.read_text()[-4000:])
        # 200,000 runs take minutes on two cores; the slot must be free long before.
        assert freed_s < 20, f"the cancelled task held the only worker slot for {freed_s:.1f} s"
        final = client.get(f"/api/v1/jobs/{long_id}").json()
        assert final["status"] == "cancelled" and final["progress"] < 1.0
        client.close()


def test_a_job_running_when_tubes_serve_stops_finishes_after_the_restart(tmp_path: Path, ce5: dict[str, Any]) -> None:
    # The server is killed (a crash, or the machine going down): its embedded worker dies with it
    # (parent-death signal, see app.server), the SQLite broker's delivered message is pruned at the
    # next start, so only the store can bring the job back.
    fast = {"heartbeat_timeout_s": "3", "sweep_interval_s": "0.5", "worker_concurrency": "1"}
    with tubes_serve(tmp_path, signal.SIGKILL, **fast) as (url, key, _, log_path):
        client = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {key}"}, timeout=30)
        job_id = submit(client, "montecarlo", spec_with(ce5, n=4000, seed=2, altitudes_m=[3000]))
        wait_job(client, job_id, until=("succeeded", "failed"), interval_s=0.1, stop=lambda j: j["progress"] > 0.05)
        client.close()
    with tubes_serve(tmp_path, **fast) as (url, key, _, log_path):
        client = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {key}"}, timeout=30)
        done = wait_job(client, job_id, timeout_s=180)
        assert done.job["status"] == "succeeded", (done.job, log_path.read_text()[-4000:])
        assert done.job["attempts"] == 2  # run once before the stop, once after
        assert_monotone(done.progress)
        client.close()


def test_tube_survives_a_worker_killed_during_fan_out(make_stack: Any, redis_url: str, ce5: dict[str, Any]) -> None:
    stack: Stack = make_stack(None, redis_url)
    doomed = stack.start_worker(concurrency=1, label="doomed")
    stack.start_worker(concurrency=1, label="steady")
    stack.start_api()
    with stack.client() as client:
        # Two parts (one per worker process) of four subproblems, each a few seconds of lock step.
        spec = spec_with(ce5, altitudes_m=[3000], population=16, generations=40, n=30, seed=9)
        job_id = submit(client, "tube", spec)
        wait_job(client, job_id, stop=lambda j: j["stage"] == "subproblems" and j["progress"] > 0.1, timeout_s=120)
        doomed.kill_group(signal.SIGKILL)
        stack.start_worker(concurrency=1, label="rescuer")
        done = wait_job(client, job_id, timeout_s=400)
        assert done.job["status"] == "succeeded", (done.job, stack.logs())
        assert done.job["attempts"] == 1  # the job itself never lost its run: only one part did
        check_feature_collection(client.get(f"/api/v1/jobs/{job_id}/result").json(), *origin(ce5))
    from sqlalchemy import select

    from app.store import JobPartRow, JobStore

    store = JobStore(stack.store_url)
    with store.engine.connect() as conn:
        attempts = conn.execute(select(JobPartRow.attempts).where(JobPartRow.job_id == job_id)).scalars().all()
    store.dispose()
    assert len(attempts) == 2 and max(attempts) == 2, f"no part was re-run after the kill: {attempts}"
