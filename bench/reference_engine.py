"""Today's engine, frozen, as the reference the new one is measured against (issue 12).

The reference is `main`'s `app/` at `REFERENCE_COMMIT` (the commit the engine work started from:
Dormand-Prince alone, general 9x9 elimination, the closed-form USSA76), extracted from this
repository with `git archive` into a temporary directory, never copied into the tree. It runs in a
subprocess on exactly the arrays the current engine builds (initial states, parameter and stage
tables, wind profile), so both engines fly the same descents whatever the case code does; only the
integrator settings in the parameter table are changed for a tighter run. Used by bench/simulate.py
and by the slow test tests/engine/test_engine_reference.py.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

REFERENCE_COMMIT = "a5d690113272699d12afe013ef4b1154bacd1736"
REPO = Path(__file__).resolve().parent.parent

# The parameter-table layout both engines share (app.engine.dynamics at REFERENCE_COMMIT).
_P_RTOL = 14
_P_ATOL_M = 15
_P_MAX_STEP_S = 16
_NP = 17

_RUNNER = r"""
import math, sys, time
import numpy as np
import numba
from app.engine import dynamics
from app.engine.integrate import integrate_batch

assert (dynamics.P_RTOL, dynamics.P_ATOL_M, dynamics.P_MAX_STEP_S, dynamics.NP) == (14, 15, 16, 17)
d = np.load(sys.argv[1])
numba.set_num_threads(int(sys.argv[3]))
args = [d[k] for k in ("Y0", "P", "stages", "wind_alt", "wind_e", "wind_n", "levels")]
integrate_batch(args[0][:1], args[1][:1], args[2][:1], *args[3:])  # compile, or load numba's cache
best = math.inf
for _ in range(int(sys.argv[4])):
    t0 = time.perf_counter()
    out = integrate_batch(*args)
    best = min(best, time.perf_counter() - t0)
np.savez(sys.argv[2], crossings=out[0], status=out[1], steps=out[2], calls=out[3], best_s=best)
"""


def reference_tree(commit: str = REFERENCE_COMMIT) -> Path:
    """Directory holding `app/` at `commit` (extracted once per machine, reused)."""
    root = Path(tempfile.gettempdir()) / f"tubes-reference-engine-{commit[:12]}"
    if (root / "app" / "engine" / "integrate.py").is_file():
        return root
    partial = Path(tempfile.mkdtemp(prefix=f"{root.name}-", dir=root.parent))
    archive = subprocess.run(
        ["git", "-C", str(REPO), "archive", "--format=tar", commit, "app"], capture_output=True, check=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(partial)], input=archive, check=True)
    with contextlib.suppress(OSError):  # another process got there first
        partial.rename(root)
    return root


def run_reference(
    y0: npt.NDArray[np.float64],
    params: npt.NDArray[np.float64],
    stages: npt.NDArray[np.float64],
    wind_altitude_m: npt.NDArray[np.float64],
    wind_east_mps: npt.NDArray[np.float64],
    wind_north_mps: npt.NDArray[np.float64],
    levels_m: npt.ArrayLike,
    *,
    rtol: float | None = None,
    atol_m: float | None = None,
    max_step_s: float | None = None,
    threads: int = 1,
    repeats: int = 1,
) -> dict[str, Any]:
    """Fly descents through the reference engine; returns crossings (N, L, 6), status, steps,
    calls and best_s (the fastest of `repeats` timed batches, s). Tolerances override the table's."""
    P = np.array(params[:, :_NP], dtype=np.float64)
    if rtol is not None:
        P[:, _P_RTOL] = rtol
    if atol_m is not None:
        P[:, _P_ATOL_M] = atol_m
    if max_step_s is not None:
        P[:, _P_MAX_STEP_S] = max_step_s
    tree = reference_tree()
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "in.npz"
        dst = Path(tmp) / "out.npz"
        np.savez(
            src, Y0=np.ascontiguousarray(y0), P=P, stages=np.ascontiguousarray(stages),
            wind_alt=wind_altitude_m, wind_e=wind_east_mps, wind_n=wind_north_mps,
            levels=np.asarray(levels_m, dtype=np.float64),
        )  # fmt: skip
        env = {**os.environ, "PYTHONPATH": str(tree)}
        subprocess.run(
            [sys.executable, "-c", _RUNNER, str(src), str(dst), str(threads), str(max(1, repeats))],
            check=True, env=env, cwd=tmp,
        )  # fmt: skip
        with np.load(dst) as out:
            return {k: out[k] for k in out.files} | {"best_s": float(out["best_s"])}
