"""Benchmark: hazard-zone landing probabilities against a large Monte Carlo. Prints JSON.

Four zones are laid around CE-5's landing cloud (a reference Monte Carlo of --ref runs, default
100,000): a square on the nominal landing, a strip east of it, a box in the cloud's tail and one
beyond it. Then --seeds Monte Carlo runs of --n landings each (default 20 x 2,000, the tube's
check) estimate each zone's probability with its exact 95 % Clopper-Pearson interval, exactly as a
job reports it (``app.engine.live``, through ``live_outputs``; samples = runs that landed), from the
sample a default tube job draws: its design is read from a resolved CE-5 tube (``mc_design``,
scrambled Sobol' points for the faces method; ``--design random`` for pseudo-random points, the
paper's and a moead tube's). The requirement (issue 14): the reference probability lies inside the
seed's interval in at least 19 of 20 seeds, for every zone.

The reference is pseudo-random whatever the seeds' design: an estimate from another method, not
from the one under test. With Sobol' points the seeds' binomial interval is conservative: their
estimates spread less than independent draws would (``spread_over_binomial``, the seeds' standard
deviation over sqrt(p_ref (1 - p_ref) / n); about 1 for random points), so the exact binomial hit
rates below, computed as if the draws were independent, are lower bounds for them.

What is judged. The interval under test is the seed's: it claims to hold the true p with at least
95 % probability. The true p is unknown; the reference estimate p_ref stands in for it. The reference
draws its samples from seed 10,000, the seeds from 0..19: independent numpy streams (SeedSequence),
no run shared, so the reference's error is independent of each seed's.

How the reference's own error is handled. Its standard error is sqrt(n / ref) = 0.14 of a seed's
(with the defaults: 2,000 vs 100,000 runs), so the spread of seed estimate minus p_ref is sqrt(1.02)
that of the seed estimate minus the true p: under a normal approximation, a 95 % interval's hit rate
on p_ref is 94.8 % instead of 95 % (P(|Z| < 1.96 / sqrt(1.02))). That is small beside the seeds' own
binomial luck, and the exact interval's conservatism offsets it where p is small (its hit rate is
96-99 % for the tail and far boxes, but only 95.1-95.2 % for the two zones at p ~ 0.15-0.23, where
it is nearly exact). The criterion is kept as the issue states it: p_ref inside the seed's interval,
neither the interval nor p_ref widened for the reference's error (overlapping two intervals would be
a much weaker test). What the reference's error could do is reported per zone instead:
``reference_ci`` (the reference's own 95 % interval), and the exact binomial hit rate of a seed
interval on p_ref, computed with the seeds' sample count n,

    hit(q) = sum over k of Binom(k; n, q) [lo(k) <= p_ref <= hi(k)],

at q = p_ref (``hit_rate_at_reference``: the truth equal to the reference) and at q = either end of
the reference's interval (``hit_rate_truth_at_reference_ci``: the truth as far off as the reference
plausibly is). All seeds are judged against the one reference, so its error is shared by them (a
miss in one seed is not independent of a miss in another); these rates say how much that matters.
And even an interval of exactly 95 % passes "19 of 20" only with probability 0.74
(0.95^20 + 20 x 0.05 x 0.95^19): ``pass_probability`` is P(at least 19 of 20 seeds) at
``hit_rate_at_reference``, the chance this run had of passing. The seeds are fixed (0..19), so a run
repeats its verdict; ``misses`` lists the seeds whose interval missed p_ref, with k and on which side
p_ref lay (misses all on one side would point to a bias rather than to chance).

Usage: python bench/zones.py [--ref 100000] [--n 2000] [--seeds 20]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import Counter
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
    parser.add_argument("--design", choices=("job", "random", "sobol"), default="job",
                        help="the seeds' sample design (default: a default CE-5 tube job's)")  # fmt: skip
    args = parser.parse_args()

    from scipy.stats import binom

    from app.engine import load_case
    from app.engine.live.outputs import live_outputs
    from app.engine.live.zones import clopper_pearson_interval
    from app.engine.montecarlo import run_montecarlo
    from app.spec.zones import ZoneCollection

    case = load_case("ce5")
    design = args.design
    if design == "job":
        from app.preflight import resolve
        from app.spec import Spec

        design = resolve("tube", Spec.model_validate({**case.to_dict(), "job": {}})).settings.mc_design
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
    estimates: dict[str, list[float]] = {name: [] for name in boxes}
    misses: dict[str, list[dict[str, Any]]] = {name: [] for name in boxes}
    sample_counts: list[int] = []
    t0 = time.perf_counter()
    for seed in range(args.seeds):
        mc = run_montecarlo(case, args.n, [ground], seed=seed, design=design)
        for z in live_outputs(mc.live_clouds(), ground, ll, zones=zones).zones:
            assert z.probability_ci is not None
            lo, hi = z.probability_ci
            p_ref = reference[z.name].probability
            assert p_ref is not None
            covered[z.name] += int(lo <= p_ref <= hi)
            if not lo <= p_ref <= hi:
                side = "reference below" if p_ref < lo else "reference above"
                misses[z.name].append({"seed": seed, "k": z.n_inside, "ci": [lo, hi], "side": side})
            widths[z.name].append(hi - lo)
            estimates[z.name].append(float(z.probability or 0.0))
            sample_counts.append(z.n_samples)
    runs_s = time.perf_counter() - t0
    need = int(np.ceil(0.95 * args.seeds))

    # Exact hit rates of a seed's interval on p_ref (see the module docstring); with the seeds'
    # sample count (the most common one, should some seed have lost runs).
    n_seed = Counter(sample_counts).most_common(1)[0][0]
    ks = np.arange(n_seed + 1)
    bounds = np.array([clopper_pearson_interval(int(k), n_seed) for k in ks])

    def hit_rate(p_ref: float, q: float) -> float:
        inside = (bounds[:, 0] <= p_ref) & (p_ref <= bounds[:, 1])
        return float(binom.pmf(ks[inside], n_seed, q).sum())

    diagnostics: dict[str, dict[str, Any]] = {}
    for name in boxes:
        p_ref = reference[name].probability
        ci_ref = reference[name].probability_ci
        assert p_ref is not None and ci_ref is not None
        at_ref = hit_rate(p_ref, p_ref)
        binomial_sd = float(np.sqrt(p_ref * (1.0 - p_ref) / n_seed))
        diagnostics[name] = {
            "spread_over_binomial": round(float(np.std(estimates[name], ddof=1)) / binomial_sd, 3)
            if binomial_sd > 0
            else None,
            "hit_rate_at_reference": round(at_ref, 4),
            "hit_rate_truth_at_reference_ci": [round(hit_rate(p_ref, q), 4) for q in ci_ref],
            "pass_probability": round(float(binom.sf(need - 1, args.seeds, at_ref)), 3),
        }
    print(
        json.dumps(
            {
                "benchmark": "zones",
                "case": case.name,
                "reference_runs": args.ref,
                "runs_per_seed": args.n,
                "design": design,
                "reference_design": "random",
                "seeds": args.seeds,
                "interval": "exact (Clopper-Pearson) 95 %",
                "seed_sample_counts": sorted(set(sample_counts)),
                "zones": {
                    name: {
                        "reference_probability": reference[name].probability,
                        "reference_ci": reference[name].probability_ci,
                        "seeds_covering": covered[name],
                        "mean_ci_width": round(float(np.mean(widths[name])), 5),
                        **diagnostics[name],
                        "misses": misses[name],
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
