"""Benchmark: CE-5 full descents per second (1 thread, all threads, and per rows per call), the fixed
cost per call, accuracy against today's engine run 1000x tighter, start-up, and the same descent
through scipy's solve_ivp with a plain numpy right-hand side. Prints JSON.

    python bench/simulate.py [--n 400] [--reps 3] [--no-reference] [--no-baseline]

Today's engine (bench/reference_engine.py: main's engine at a pinned commit, run in a subprocess
on the same input arrays) is timed back to back with the current one, so the ratio stands on a
shared machine even where the absolute figures do not; on a quiet machine both are the figures.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from machine import cpu_model

sys.path.insert(0, str(Path(__file__).resolve().parent))

BASELINE = r"""
import json, math, os, sys, time
import numpy as np
from scipy.integrate import solve_ivp
from app.engine import load_case
from app.engine.dynamics import Air, Phase, capsule_com, rhs
from app.engine.uncertainty import core_inputs
from app.engine.wind import NW, fill_wind_table

case = load_case("ce5")
inp = core_inputs(case)
y = inp.y0[0].copy(); P = inp.params[0]; stages = inp.stages[0]; rho = inp.density
W = np.empty((NW, inp.wind_altitude_m.size))
fill_wind_table(inp.wind_altitude_m, inp.wind_east_mps, inp.wind_north_mps, 0.0, 1.0, W)
air = Air(rho.density_kg_m3, rho.base_altitude_m, 1.0 / rho.step_m, W)
lc = case.capsule.cg_from_hinge_m
calls = 0

def f(t, yy, k, t_stage):
    global calls
    calls += 1
    dy = np.empty(20)
    rhs(t, yy, Phase(P, stages[k], t_stage, stages[k][13], air), dy)
    return dy

def ground(t, yy, k, t_stage):
    return capsule_com(yy, lc)[2] - case.ground_altitude_m
ground.terminal = True
ground.direction = -1

t0 = time.perf_counter()
t = 0.0
for k, st in enumerate(case.stages):
    t_end = case.stages[k + 1].trigger.value if k + 1 < len(case.stages) else case.integrator.max_time_s
    sol = solve_ivp(f, (t, t_end), y, method="RK45", rtol=case.integrator.rtol, atol=case.integrator.atol_m,
                    max_step=case.integrator.max_step_s, events=ground, args=(k, t))
    y = sol.y[:, -1]; t = sol.t[-1]
    if sol.t_events[0].size:
        y = sol.y_events[0][0]; t = sol.t_events[0][0]
        break
wall = time.perf_counter() - t0
e, n, _, _, _, _ = capsule_com(y, lc)
print(json.dumps({"wall_s": wall, "rhs_calls": calls, "east_m": e, "north_m": n, "time_s": t}))
"""

STARTUP = r"""
import time; t0 = time.perf_counter()
from app.engine import load_case, simulate_batch
c = load_case("ce5"); r = simulate_batch(c, None, [9000.0, 1000.0])
print(time.perf_counter() - t0)
"""

ALTITUDES = [9000.0, 7000.0, 5000.0, 3000.0, 1000.0]


def _dispersed(case: Any, n: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    hw = np.array(case.half_widths)
    return np.clip(rng.normal(0.0, hw / 3.0, size=(n, hw.size)), -hw, hw)


def _best(fn: Any, reps: int) -> float:
    best = math.inf
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _rows_per_call(case: Any, U: np.ndarray, rows: int, reps: int) -> float:
    """Descents per second when U is simulated in calls of `rows` rows."""
    from app.engine import simulate_batch

    n = (U.shape[0] // rows) * rows

    def run() -> None:
        for i in range(0, n, rows):
            simulate_batch(case, U[i : i + rows], ALTITUDES)

    return n / _best(run, reps)


def _fixed_cost_us(case: Any, U: np.ndarray, rows: int, reps: int = 200) -> dict[str, float]:
    """What a simulate_batch call of `rows` rows costs besides flying them, us: its preparation
    (checks, parameter tables, initial states), the compiled call itself on rows given no flight
    time (dispatch and, with threads, the pool's wake-up), and the result. Timed part by part,
    since a whole call minus its flight is a small difference of two noisy large numbers."""
    from app.engine.dynamics import P_MAX_TIME_S
    from app.engine.simulation import _integrate, batch_result, prepare_batch

    Ur = U[:rows]
    prep = _best(lambda: prepare_batch(case, Ur, ALTITUDES), reps)
    inputs, levels, start = prepare_batch(case, Ur, ALTITUDES)
    idle = replace(inputs, params=inputs.params.copy())
    idle.params[:, P_MAX_TIME_S] = 0.0  # every row stops before its first step
    out = _integrate(idle, levels, start)
    call = _best(lambda: _integrate(idle, levels, start), reps)
    result = _best(lambda: batch_result(levels, out), reps)
    return {"per_call_us": (prep + call + result) * 1e6, "preparation_us": prep * 1e6, "call_us": call * 1e6}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=400, help="descents per timing batch and in the accuracy check")
    ap.add_argument("--reps", type=int, default=3, help="timed repetitions (the fastest is kept)")
    ap.add_argument("--no-reference", action="store_true", help="skip today's engine (speed and accuracy)")
    ap.add_argument("--no-baseline", action="store_true", help="skip the solve_ivp and start-up runs")
    args = ap.parse_args()

    import numba

    from app.engine import load_case, simulate_batch
    from app.engine.uncertainty import core_inputs

    case = load_case("ce5")
    simulate_batch(case, None, ALTITUDES)  # compile or load the cache
    U = _dispersed(case, args.n)
    inputs = core_inputs(case, U)
    all_threads = numba.config.NUMBA_NUM_THREADS

    out: dict[str, Any] = {
        "machine": {"cpus": os.cpu_count(), "processor": cpu_model(), "python": platform.python_version(),
                    "numba": numba.__version__, "load_average_start": os.getloadavg()[0]},
        "descents": args.n,
    }  # fmt: skip
    for threads in sorted({1, all_threads}):
        numba.set_num_threads(threads)
        best = _best(lambda: simulate_batch(case, U, ALTITUDES), args.reps)
        r = simulate_batch(case, U, ALTITUDES)
        out[f"descents_per_s_{threads}_threads"] = args.n / best
        out["steps_per_descent"] = float(r.steps.mean())
        out["rhs_per_descent"] = float(r.rhs_evaluations.mean())
        if threads == 1:
            out["us_per_step_1_thread"] = best / r.steps.sum() * 1e6
            out["ms_per_descent_1_thread"] = best / args.n * 1e3
        out["failed"] = r.n_failed
        out[f"rows_per_call_{threads}_threads"] = {
            str(rows): _rows_per_call(case, U, rows, args.reps) for rows in (1, 8, 40, args.n)
        }
        out[f"fixed_cost_{threads}_threads"] = {str(rows): _fixed_cost_us(case, U, rows) for rows in (1, 8, 40)}
    numba.set_num_threads(all_threads)

    if not args.no_reference:
        from reference_engine import REFERENCE_COMMIT, run_reference

        arrays = (inputs.y0, inputs.params, inputs.stages, inputs.wind_altitude_m, inputs.wind_east_mps,
                  inputs.wind_north_mps, ALTITUDES)  # fmt: skip
        today: dict[str, Any] = {"commit": REFERENCE_COMMIT}
        for threads in sorted({1, all_threads}):
            # Back to back with the current engine: each in turn, the fastest of each kept.
            ref_best = math.inf
            new_best = math.inf
            numba.set_num_threads(threads)
            for _ in range(args.reps):
                ref_best = min(ref_best, run_reference(*arrays, threads=threads)["best_s"])
                new_best = min(new_best, _best(lambda: simulate_batch(case, U, ALTITUDES), 1))
            today[f"descents_per_s_{threads}_threads"] = args.n / ref_best
            today[f"speedup_{threads}_threads"] = ref_best / new_best
        numba.set_num_threads(all_threads)
        out["today_engine"] = today

        # Accuracy: the default engine against today's engine 1000x tighter with a 0.05 s step cap.
        tight = run_reference(*arrays, rtol=1e-9, atol_m=1e-5, max_step_s=0.05, threads=all_threads)
        c = tight["crossings"]
        r = simulate_batch(case, U, ALTITUDES)
        err = np.hypot(r.east_m - c[:, :, 0], r.north_m - c[:, :, 1])
        ok = (tight["status"] == 0) & ~r.failed
        out["landing_error_vs_converged_m"] = {
            "max": float(err[ok, -1].max()), "median": float(np.median(err[ok, -1])),
            "max_any_altitude": float(err[ok].max()), "descents": int(ok.sum()),
            "reference": f"today's engine ({REFERENCE_COMMIT[:12]}), rtol 1e-9, atol 1e-5 m, max step 0.05 s",
        }  # fmt: skip
        today_default = run_reference(*arrays, threads=all_threads)["crossings"]
        err_today = np.hypot(today_default[:, :, 0] - c[:, :, 0], today_default[:, :, 1] - c[:, :, 1])
        out["today_engine"]["landing_error_vs_converged_m"] = {
            "max": float(err_today[ok, -1].max()),
            "median": float(np.median(err_today[ok, -1])),
        }

    if not args.no_baseline:
        env = {**os.environ, "PYTHONPATH": os.getcwd()}
        starts = [float(subprocess.run([sys.executable, "-c", STARTUP], capture_output=True, text=True, env=env,
                                       check=True).stdout) for _ in range(2)]  # fmt: skip
        out["second_process_first_result_s"] = min(starts)
        base = json.loads(subprocess.run([sys.executable, "-c", BASELINE], capture_output=True, text=True, check=True,
                                         env={**env, "NUMBA_DISABLE_JIT": "1"}).stdout)  # fmt: skip
        nominal = simulate_batch(case, None, [1000.0])
        ms = float(out["ms_per_descent_1_thread"])
        out["solve_ivp_numpy"] = {
            "wall_s_per_descent": base["wall_s"],
            "rhs_calls": base["rhs_calls"],
            "landing_difference_m": math.hypot(
                base["east_m"] - nominal.east_m[0, 0], base["north_m"] - nominal.north_m[0, 0]
            ),
            "speedup_numba_1_thread": base["wall_s"] / (ms / 1e3),
        }
    out["machine"]["load_average_end"] = os.getloadavg()[0]
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
