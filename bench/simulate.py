"""Benchmark: CE-5 full descents per second (1 core, all cores), cost per step, accuracy, start-up,
and the same descent through scipy's solve_ivp with a plain numpy right-hand side. Prints JSON.

Usage: python bench/simulate.py [--n 400]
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

import numpy as np
from machine import cpu_model

BASELINE = r"""
import json, math, os, sys, time
import numpy as np
from scipy.integrate import solve_ivp
from app.engine import load_case
from app.engine.dynamics import rhs, capsule_com
from app.engine.uncertainty import core_inputs

case = load_case("ce5")
inp = core_inputs(case)
y = inp.y0[0].copy(); P = inp.params[0]; stages = inp.stages[0]
Cc = np.empty((3, 3)); Cp = np.empty((3, 3)); M = np.empty((9, 9)); b = np.empty(9)
lc = case.capsule.cg_from_hinge_m
calls = 0

def f(t, yy, k, t_stage):
    global calls
    calls += 1
    dy = np.empty(20)
    rhs(t, yy, P, stages[k], t_stage, stages[k][13], inp.wind_altitude_m, inp.wind_east_mps, inp.wind_north_mps,
        Cc, Cp, M, b, dy)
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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=400, help="descents per timing batch")
    args = ap.parse_args()

    import numba

    from app.engine import Case, load_case, simulate_batch

    case = load_case("ce5")
    alts = [9000.0, 7000.0, 5000.0, 3000.0, 1000.0]
    simulate_batch(case, None, alts)  # compile or load the cache
    rng = np.random.default_rng(1)
    hw = np.array(case.half_widths)
    U = np.clip(rng.normal(0.0, hw / 3.0, size=(args.n, hw.size)), -hw, hw)

    out: dict[str, object] = {
        "machine": {"cpus": os.cpu_count(), "processor": cpu_model(), "python": platform.python_version(),
                    "numba": numba.__version__},
        "descents": args.n,
    }  # fmt: skip
    for threads in sorted({1, numba.config.NUMBA_NUM_THREADS}):
        numba.set_num_threads(threads)
        best = math.inf
        for _ in range(3):
            t0 = time.perf_counter()
            r = simulate_batch(case, U, alts)
            best = min(best, time.perf_counter() - t0)
        out[f"descents_per_s_{threads}_threads"] = args.n / best
        out["steps_per_descent"] = float(r.steps.mean())
        out["rhs_per_descent"] = float(r.rhs_evaluations.mean())
        if threads == 1:
            out["us_per_step_1_thread"] = best / r.steps.sum() * 1e6
            out["ms_per_descent_1_thread"] = best / args.n * 1e3
        out["failed"] = r.n_failed
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)

    # Accuracy: default tolerances against a run 1000 times tighter with a 0.05 s step cap.
    d = case.to_dict()
    d["integrator"].update(rtol=1e-9, atol_m=1e-5, max_step_s=0.05)
    ref = simulate_batch(Case.from_dict(d), U[:50], [1000.0])
    dflt = simulate_batch(case, U[:50], [1000.0])
    err = np.hypot(ref.east_m[:, 0] - dflt.east_m[:, 0], ref.north_m[:, 0] - dflt.north_m[:, 0])
    out["landing_error_vs_converged_m"] = {"max": float(err.max()), "median": float(np.median(err))}

    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    starts = [float(subprocess.run([sys.executable, "-c", STARTUP], capture_output=True, text=True, env=env,
                                   check=True).stdout) for _ in range(2)]  # fmt: skip
    out["second_process_first_result_s"] = min(starts)

    base = json.loads(subprocess.run([sys.executable, "-c", BASELINE], capture_output=True, text=True, check=True,
                                     env={**env, "NUMBA_DISABLE_JIT": "1"}).stdout)  # fmt: skip
    nominal = simulate_batch(case, None, [1000.0])
    ms = float(out["ms_per_descent_1_thread"])  # type: ignore[arg-type]
    out["solve_ivp_numpy"] = {
        "wall_s_per_descent": base["wall_s"],
        "rhs_calls": base["rhs_calls"],
        "landing_difference_m": math.hypot(
            base["east_m"] - nominal.east_m[0, 0], base["north_m"] - nominal.north_m[0, 0]
        ),
        "speedup_numba_1_thread": base["wall_s"] / (ms / 1e3),
    }
    print(json.dumps(out, indent=2))



if __name__ == "__main__":
    main()
