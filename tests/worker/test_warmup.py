"""The worker's warm-up leaves nothing for a job to import or load (worker.warmup).

Each check runs in a fresh interpreter: in the test process the modules are long imported and the
kernels long loaded, so only a new process can show what a pool process would still pay for.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.timeout(300)
REPO = Path(__file__).resolve().parents[2]

# One small job of every kind after the warm-up; prints the modules the jobs imported.
AFTER_WARM_UP = """
import json, sys
import worker.tasks
from worker.warmup import import_job_modules, load_kernels
import_job_modules()
load_kernels()
before = set(sys.modules)
from app.engine.case import load_case
from app.preflight import resolve
from app.spec import Spec
from worker.runners import run_local
case = load_case("ce5")
small_tube = {"budget": 400, "altitudes_m": [1000], "parameters": ["wind_speed_pct", "density_pct"], "n": 10}
for kind, job in (("tube", small_tube), ("montecarlo", {"n": 20}), ("sensitivity", {"n": 8}), ("simulate", {})):
    run_local(resolve(kind, Spec.model_validate({**case.to_dict(), "job": job})), lambda f, s: None)
print(json.dumps(sorted(set(sys.modules) - before)))
"""

KERNELS = """
import json
from worker.warmup import load_kernels
from app.engine.integrate import integrate_batch, integrate_serial
load_kernels(cores=2)
print(json.dumps([len(integrate_serial.signatures), len(integrate_batch.signatures)]))
"""


def _run(code: str) -> object:
    env = {**os.environ, "NUMBA_NUM_THREADS": "2"}
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_jobs_after_the_warm_up_import_nothing_more() -> None:
    imported = _run(AFTER_WARM_UP)
    assert isinstance(imported, list)
    # A codec the standard library loads on demand is not the engine's cost.
    left = [m for m in imported if not m.startswith("encodings.")]
    assert left == [], f"jobs still import {left}: add them to worker.warmup.JOB_MODULES"


def test_the_warm_up_loads_the_serial_and_the_parallel_kernel() -> None:
    serial, parallel = _run(KERNELS)  # type: ignore[misc]
    assert serial >= 1 and parallel >= 1
