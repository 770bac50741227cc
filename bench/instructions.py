"""Instructions per descent, counted by callgrind: repeatable on a shared machine, where wall time is not.

    python bench/instructions.py [--n 20] [--reference] [--levels 5]

Runs itself under `valgrind --tool=callgrind --collect-atstart=no` and counts only the batch call:
a ten-line C shim (built on the fly with gcc and valgrind's callgrind.h, loaded with ctypes)
switches collection on just before `integrate_batch` (one thread) and off just after, so imports,
numba's cache loading and the case preparation are not counted. numba compiles for Haswell
(NUMBA_CPU_NAME and NUMBA_CPU_FEATURES: AVX2 and FMA, which valgrind emulates; it has no AVX-512),
first natively to fill the cache, so that the run under valgrind loads that code instead of
compiling it there (40 minutes on a shared machine). `--reference` counts today's engine (bench/reference_engine.py)
on the same input arrays instead. Prints JSON: instructions per descent, right-hand-side
evaluations and steps per descent.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

# Haswell's features, spelled out: numba keys its cache on them, and would otherwise read them from
# the host, which valgrind's emulated CPU reports differently.
_HASWELL = (
    "+64bit,+avx,+avx2,+bmi,+bmi2,+cmov,+cx16,+f16c,+fma,+fxsr,+lzcnt,+mmx,+movbe,+pclmul,+popcnt,"
    "+sahf,+sse,+sse2,+sse3,+sse4.1,+sse4.2,+ssse3,+xsave"
)

_SHIM = r"""
#include <valgrind/callgrind.h>
void region_start(void) { CALLGRIND_ZERO_STATS; CALLGRIND_TOGGLE_COLLECT; }
void region_stop(void) { CALLGRIND_TOGGLE_COLLECT; CALLGRIND_DUMP_STATS_AT("region"); }
"""


def _shim(tmp: Path) -> ctypes.CDLL:
    src = tmp / "region.c"
    lib = tmp / "region.so"
    src.write_text(_SHIM)
    subprocess.run(["gcc", "-O1", "-shared", "-fPIC", "-o", str(lib), str(src)], check=True)
    return ctypes.CDLL(str(lib))


def _inputs(n: int, n_levels: int) -> tuple[Any, np.ndarray]:
    from app.engine import load_case
    from app.engine.uncertainty import core_inputs

    case = load_case("ce5")
    rng = np.random.default_rng(1)
    hw = np.array(case.half_widths)
    U = np.clip(rng.normal(0.0, hw / 3.0, size=(n, hw.size)), -hw, hw)
    levels = np.array([9000.0, 7000.0, 5000.0, 3000.0, 1000.0])[-n_levels:]
    return core_inputs(case, U), levels


def _child(args: argparse.Namespace) -> None:
    """Inside valgrind: prepare, warm up, then count the batch call."""
    import numba

    numba.set_num_threads(1)
    inputs, levels = _inputs(args.n, args.levels)
    with tempfile.TemporaryDirectory() as tmp:
        region = _shim(Path(tmp))
        if args.reference:
            integrate = _reference_batch()
            inp: Any = inputs
            call = [inp.y0, inp.params[:, :17], inp.stages, inp.wind_altitude_m, inp.wind_east_mps,
                    inp.wind_north_mps, levels]  # fmt: skip
            warm = [a[:1] if i < 3 else a for i, a in enumerate(call)]
        else:
            from app.engine.integrate import integrate_serial as integrate
            from app.engine.simulation import _batch, _start_rows

            batch = _batch(inputs, levels, _start_rows(None, inputs, None))
            call = [batch]
            warm = [batch._replace(**{f: getattr(batch, f)[:1] for f in batch._fields[:6]})]
        integrate(*warm)  # compile or load the cache outside the counted region
        region.region_start()
        out = integrate(*call)
        region.region_stop()
    summary = {"steps": float(np.mean(out[2])), "rhs": float(np.mean(out[3])), "status": np.bincount(out[1]).tolist()}
    print(json.dumps(summary))


def _reference_batch():  # type: ignore[no-untyped-def]
    from reference_engine import reference_tree

    sys.path.insert(0, str(reference_tree()))
    for name in [m for m in sys.modules if m == "app" or m.startswith("app.")]:
        del sys.modules[name]
    from app.engine.integrate import integrate_batch

    return integrate_batch


def count(n: int = 20, reference: bool = False, levels: int = 5) -> dict[str, float]:
    """Instructions per descent (callgrind Ir) of the current engine, or of the reference."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "callgrind.out"
        cmd = ["valgrind", "--tool=callgrind", "--collect-atstart=no", f"--callgrind-out-file={out}",
               sys.executable, str(Path(__file__).resolve()), "--child",
               "--n", str(n), "--levels", str(levels)]  # fmt: skip
        if reference:
            cmd.append("--reference")
        env = {**os.environ, "PYTHONPATH": os.getcwd(), "PYTHONHASHSEED": "0", "NUMBA_CPU_NAME": "haswell",
               "NUMBA_CPU_FEATURES": _HASWELL}  # fmt: skip
        native = [*cmd[cmd.index(sys.executable) :], "--n", "1"]
        subprocess.run(native, capture_output=True, env=env, check=True)
        run = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
        info = json.loads(run.stdout.strip().splitlines()[-1])
        totals = 0
        for f in Path(tmp).glob("callgrind.out*"):
            text = f.read_text(errors="replace")
            if "region" in text:
                m = re.search(r"^summary:\s+(\d+)", text, re.M) or re.search(r"^totals:\s+(\d+)", text, re.M)
                if m:
                    totals = max(totals, int(m.group(1)))
    return {"instructions_per_descent": totals / n, "rhs_per_descent": info["rhs"],
            "steps_per_descent": info["steps"], "descents": n, "status_counts": info["status"]}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=20, help="descents counted")
    ap.add_argument("--levels", type=int, default=5, help="recorded altitudes (1 = the landing only)")
    ap.add_argument("--reference", action="store_true", help="count today's engine (bench/reference_engine.py)")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        _child(args)
    else:
        print(json.dumps(count(args.n, args.reference, args.levels), indent=2))


if __name__ == "__main__":
    main()
