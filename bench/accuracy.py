"""Benchmark: how exact the tube is, against a dense reference built from the engine. Prints JSON.

For each case, the tube is computed by the method under test (default ``faces`` at its default
settings, or ``--method moead``), and a reference is built independently of it: every 2-face of the
decision box on a uniform ``--cells`` x ``--cells`` grid (vertices and edges included), all simulated,
plus ``--interior`` uniform random points inside the box. Per altitude it reports (issue 11):

* ``outside_share`` / ``max_outside_m``: reference points farther than 10 m outside the ring, and the
  largest distance outside;
* ``missed_share``: area of the reference region (the union of the grid's mapped triangles) that the
  ring does not cover;
* ``unreachable_share``: ring area farther than 10 m from the reference region.

The reference region is itself a chord approximation: with 96 cells along the wind direction
(``--fine``), a +-90 degree arc of 8 km radius is cut by at most 8 km x (1 - cos(0.94 deg)) = 1.1 m,
and 8 cells along the other, nearly straight, parameters. Where the boundary is concave the grid's
chords claim a little unreachable area (counted as "missed" by an exact ring), where it is convex they
leave a little out (counted as "unreachable"): both figures are upper bounds. The reference *points*
are exact crossings.

Cases:

* ``ce5``: the built-in CE-5 case (its 15-degree wind-direction half width, the veering sounding).
* ``veer60``: CE-5 with the wind direction uncertain by +-60 degrees: a crescent, not star-shaped.
* ``veer90``: CE-5 with a wind that veers by 180 degrees between 11 km and the ground, a
  +-90-degree direction and +-30 % speed uncertainty: a wide C that wraps round its nominal point.
* ``spin``: CE-5 with the wind direction unknown (+-180 degrees): an annulus, a set with a hole.

Usage:
    python bench/accuracy.py                       # all cases, faces method
    python bench/accuracy.py --cases ce5 --method moead --budget 20000
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.machine import cpu_model

CE5 = Path(__file__).resolve().parent.parent / "app" / "engine" / "cases" / "ce5.json"
#: Reference cells of a case where the default grid is too coarse for its arcs ("*": every other
#: parameter): the full circle of ``spin`` at 18 km radius needs 192 cells for a 2.4 m chord error.
CASE_CELLS: dict[str, dict[str, int]] = {"spin": {"wind_direction_deg": 192, "*": 4}}
#: Every other case: 96 cells along the wind direction (a +-90 degree arc of 8 km radius: 1.1 m).
DEFAULT_CELLS: dict[str, int] = {"wind_direction_deg": 96}


def case_spec(name: str) -> dict[str, Any]:
    """The case dictionaries of the benchmark (the built-in CE-5 and two variants that are not star-shaped)."""
    spec = json.loads(CE5.read_text())
    spec = copy.deepcopy(spec)
    spec.pop("sources", None)
    unc = {u["name"]: u for u in spec["uncertainty"]}
    if name == "veer60":
        unc["wind_direction_deg"]["half_width"] = 60.0
    elif name == "veer90":
        unc["wind_direction_deg"]["half_width"] = 90.0
        unc["wind_speed_pct"]["half_width"] = 30.0
        spec["wind"] = {
            "altitudes_m": [1000.0, 3000.0, 5000.0, 7000.0, 9000.0, 11000.0],
            "speed_mps": [12.0, 16.0, 20.0, 24.0, 28.0, 30.0],
            "direction_from_deg": [90.0, 126.0, 162.0, 198.0, 234.0, 270.0],
        }
    elif name == "spin":
        unc["wind_direction_deg"]["half_width"] = 180.0
    elif name != "ce5":
        raise SystemExit(f"unknown case {name!r}")
    return spec


def star_shaped(region: Any, origin_east_m: float, origin_north_m: float, n: int = 720) -> bool:
    """Whether every segment from O^H to a point of the region's boundary stays in it (within 1 m)."""
    import numpy as np
    import shapely

    boundary = region.boundary
    pts = shapely.get_coordinates([boundary.interpolate(t, normalized=True) for t in np.linspace(0, 1, n)])
    o = np.broadcast_to([origin_east_m, origin_north_m], pts.shape)
    lines = shapely.linestrings(np.stack([o, pts], axis=1))
    return bool(np.all(shapely.covers(region.buffer(1.0), lines)))


def measure(
    name: str, method: str, budget: int | None, cells: int, fine: dict[str, int], interior: int
) -> dict[str, Any]:
    import numpy as np

    from app.engine import load_case
    from app.engine.reach import TubeSettings, compute_tube
    from app.engine.reach.accuracy import accuracy_figures, grid_reference

    case = load_case(case_spec(name))
    job: dict[str, Any] = {"method": method}
    if budget is not None:
        job["budget"] = budget
    settings = TubeSettings.from_job(case, job)
    compute_tube(case, settings.model_copy(update={"altitudes_m": (settings.altitudes_m[-1],), "mc_n": 0,
                                                   "budget": 2_000} if method == "faces" else {}))  # warm-up, fmt: skip
    t0 = time.perf_counter()
    result = compute_tube(case, settings)
    wall = time.perf_counter() - t0
    names = [p.name for p in case.uncertainty]
    columns = [names.index(n) for n in settings.parameters]
    hw = np.array([case.uncertainty[c].half_width for c in columns])
    t1 = time.perf_counter()
    own = CASE_CELLS.get(name, DEFAULT_CELLS)
    per_axis = [fine.get(names[c], own.get(names[c], own.get("*", cells))) for c in columns]
    east, north, regions = grid_reference(case, columns, hw, len(names), list(settings.altitudes_m), per_axis, interior)
    ref_s = time.perf_counter() - t1
    altitudes = []
    for a, h in enumerate(settings.altitudes_m):
        ring = result.tube.ring_at(h)
        geometry = getattr(ring, "geometry", None)
        if geometry is None:  # a moead ring
            import shapely

            geometry = shapely.Polygon(np.column_stack([ring.east_m, ring.north_m]))
        fig = accuracy_figures(geometry, np.column_stack([east[:, a], north[:, a]]), regions[a])
        altitudes.append(
            {
                "altitude_m": h,
                "outside_share": round(fig["outside_share"], 6),
                "max_outside_m": round(fig["max_outside_m"], 3),
                "missed_share": round(fig["missed_share"], 6),
                "unreachable_share": round(fig["unreachable_share"], 6),
                "ring_area_km2": round(fig["area_m2"] / 1e6, 4),
                "reference_area_km2": round(fig["reference_area_m2"] / 1e6, 4),
                "parts": getattr(ring, "n_parts", 1),
                "holes": getattr(ring, "n_holes", 0),
                "convex": bool(regions[a].area >= 0.999 * regions[a].convex_hull.area),
                "star_shaped_about_nominal": star_shaped(regions[a], ring.origin_east_m, ring.origin_north_m),
            }
        )
    metrics = result.metrics()
    return {
        "case": name,
        "method": method,
        "simulations": metrics["simulations"],
        "simulations_breakdown": metrics["simulations_breakdown"],
        "budget": metrics["budget"],
        "converged": metrics.get("converged"),
        "largest_error_m": metrics.get("largest_error_m"),
        "wall_time_s": round(wall, 3),
        "reference_simulations": len(east),
        "reference_cells": dict(zip(settings.parameters, per_axis, strict=True)),
        "reference_s": round(ref_s, 2),
        "worst": {
            "outside_share": max(a["outside_share"] for a in altitudes),
            "max_outside_m": max(a["max_outside_m"] for a in altitudes),
            "missed_share": max(a["missed_share"] for a in altitudes),
            "unreachable_share": max(a["unreachable_share"] for a in altitudes),
        },
        "altitudes": altitudes,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default="ce5,veer60,veer90,spin")
    ap.add_argument("--method", default="faces", choices=["faces", "moead"])
    ap.add_argument("--budget", type=int, default=None, help="job budget (default: the method's default)")
    ap.add_argument("--cells", type=int, default=8, help="reference grid cells along each parameter of every 2-face")
    ap.add_argument(
        "--fine", default="",
        help="NAME:CELLS,... reference cells along a parameter (default: 96 along the wind direction, "
        "a case's own in CASE_CELLS)",
    )
    ap.add_argument("--interior", type=int, default=4000, help="random reference points inside the box")
    args = ap.parse_args()
    fine = {k: int(v) for k, v in (item.split(":") for item in args.fine.split(",") if item)}
    out = {
        "benchmark": "accuracy",
        "machine": {"cpu_model": cpu_model(), "cores": os.cpu_count(), "python": platform.python_version()},
        "load_before": [round(v, 2) for v in os.getloadavg()],
        "cases": [
            measure(c, args.method, args.budget, args.cells, fine, args.interior) for c in args.cases.split(",")
        ],
        "load_after": [round(v, 2) for v in os.getloadavg()],
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
