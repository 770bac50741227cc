"""Benchmark: a re-prediction from a tracked state (issue 14). Prints JSON.

The state is CE-5's nominal flight at 5 km (position half width 50 m, velocity 1 m/s), the rings
at 3 km and the ground. Measured:

* ``engine``: the tube job resolved and run in this process (``compute_tube``, one process per core);
* ``service`` (with ``--serve``): the same job through an embedded ``tubes serve`` started in a
  temporary directory, from POST /api/v1/jobs to the job's success (what a recovery team waits);
* the full tube (from deployment, same settings and altitudes): the tracked ground ring must be
  smaller and must contain the nominal flight's landing (the continuation of the state).

Targets (issue 14): under 15 s through the service on this machine, under 5 s with the engine
speed-up of issue 12.

Usage: python bench/repredict.py [--budget 20000] [--serve] [--skip-full]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from machine import cpu_model


def tracked_spec(budget: int) -> tuple[dict[str, Any], tuple[float, float]]:
    from app.engine import load_case, simulate
    from app.engine.geo import enu_to_lonlat

    case = load_case("ce5")
    tr = simulate(case)
    i = int((tr.altitude_m > 5000.0).sum())
    lon, lat = enu_to_lonlat(case, tr.east_m[i], tr.north_m[i])
    spec = case.to_dict()
    spec["state"] = {
        "time_s": float(tr.time_s[i]),
        "latitude_deg": float(lat),
        "longitude_deg": float(lon),
        "altitude_m": float(tr.altitude_m[i]),
        "velocity_enu_mps": [float(tr.v_east_mps[i]), float(tr.v_north_mps[i]), float(tr.v_up_mps[i])],
        "stage": case.stages[-1].name,
        "time_in_stage_s": float(tr.time_s[i]) - case.stages[-1].trigger.value,
        "half_widths": {"position_m": 50.0, "velocity_mps": 1.0},
    }
    spec["job"] = {"altitudes_m": [3000.0, case.ground_altitude_m], "budget": budget}
    return spec, (tr.landing_east_m, tr.landing_north_m)


def ring_polygon(result: Any, altitude_m: float) -> Any:
    import numpy as np
    import shapely

    r = result.ring(altitude_m)
    return shapely.Polygon(np.column_stack([r.east_m, r.north_m]))


def through_service(spec: dict[str, Any]) -> dict[str, Any]:
    import httpx

    with tempfile.TemporaryDirectory() as tmp:
        env = {
            k: v for k, v in os.environ.items() if k not in ("REDIS_URL", "DATABASE_URL") and not k.startswith("TUBES_")
        }
        env["PYTHONUNBUFFERED"] = "1"
        port = 8600 + os.getpid() % 300
        log = Path(tmp) / "serve.log"
        tubes = str(Path(sys.executable).with_name("tubes"))
        with log.open("wb") as fh:
            proc = subprocess.Popen([tubes, "serve", "--port", str(port)], cwd=tmp, env=env, stdout=fh, stderr=fh)
        try:
            url = f"http://127.0.0.1:{port}"
            deadline = time.monotonic() + 120
            while True:
                try:
                    if httpx.get(url + "/api/v1/health", timeout=2).status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise RuntimeError(log.read_text()[-2000:])
                time.sleep(0.3)
            key = log.read_text().split("Authorization: Bearer ", 1)[1].split()[0]
            headers = {"Authorization": f"Bearer {key}"}
            with httpx.Client(base_url=url, headers=headers, timeout=30) as client:
                # A first small job warms the worker (numba load), as a running service already is.
                warm = client.post("/api/v1/jobs", json={"kind": "simulate", "spec": {k: v for k, v in spec.items()
                                                                                       if k != "job"}})  # fmt: skip
                while client.get(f"/api/v1/jobs/{warm.json()['id']}").json()["status"] not in ("succeeded", "failed"):
                    time.sleep(0.2)
                t0 = time.perf_counter()
                res = client.post("/api/v1/jobs", json={"kind": "tube", "spec": spec})
                job_id = res.json()["id"]
                while True:
                    job = client.get(f"/api/v1/jobs/{job_id}").json()
                    if job["status"] in ("succeeded", "failed", "cancelled"):
                        break
                    time.sleep(0.1)
                wall = time.perf_counter() - t0
            return {"status": job["status"], "wall_s": round(wall, 2), "simulations": job.get("simulations_used")}
        finally:
            proc.terminate()
            proc.wait(timeout=30)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--budget", type=int, default=20_000)
    parser.add_argument("--serve", action="store_true", help="also time it through an embedded `tubes serve`")
    parser.add_argument("--skip-full", action="store_true", help="skip the full tube from deployment")
    args = parser.parse_args()

    import shapely

    from app.engine.reach import compute_tube
    from app.preflight import resolve
    from app.spec import JobKind, Spec

    spec, landing = tracked_spec(args.budget)
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    job = resolve(JobKind.tube, Spec.from_dict(spec))
    tracked = compute_tube(job.case, job.settings)  # type: ignore[arg-type]
    engine_s = time.perf_counter() - t0
    ground = job.case.ground_altitude_m
    ring = ring_polygon(tracked, ground)
    out: dict[str, Any] = {
        "benchmark": "repredict",
        "case": "ce5",
        "state_altitude_m": spec["state"]["altitude_m"],
        "half_widths": spec["state"]["half_widths"],
        "altitudes_m": list(job.settings.altitudes_m),  # type: ignore[union-attr]
        "budget": args.budget,
        "engine": {"wall_s": round(engine_s, 2), "simulations": tracked.simulations.get("total")},
        "tracked_ground_ring_km2": round(ring.area / 1e6, 3),
        "contains_nominal_landing": bool(ring.contains(shapely.Point(*landing))),
    }
    if not args.skip_full:
        full_spec = {k: v for k, v in spec.items() if k != "state"}
        full_job = resolve(JobKind.tube, Spec.from_dict(full_spec))
        t0 = time.perf_counter()
        full = compute_tube(full_job.case, full_job.settings)  # type: ignore[arg-type]
        out["full"] = {"wall_s": round(time.perf_counter() - t0, 2),
                       "ground_ring_km2": round(ring_polygon(full, ground).area / 1e6, 3)}  # fmt: skip
        out["tracked_over_full_area"] = round(ring.area / ring_polygon(full, ground).area, 4)
    if args.serve:
        out["service"] = through_service(spec)
    out["machine"] = {"cpu": cpu_model(), "cores": os.cpu_count(), "load_before": load_before}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
