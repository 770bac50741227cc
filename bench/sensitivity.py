"""Benchmark: CE-5 Sobol' analysis (default N = 1024, so N (k + 2) = 12,288 descents). Prints JSON.

Times the whole ``run_sobol`` (Saltelli design, batched simulation, SALib estimators with 200
bootstrap resamples for each of the 1 + 2 x (altitudes + 1) outputs) and reports the landing
distance indices and the screened parameters next to the paper's six.

Usage: python bench/sensitivity.py [--n 1024] [--seed 0]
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
    parser.add_argument("--n", type=int, default=1024)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    import numba

    from app.engine import load_case, simulate_batch
    from app.engine.reach import PAPER_PARAMETERS as PAPER_SIX
    from app.engine.sensitivity import LANDING_OUTPUT, run_sobol

    case = load_case("ce5")
    t0 = time.perf_counter()
    simulate_batch(case, None, [case.ground_altitude_m])  # load / compile the numba core
    warmup_s = time.perf_counter() - t0
    load_before = os.getloadavg()

    t0 = time.perf_counter()
    res = run_sobol(case, args.n, None, args.seed)
    wall_s = time.perf_counter() - t0
    land = res.indices[LANDING_OUTPUT]

    print(
        json.dumps(
            {
                "benchmark": "sensitivity",
                "case": case.name,
                "n_base": args.n,
                "simulations": res.n_simulations,
                "outputs": len(res.indices),
                "wall_s": round(wall_s, 2),
                "runs_per_s": round(res.n_simulations / wall_s, 1),
                "warmup_s": round(warmup_s, 2),
                "n_failed": res.n_failed,
                "landing_distance": {
                    name: {
                        "S1": round(float(land.S1[i]), 4),
                        "S1_conf": round(float(land.S1_conf[i]), 4),
                        "ST": round(float(land.ST[i]), 4),
                        "ST_conf": round(float(land.ST_conf[i]), 4),
                    }
                    for i, name in enumerate(land.names)
                },
                "selected_landing_distance_only": list(land.selected),
                "selected": list(res.selected),
                "paper_six": list(PAPER_SIX),
                "paper_six_missing": [p for p in PAPER_SIX if p not in res.selected],
                "extra_vs_paper": [p for p in res.selected if p not in PAPER_SIX],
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
