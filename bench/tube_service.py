"""Benchmark: one CE-5 tube job through the CLI and through the service. Prints JSON.

The same spec (CE-5, ``job.budget`` 20,000 and seed 0 by default; ``--paper`` for the paper's
population 200 and 100 generations) is run

* ``cli``: ``tubes tube SPEC --out DIR`` (one lock-step group per core in a spawn pool), timed from the
  command's start to its exit;
* ``embedded``: ``tubes serve`` with no broker (SQLite store and broker, embedded worker pool of one
  process per core), timed from POST /api/v1/jobs to the first poll that sees it succeeded;
* ``redis1``: the API and one Celery worker of one pool process on Redis (numba threads = cores, as
  the service runs it), ``redis1_1core``: the same with one numba thread (one core: the baseline of
  the scaling figure), ``redis2``: one worker of two pool processes (one thread each, as the worker
  sets them; a step no other process shares takes every core, as in a deployment).

Every service mode first runs a small warm-up tube (the API's and the store's first requests; each
pool process has already loaded the engine's modules and kernels when it came up, worker.warmup),
then the job ``--repeats`` times one after another (default 3): the median wall time is the mode's
figure and ``walls_s`` lists them all. The CLI pays its start-up every time, which is part of what a
user waits for. The runs also check that every mode drew the same rings as the CLI (same seed, same
rings) and that the repeats drew the same rings.

Ratios: ``service_over_cli`` (target <= 1.1 for embedded and redis2; also against the CLI's compute
time alone, ``service_over_cli_compute``, its metrics.json ``wall_time_s``) and ``speedup_2_over_1``
(redis1_1core over redis2: one to two processes, target >= 1.8).

Usage (on a quiet machine; Redis running; about 5 minutes at budget 20,000):
    python bench/tube_service.py --redis-url redis://127.0.0.1:6379/4
    python bench/tube_service.py --budget 3000 --altitudes 9000,5000,1000 --modes cli,embedded   # a quick check
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "bench"))

from machine import cpu_model  # noqa: E402

KEY = "bench-tube-service"
MODES = ("cli", "embedded", "redis1", "redis1_1core", "redis2")
WARM_UP_JOB = {"altitudes_m": [3000], "population": 10, "generations": 1, "n": 10, "seed": 1}


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("REDIS_URL", "DATABASE_URL") and not k.startswith("TUBES_")}
    env["PYTHONUNBUFFERED"] = "1"
    env.update(extra)
    return env


def _rings(geojson: dict[str, Any]) -> dict[float, list[list[float]]]:
    return {
        float(f["properties"]["altitude_m"]): f["geometry"]["coordinates"][0]
        for f in geojson["features"]
        if f["properties"].get("kind") == "ring"
    }


def run_cli(spec_path: Path, work: Path) -> dict[str, Any]:
    out = work / "cli-out"
    tubes = str(Path(sys.executable).with_name("tubes"))
    t0 = time.perf_counter()
    proc = subprocess.run([tubes, "tube", str(spec_path), "--out", str(out)], env=_clean_env(), cwd=work,
                          capture_output=True, text=True, check=False)  # fmt: skip
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"tubes tube failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    metrics = json.loads((out / "metrics.json").read_text())
    return {
        "wall_s": round(wall, 2),
        "engine_wall_s": round(metrics["wall_time_s"], 2),
        "simulations": metrics["simulations"],
        "method": metrics.get("method"),
        "rings": _rings(json.loads((out / "tube.geojson").read_text())),
    }


class Service:
    """The processes of one service deployment, all in their own process groups (stopped together)."""

    def __init__(self, work: Path) -> None:
        self.work = work
        self.procs: list[subprocess.Popen[bytes]] = []
        self.url = ""

    def spawn(self, args: list[str], env: dict[str, str], log_name: str) -> subprocess.Popen[bytes]:
        with (self.work / log_name).open("ab") as log:
            proc = subprocess.Popen(args, cwd=self.work, env=env, stdout=log, stderr=subprocess.STDOUT,
                                    start_new_session=True)  # fmt: skip
        self.procs.append(proc)
        return proc

    def wait_ready(self, timeout_s: float = 90.0) -> None:
        import httpx

        deadline = time.monotonic() + timeout_s
        while True:
            if any(p.poll() is not None for p in self.procs):
                raise RuntimeError(f"a service process exited; logs in {self.work}")
            try:
                if httpx.get(self.url + "/api/v1/health", timeout=2).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError(f"the service did not answer within {timeout_s} s; logs in {self.work}")
            time.sleep(0.3)

    def stop(self) -> None:
        for proc in reversed(self.procs):
            if proc.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGTERM)
                try:
                    proc.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    with contextlib.suppress(ProcessLookupError):
                        os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()


@contextlib.contextmanager
def embedded(work: Path) -> Iterator[Service]:
    service = Service(work)
    port = _free_port()
    service.url = f"http://127.0.0.1:{port}"
    tubes = str(Path(sys.executable).with_name("tubes"))
    env = _clean_env(TUBES_API_KEYS=KEY, TUBES_DATA_DIR=str(work / "var"))
    try:
        service.spawn([tubes, "serve", "--port", str(port)], env, "serve.log")
        service.wait_ready()
        yield service
    finally:
        service.stop()


@contextlib.contextmanager
def on_redis(work: Path, redis_url: str, processes: int, numba_threads: int | None) -> Iterator[Service]:
    service = Service(work)
    port = _free_port()
    service.url = f"http://127.0.0.1:{port}"
    queue = f"bench-tube-{uuid.uuid4().hex[:8]}"
    env = _clean_env(
        REDIS_URL=redis_url, DATABASE_URL=f"sqlite:///{work / 'tubes.sqlite'}", TUBES_DATA_DIR=str(work / "var"),
        TUBES_API_KEYS=KEY, TUBES_QUEUE=queue, TUBES_EMBEDDED_WORKER="false",
    )  # fmt: skip
    worker_env = dict(env)
    if numba_threads is not None:
        worker_env["NUMBA_NUM_THREADS"] = str(numba_threads)
    try:
        service.spawn([sys.executable, "-c", f"from app.server import run; run('127.0.0.1', {port})"], env, "api.log")
        worker = service.spawn(
            [sys.executable, "-m", "celery", "-A", "worker.celery_app", "worker", "--pool", "prefork",
             "--concurrency", str(processes), "--queues", queue, "--hostname", f"bench-{queue}@%h",
             "--without-gossip", "--without-mingle", "--without-heartbeat", "--loglevel", "INFO"],
            worker_env, "worker.log",
        )  # fmt: skip
        service.wait_ready()
        deadline = time.monotonic() + 90
        while " ready." not in (work / "worker.log").read_text(errors="replace"):
            if worker.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the worker did not start; logs in {work}")
            time.sleep(0.3)
        yield service
    finally:
        service.stop()
        import redis

        client = redis.Redis.from_url(redis_url)
        client.delete(queue)
        client.close()


def run_job(service: Service, spec: dict[str, Any], timeout_s: float) -> dict[str, Any]:
    """POST a tube job and poll it every 0.1 s; wall time from the POST to the poll that sees it end."""
    import httpx

    with httpx.Client(base_url=service.url, headers={"Authorization": f"Bearer {KEY}"}, timeout=60) as client:
        t0 = time.perf_counter()
        res = client.post("/api/v1/jobs", json={"kind": "tube", "spec": spec})
        post_s = time.perf_counter() - t0
        if res.status_code != 202:
            raise RuntimeError(f"POST /api/v1/jobs: {res.status_code} {res.text[:2000]}")
        job_id = res.json()["id"]
        while True:
            job = client.get(f"/api/v1/jobs/{job_id}").json()
            if job["status"] in ("succeeded", "failed", "cancelled"):
                break
            if time.perf_counter() - t0 > timeout_s:
                raise RuntimeError(f"job {job_id} not done after {timeout_s} s: {job}")
            time.sleep(0.1)
        wall = time.perf_counter() - t0
        if job["status"] != "succeeded":
            raise RuntimeError(f"job {job_id} {job['status']}: {job.get('error')}")
        result = client.get(f"/api/v1/jobs/{job_id}/result").json()
    return {
        "wall_s": round(wall, 2),
        "phases_s": {"post_s": round(post_s, 3), **_phases(job)},
        "simulations": job.get("simulations_used"),
        "method": (result.get("properties") or {}).get("method"),
        "rings": _rings(result),
    }


def _phases(job: dict[str, Any]) -> dict[str, float]:
    """The job's own clock (its ``timings``): queued (stored to claimed) and run (claimed to result stored).

    With ``post_s`` (the POST's answer) they leave, of the wall time, what it took a poll to see the end.
    """
    timings = job.get("timings") or {}
    return {k: round(float(timings[k]), 3) for k in ("queued_s", "run_s") if timings.get(k) is not None}


def run_service(service: Service, spec: dict[str, Any], timeout_s: float, repeats: int) -> dict[str, Any]:
    """The warm-up job, then ``repeats`` runs of the job one after another: the median run, and every wall time."""
    base = {k: v for k, v in spec.items() if k != "job"}
    run_job(service, {**base, "job": WARM_UP_JOB}, timeout_s)
    runs = sorted((run_job(service, spec, timeout_s) for _ in range(repeats)), key=lambda r: float(r["wall_s"]))
    median = dict(runs[len(runs) // 2])
    median["walls_s"] = [r["wall_s"] for r in runs]
    median["same_rings_each_run"] = all(r["rings"] == runs[0]["rings"] for r in runs)
    return median


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--budget", type=int, default=20_000, help="job.budget (ignored with --paper)")
    parser.add_argument("--paper", action="store_true", help="the paper's population 200 and 100 generations")
    parser.add_argument("--altitudes", default=None, help="comma-separated ring altitudes, m (default the paper's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--modes", default=",".join(MODES), help=f"comma-separated, of {', '.join(MODES)}")
    parser.add_argument("--redis-url", default=os.environ.get("TUBES_TEST_REDIS_URL", "redis://127.0.0.1:6379/4"))
    parser.add_argument("--timeout-s", type=float, default=6 * 3600)
    parser.add_argument("--repeats", type=int, default=3, help="runs of the job per mode (median reported)")
    args = parser.parse_args()
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    unknown = sorted(set(modes) - set(MODES))
    if unknown:
        parser.error(f"unknown modes {unknown}; known: {', '.join(MODES)}")

    from app.engine import load_case

    job: dict[str, Any] = {"seed": args.seed}
    job.update({"population": 200, "generations": 100} if args.paper else {"budget": args.budget})
    if args.altitudes:
        job["altitudes_m"] = [float(a) for a in args.altitudes.split(",")]
    spec = {**load_case("ce5").to_dict(), "job": job}
    runs: dict[str, dict[str, Any]] = {}
    load_before = [round(v, 2) for v in os.getloadavg()]
    with tempfile.TemporaryDirectory(prefix="bench-tube-service-") as tmp:
        root = Path(tmp)
        spec_path = root / "spec.json"
        spec_path.write_text(json.dumps(spec))
        for mode in modes:
            work = root / mode
            work.mkdir()
            print(f"bench: {mode} ...", file=sys.stderr, flush=True)
            if mode == "cli":
                runs[mode] = run_cli(spec_path, work)
                continue
            if mode == "embedded":
                stack = embedded(work)
            else:
                processes = 2 if mode == "redis2" else 1
                # redis1_1core is pinned to one numba thread (the one-core baseline). redis2 is left as a
                # deployment runs it: each pool process starts with cores / pool threads, and a step that
                # no other process shares (a faces job, a moead plan or check) takes every core.
                stack = on_redis(work, args.redis_url, processes, 1 if mode == "redis1_1core" else None)
            with stack as service:
                runs[mode] = run_service(service, spec, args.timeout_s, max(1, args.repeats))
    reference = runs.get("cli")
    out: dict[str, Any] = {
        "benchmark": "tube_service",
        "machine": {
            "cpu_model": cpu_model(),
            "cores": os.cpu_count(),
            "load_before": load_before,
            "load_after": [round(v, 2) for v in os.getloadavg()],
        },
        "job": job,
        "runs": {},
    }
    for mode, run in runs.items():
        entry = {k: v for k, v in run.items() if k != "rings"}
        if reference is not None and mode != "cli":
            entry["same_rings_as_cli"] = run["rings"] == reference["rings"]
            entry["service_over_cli"] = round(run["wall_s"] / reference["wall_s"], 3)
            # Against the CLI's own compute time (metrics.json wall_time_s: plan, solve, assembly),
            # without its start-up (imports, the engine's cache, the spawn pool).
            entry["service_over_cli_compute"] = round(run["wall_s"] / reference["engine_wall_s"], 3)
        out["runs"][mode] = entry
    if "redis1_1core" in runs and "redis2" in runs:
        out["speedup_2_over_1"] = round(runs["redis1_1core"]["wall_s"] / runs["redis2"]["wall_s"], 3)
    if "redis1" in runs and "redis2" in runs:
        out["redis1_over_redis2"] = round(runs["redis1"]["wall_s"] / runs["redis2"]["wall_s"], 3)
    out["targets"] = {"service_over_cli_max": 1.1, "speedup_2_over_1_min": 1.8}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
