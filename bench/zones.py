"""Benchmark: hazard-zone landing probabilities against a large Monte Carlo. Prints JSON.

Four zones are laid around CE-5's landing cloud (a reference Monte Carlo of --ref runs, default
100,000): a square on the nominal landing, a strip east of it, a box in the cloud's tail and one
beyond it. Then --seeds Monte Carlo runs of --n landings each (default 20 x 2,000, the tube's
check) estimate each zone's probability with its 95 % Wilson interval, exactly as a job reports it
(``app.engine.live``). The requirement (issue 14): the reference probability lies inside the
interval in at least 19 of 20 seeds, for every zone.

Usage: python bench/zones.py [--ref 100000] [--n 2000] [--seeds 20]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

import numpy as np
from machine import cpu_model


def zone_feature(case: Any, name: str, box_m: tuple[float, float, float, float]) -> dict[str, Any]:
    e0, n0, e1, n1 = box_m
    e = np.array([e0, e1, e1, e0, e0])
    n = np.array([n0, n0, n1, n1, n0])
    lon, lat = case.enu_to_lonlat(e, n)
    ring = np.round(np.column_stack([lon, lat]), 9).tolist()
    ring[-1] = ring[0]
    return {"type": "Feature", "properties": {"name": name}, "geometry": {"type": "Polygon", "coordinates": [ring]}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--ref", type=int, default=100_000)
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--seeds", type=int, default=20)
    args = parser.parse_args()

    from app.engine import load_case
    from app.engine.live.outputs import live_outputs
    from app.engine.montecarlo import run_montecarlo
    from app.spec.zones import ZoneCollection

    case = load_case("ce5")
    ground = case.ground_altitude_m
    t0 = time.perf_counter()
    ref = run_montecarlo(case, args.ref, [ground], seed=10_000)
    ref_s = time.perf_counter() - t0
    land = ref.landing
    e, n = land.east_m, land.north_m
    se, sn = float(np.std(e)), float(np.std(n))
    me, mn = land.nominal_east_m, land.nominal_north_m
    boxes = {
        "nominal square": (me - 0.5 * se, mn - 0.5 * sn, me + 0.5 * se, mn + 0.5 * sn),
        "east strip": (me + 0.5 * se, mn - 3 * sn, me + 1.5 * se, mn + 3 * sn),
        "tail box": (me + 1.8 * se, mn - 1.0 * sn, me + 3.0 * se, mn + 1.0 * sn),
        "far box": (me + 3.5 * se, mn - 3 * sn, me + 8 * se, mn + 3 * sn),
    }
    zones = ZoneCollection.model_validate(
        {"type": "FeatureCollection", "features": [zone_feature(case, k, b) for k, b in boxes.items()]}
    )
    ll = case.enu_to_lonlat
    reference = {z.name: z for z in live_outputs(ref.live_clouds(), ground, ll, zones=zones).zones}

    covered = {name: 0 for name in boxes}
    widths: dict[str, list[float]] = {name: [] for name in boxes}
    t0 = time.perf_counter()
    for seed in range(args.seeds):
        mc = run_montecarlo(case, args.n, [ground], seed=seed)
        for z in live_outputs(mc.live_clouds(), ground, ll, zones=zones).zones:
            assert z.probability_ci is not None
            lo, hi = z.probability_ci
            p_ref = reference[z.name].probability
            assert p_ref is not None
            covered[z.name] += int(lo <= p_ref <= hi)
            widths[z.name].append(hi - lo)
    runs_s = time.perf_counter() - t0
    need = int(np.ceil(0.95 * args.seeds))
    print(
        json.dumps(
            {
                "benchmark": "zones",
                "case": case.name,
                "reference_runs": args.ref,
                "runs_per_seed": args.n,
                "seeds": args.seeds,
                "zones": {
                    name: {
                        "reference_probability": reference[name].probability,
                        "reference_ci": reference[name].probability_ci,
                        "seeds_covering": covered[name],
                        "mean_ci_width": round(float(np.mean(widths[name])), 5),
                    }
                    for name in boxes
                },
                "required_seeds_covering": need,
                "pass": all(c >= need for c in covered.values()),
                "reference_s": round(ref_s, 1),
                "seeds_s": round(runs_s, 1),
                "machine": {"cpu": cpu_model(), "cores": os.cpu_count(), "load_before": os.getloadavg()},
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
