"""Benchmark: the CE-5 reachable tube at the paper's settings and at a reduced budget. Prints JSON.

For each run: wall time, simulations (total and per part), population / generations actually used,
and per altitude the ring area, the share of Monte Carlo points inside the ring and the ring area over
the Monte Carlo hull area. When both runs are available, the reduced run's ring area over the paper
run's ring area per altitude.

The paper-settings run takes about an hour on 2 cores. Its subproblem results can be saved
(``--save DIR``) and reused (``--paper-from DIR``) so the reduced run can be compared without
re-running it.

Usage:
    python bench/tube.py --runs paper,reduced --budget 20000 --save bench/out/tube
    python bench/tube.py --runs reduced --paper-from bench/out/tube
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def _machine() -> dict[str, Any]:
    model = ""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        for line in out.splitlines():
            if line.startswith("Model name"):
                model = line.split(":", 1)[1].strip()
    except OSError:
        pass
    return {"cpu_model": model, "cores": os.cpu_count(), "python": platform.python_version()}


def _load() -> list[float]:
    return [round(v, 2) for v in os.getloadavg()]


def run(case: Any, job: dict[str, Any], workers: int | None, label: str, save: Path | None) -> dict[str, Any]:
    from app.engine.reach import (
        SubproblemResult,
        TubeSettings,
        assemble_tube,
        plan_tube,
        solve_local,
    )

    settings = TubeSettings.from_job(case, job)
    load_before = _load()
    t0 = time.perf_counter()
    subs = plan_tube(case, settings)
    last = [0.0]

    def progress(f: float, stage: str) -> None:
        if f - last[0] >= 0.05:
            last[0] = f
            print(f"[{label}] {stage} {f:.0%} {time.perf_counter() - t0:.0f}s", file=sys.stderr, flush=True)

    results = solve_local(case, subs, progress, workers)
    t_solve = time.perf_counter() - t0
    tube = assemble_tube(case, settings, results)
    wall = time.perf_counter() - t0
    if save is not None:
        save.mkdir(parents=True, exist_ok=True)
        (save / f"{label}_settings.json").write_text(json.dumps(settings.to_dict()))
        (save / f"{label}_results.json").write_text(json.dumps([r.to_dict() for r in results]))
    assert all(isinstance(r, SubproblemResult) for r in results)
    m = tube.metrics()
    return {
        "label": label,
        "job": job,
        "wall_time_s": round(wall, 1),
        "solve_time_s": round(t_solve, 1),
        "load_average_before": load_before,
        "load_average_after": _load(),
        "workers": workers or os.cpu_count(),
        "simulations": m["simulations"],
        "simulations_breakdown": m["simulations_breakdown"],
        "evaluations": m["evaluations"],
        "population": m["population"],
        "generations": m["generations"],
        "budget": m["budget"],
        "budget_note": m["budget_note"],
        "altitudes": [
            {
                "altitude_m": a["altitude_m"],
                "ring_area_m2": round(a["ring_area_m2"]),
                "mc_inside_share": a["mc_inside_share"],
                "area_over_mc_hull": round(a["area_over_mc_hull"], 4),
                "n_candidates": a["n_candidates"],
            }
            for a in m["altitudes"]
        ],
    }


def reassemble(case: Any, directory: Path, label: str) -> dict[float, float]:
    """Ring areas per altitude of a saved run (re-assembled from its subproblem results, no MC)."""
    from app.engine.reach import SubproblemResult, TubeSettings, assemble_tube

    settings = TubeSettings.from_dict(json.loads((directory / f"{label}_settings.json").read_text()))
    results = [SubproblemResult.from_dict(d) for d in json.loads((directory / f"{label}_results.json").read_text())]
    tube = assemble_tube(case, settings.model_copy(update={"mc_n": 0}), results)
    return {m.altitude_m: m.ring_area_m2 for m in tube.altitude_metrics}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", default="paper,reduced", help="comma list of: paper, reduced")
    parser.add_argument("--budget", type=int, default=20_000, help="simulations of the reduced run")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--save", type=Path, default=None, help="directory for the subproblem results")
    parser.add_argument("--paper-from", type=Path, default=None, help="saved paper run to compare with")
    args = parser.parse_args()

    from app.engine import load_case

    case = load_case("ce5")
    out: dict[str, Any] = {"benchmark": "tube", "case": "ce5", "machine": _machine(), "runs": []}
    runs = [r.strip() for r in args.runs.split(",") if r.strip()]
    for name in runs:
        # The paper's method by name: a job with no method is the faces method now; the paper's run
        # is its population and generations (a moead job naming neither runs the default budget).
        job: dict[str, Any] = {"seed": args.seed, "method": "moead"}
        if name == "reduced":
            job["budget"] = args.budget
        elif name == "paper":
            job.update(population=200, generations=100)
        else:
            raise SystemExit(f"unknown run {name!r}")
        out["runs"].append(run(case, job, args.workers, name, args.save))
    paper_areas: dict[float, float] | None = None
    paper_run = next((r for r in out["runs"] if r["label"] == "paper"), None)
    if paper_run is not None:
        paper_areas = {a["altitude_m"]: a["ring_area_m2"] for a in paper_run["altitudes"]}
    elif args.paper_from is not None:
        paper_areas = reassemble(case, args.paper_from, "paper")
    reduced = next((r for r in out["runs"] if r["label"] == "reduced"), None)
    if paper_areas is not None and reduced is not None:
        out["reduced_over_paper_area"] = {
            str(a["altitude_m"]): round(a["ring_area_m2"] / paper_areas[a["altitude_m"]], 5)
            for a in reduced["altitudes"]
        }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
