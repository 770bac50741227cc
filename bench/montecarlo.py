"""Benchmark: CE-5 Monte Carlo target shooting (default N = 10,000) wall time. Prints JSON.

Times the whole ``run_montecarlo`` (sampling, batched simulation, per-altitude hulls/ellipses/CEP)
and, separately, the statistics and the GeoJSON export. The numba cache is warmed first so the
figure is steady-state, not compile time.

Usage: python bench/montecarlo.py [--n 10000] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

from machine import cpu_model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    import numba

    from app.engine import load_case, simulate_batch
    from app.engine.montecarlo import resolve_altitudes, run_montecarlo

    case = load_case("ce5")
    t0 = time.perf_counter()
    simulate_batch(case, None, [case.ground_altitude_m])  # load / compile the numba core
    warmup_s = time.perf_counter() - t0
    load_before = os.getloadavg()

    t0 = time.perf_counter()
    res = run_montecarlo(case, args.n, None, args.seed)
    wall_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    geo = res.to_geojson(case)
    geojson_s = time.perf_counter() - t0
    landing = res.landing.stats

    print(
        json.dumps(
            {
                "benchmark": "montecarlo",
                "case": case.name,
                "n": args.n,
                "simulations": args.n + 1,
                "altitudes_m": list(resolve_altitudes(case, None)),
                "wall_s": round(wall_s, 2),
                "runs_per_s": round((args.n + 1) / wall_s, 1),
                "geojson_s": round(geojson_s, 3),
                "geojson_features": len(geo["features"]),
                "warmup_s": round(warmup_s, 2),
                "n_failed": res.n_failed,
                "landing": {
                    "cep_m": round(landing.cep_m, 1),
                    "convex_hull_area_km2": round(res.convex_hull_area_m2(case.ground_altitude_m) / 1e6, 3),
                    "ellipse_95_semi_axes_m": [
                        round(e.semi_major_m, 1) for e in landing.ellipses if e.probability == 0.95
                    ]
                    + [round(e.semi_minor_m, 1) for e in landing.ellipses if e.probability == 0.95],
                },
                "machine": {
                    "cpus": os.cpu_count(),
                    "processor": cpu_model(),
                    "numba_threads": numba.get_num_threads(),
                    "python": platform.python_version(),
                    "load_average_1min_before": round(load_before[0], 2),
                },
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
