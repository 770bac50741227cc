"""Where a CE-5 descent's time goes: right-hand side (and within it the 9x9 solve and the air data),
the W-method's linear algebra, crossings, step control. Prints JSON, for the current engine and for
today's (bench/reference_engine.py), measured in turn in the same run.

    python bench/profile_engine.py [--n 40] [--no-reference]

Instrumented timing, not sampling: each part's unit cost is the fastest of 25 repetitions (10-20 ms each) of a
compiled loop calling exactly the engine's function at a state of the nominal descent (t = 300 s,
open main canopy; for the air data, at the altitudes it meets); the engine's own counters say how
often each part runs per descent. The total per descent is the fastest of 7 batches of N dispersed descents on
one thread; "step control and bookkeeping" is what the parts leave of it (stage combinations, error
norms, the step controller, events). On a loaded machine the unit costs (fastest of many) and the
total (fastest of three) are inflated differently, and the remainder can even come out negative:
read it on a quiet machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numba as nb
import numpy as np

HERE = Path(__file__).resolve().parent
ALTITUDES = [9000.0, 7000.0, 5000.0, 3000.0, 1000.0]


def _best_ns(fn: Any, n: int, reps: int = 25) -> float:
    fn(10)
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        fn(n)
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e9


def _crossing_ns(integrate_module: Any) -> float:
    """Unit cost of locating one altitude crossing inside a step (the engine's bisection on the
    cubic Hermite altitude, then east and north at that fraction)."""
    frac = integrate_module._crossing_fraction
    herm = integrate_module._hermite

    @nb.njit
    def loop(k: int) -> float:
        acc = 0.0
        for i in range(k):
            lv = 3000.0 + 1e-6 * (i & 1023)
            s = frac(3002.0, -11.7, 2990.0, -11.7, 1.0, lv)
            acc += herm(100.0, 4.0, 104.0, 4.1, 1.0, s) + herm(-50.0, -3.0, -53.0, -3.1, 1.0, s)
        return acc

    return _best_ns(loop, 40_000)


def _dispersed(case: Any, n: int) -> np.ndarray:
    rng = np.random.default_rng(1)
    hw = np.array(case.half_widths)
    return np.clip(rng.normal(0.0, hw / 3.0, size=(n, hw.size)), -hw, hw)


def _state_at(case: Any, time_s: float) -> np.ndarray:
    from app.engine import simulate

    tr = simulate(case)
    return tr.state[int(np.searchsorted(tr.time_s, time_s))].copy()


def profile_current(n: int) -> dict[str, Any]:
    """The current engine's profile per descent (ns)."""
    from app.engine import load_case
    from app.engine import rosenbrock as ros
    from app.engine.atmosphere import table_density_kg_m3
    from app.engine.dynamics import Air, Phase, rhs, solve_hinge_system
    from app.engine.integrate import (
        C_CROSSINGS,
        C_EXPLICIT_STEPS,
        C_FACTORISATIONS,
        C_JACOBIANS,
        C_REJECTED,
        C_TRIALS,
        C_W_STEPS,
        integrate_serial,
    )
    from app.engine.simulation import _batch, _start_rows
    from app.engine.uncertainty import core_inputs
    from app.engine.wind import NW, fill_wind_table, table_wind

    case = load_case("ce5")
    inputs = core_inputs(case, _dispersed(case, n))
    rho = inputs.density
    args = (rho.density_kg_m3, rho.base_altitude_m, 1.0 / rho.step_m)
    W = np.empty((NW, inputs.wind_altitude_m.size))
    fill_wind_table(inputs.wind_altitude_m, inputs.wind_east_mps, inputs.wind_north_mps, 0.0, 1.0, W)
    P = inputs.params[0]
    st = inputs.stages[0, 1]
    phase = Phase(P, st, 20.0, 0.0, Air(*args, W))
    y = _state_at(case, 300.0)

    @nb.njit
    def loop_rhs(k: int, y: Any, phase: Any, out: Any) -> float:
        acc = 0.0
        for _ in range(k):
            y[2] += 1e-9
            rhs(300.0, y, phase, out)
            acc += out[5]
        return acc

    @nb.njit
    def loop_air(k: int, z: float, rt: Any, rb: float, ri: float, W: Any) -> float:
        acc = 0.0
        for i in range(k):
            zz = z + 1e-3 * (i & 1023)
            acc += table_density_kg_m3(zz, rt, rb, ri) + table_wind(zz, W)[0]
        return acc

    @nb.njit
    def loop_hinge(k: int) -> float:
        acc = 0.0
        for i in range(k):
            e = 1e-9 * i
            _, a, b, c = solve_hinge_system(
                370.0 + e, 55.0, (0.1, 0.2, -0.97), 40.0, (0.6, 0.7, 0.3), 40.0, (0.5, -0.6, 0.1), (1.0, 2.0, -3.0)
            )
            acc += a + b + c
        return acc

    out20 = np.empty(20)
    unit = {
        "rhs": _best_ns(lambda k: loop_rhs(k, y.copy(), phase, out20), 40_000),
        "air_data_pair": _best_ns(lambda k: loop_air(k, 3000.0, *args, W), 200_000),
        "hinge_solve": _best_ns(loop_hinge, 200_000),
    }
    ws = ros.workspace(np.empty(20), np.empty(20), np.empty(20))
    rhs(300.0, y, phase, ws.f0)
    ros.dynamic_jacobian(300.0, y, phase, ws)

    @nb.njit
    def loop_fact(k: int, y: Any, ws: Any) -> float:
        for i in range(k):
            ros.factorise(1.0 + 1e-9 * i, y, ws)
        return ws.GT[0, 0]

    @nb.njit
    def loop_solve(k: int, ws: Any, u: Any) -> float:
        for _ in range(k):
            u[3] += 1e-9
            ros.solve(1.0, ws, u)
        return u[0]

    unit["w_factorise"] = _best_ns(lambda k: loop_fact(k, y, ws), 4_000)
    unit["w_solve"] = _best_ns(lambda k: loop_solve(k, ws, np.ones(20)), 40_000)

    def total_ns(levels: list[float]) -> tuple[float, Any]:
        batch = _batch(inputs, np.array(levels), _start_rows(case, inputs, None))
        integrate_serial(batch)
        best = float("inf")
        for _ in range(7):
            t0 = time.perf_counter()
            res = integrate_serial(batch)
            best = min(best, time.perf_counter() - t0)
        return best / n * 1e9, res

    import app.engine.integrate as integrate_module

    unit["crossing"] = _crossing_ns(integrate_module)
    total, res = total_ns(ALTITUDES)
    counters = res[4].mean(axis=0)
    calls = float(res[3].mean())
    parts = {
        "rhs": calls * unit["rhs"],
        "of_which_hinge_9x9_solve": calls * unit["hinge_solve"],
        "of_which_air_data": calls * 2 * unit["air_data_pair"],
        "of_which_jacobians": counters[C_JACOBIANS] * 18 * unit["rhs"],
        "w_linear_algebra": (
            counters[C_FACTORISATIONS] * unit["w_factorise"] + 4 * counters[C_W_STEPS] * unit["w_solve"]
        ),
        "crossings": counters[C_CROSSINGS] * unit["crossing"],
    }
    parts["step_control_and_bookkeeping"] = total - parts["rhs"] - parts["w_linear_algebra"] - parts["crossings"]
    return {
        "total_ns_per_descent": total,
        "parts_ns_per_descent": parts,
        "unit_ns": unit,
        "per_descent": {
            "rhs_calls": calls, "explicit_steps": counters[C_EXPLICIT_STEPS], "w_steps": counters[C_W_STEPS],
            "rejected": counters[C_REJECTED], "jacobians": counters[C_JACOBIANS],
            "factorisations": counters[C_FACTORISATIONS], "trials": counters[C_TRIALS],
            "crossings": counters[C_CROSSINGS],
        },
    }  # fmt: skip


def profile_reference(n: int) -> dict[str, Any]:
    """Today's engine's profile per descent (ns); runs with today's `app` first on sys.path."""
    from app.engine import load_case
    from app.engine.atmosphere import density_kg_m3
    from app.engine.dynamics import rhs, solve_in_place
    from app.engine.integrate import integrate_batch
    from app.engine.uncertainty import core_inputs
    from app.engine.wind import wind_at

    case = load_case("ce5")
    inputs = core_inputs(case, _dispersed(case, n))
    wa, we, wn = inputs.wind_altitude_m, inputs.wind_east_mps, inputs.wind_north_mps
    P = inputs.params[0]
    st = inputs.stages[0, 1]
    y = _state_at(case, 300.0)

    @nb.njit
    def loop_rhs(k: int, y: Any, P: Any, st: Any, wa: Any, we: Any, wn: Any, out: Any) -> float:
        Cc = np.empty((3, 3))
        Cp = np.empty((3, 3))
        M = np.empty((9, 9))
        b = np.empty(9)
        acc = 0.0
        for _ in range(k):
            y[2] += 1e-9
            rhs(300.0, y, P, st, 20.0, 0.0, wa, we, wn, Cc, Cp, M, b, out)
            acc += out[5]
        return acc

    @nb.njit
    def loop_air(k: int, z: float, wa: Any, we: Any, wn: Any) -> float:
        acc = 0.0
        for i in range(k):
            zz = z + 1e-3 * (i & 1023)
            acc += density_kg_m3(zz, 1.0) + wind_at(zz, wa, we, wn, 0.1, 1.0)[0]
        return acc

    @nb.njit
    def loop_solve(k: int, M0: Any, b0: Any) -> float:
        M = np.empty((9, 9))
        b = np.empty(9)
        acc = 0.0
        for i in range(k):
            M[:, :] = M0
            b[:] = b0
            b[0] += 1e-9 * i
            solve_in_place(M, b)
            acc += b[0]
        return acc

    @nb.njit
    def loop_copy(k: int, M0: Any, b0: Any) -> float:
        M = np.empty((9, 9))
        b = np.empty(9)
        acc = 0.0
        for i in range(k):
            M[:, :] = M0
            b[:] = b0
            b[0] += 1e-9 * i
            acc += M[3, 3] + b[0]
        return acc

    rng = np.random.default_rng(0)
    R = rng.normal(size=(9, 9))
    M0 = R @ R.T + 9 * np.eye(9)  # symmetric positive, like the mass matrix
    b0 = rng.normal(size=9)
    out20 = np.empty(20)
    unit = {
        "rhs": _best_ns(lambda k: loop_rhs(k, y.copy(), P, st, wa, we, wn, out20), 40_000),
        "air_data_pair": _best_ns(lambda k: loop_air(k, 3000.0, wa, we, wn), 200_000),
        "hinge_solve": (
            _best_ns(lambda k: loop_solve(k, M0, b0), 40_000) - _best_ns(lambda k: loop_copy(k, M0, b0), 40_000)
        ),
    }
    levels = np.array(ALTITUDES)

    def total_ns(lv: np.ndarray) -> tuple[float, Any]:
        call = (inputs.y0, inputs.params, inputs.stages, wa, we, wn, lv)
        nb.set_num_threads(1)
        integrate_batch(*call)
        best = float("inf")
        for _ in range(7):
            t0 = time.perf_counter()
            res = integrate_batch(*call)
            best = min(best, time.perf_counter() - t0)
        return best / n * 1e9, res

    import app.engine.integrate as integrate_module

    unit["crossing"] = _crossing_ns(integrate_module)
    total, res = total_ns(levels)
    calls = float(res[3].mean())
    parts = {
        "rhs": calls * unit["rhs"],
        "of_which_hinge_9x9_solve": calls * unit["hinge_solve"],
        "of_which_air_data": calls * 2 * unit["air_data_pair"],
        "w_linear_algebra": 0.0,
        "crossings": float(np.isfinite(res[0][:, :, 2]).sum(axis=1).mean()) * unit["crossing"],
    }
    parts["step_control_and_bookkeeping"] = total - parts["rhs"] - parts["crossings"]
    return {
        "total_ns_per_descent": total,
        "parts_ns_per_descent": parts,
        "unit_ns": unit,
        "per_descent": {"rhs_calls": calls, "explicit_steps": float(res[2].mean())},
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=40, help="dispersed descents timed for the total")
    ap.add_argument("--no-reference", action="store_true", help="profile only the current engine")
    ap.add_argument("--child-reference", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    nb.set_num_threads(1)
    if args.child_reference:
        print(json.dumps(profile_reference(args.n)))
        return
    out: dict[str, Any] = {"descents": args.n, "load_average_start": os.getloadavg()[0]}
    out["current"] = profile_current(args.n)
    if not args.no_reference:
        sys.path.insert(0, str(HERE))
        from reference_engine import REFERENCE_COMMIT, reference_tree

        env = {**os.environ, "PYTHONPATH": str(reference_tree())}
        run = subprocess.run(
            [sys.executable, str(Path(__file__).resolve()), "--child-reference", "--n", str(args.n)],
            capture_output=True, text=True, env=env, check=True,
        )  # fmt: skip
        out["today"] = json.loads(run.stdout.strip().splitlines()[-1]) | {"commit": REFERENCE_COMMIT}
    out["load_average_end"] = os.getloadavg()[0]
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
