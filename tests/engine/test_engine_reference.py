"""The engine against today's, frozen (bench/reference_engine.py), run 1000 times tighter: the model
did not change, only its cost. Slow: the reference is extracted from git and compiled once."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from app.engine import load_case, simulate_batch
from app.engine.uncertainty import core_inputs

BENCH = Path(__file__).resolve().parents[2] / "bench"


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("git") is None, reason="the reference engine is extracted with git")
def test_dispersed_crossings_match_the_converged_reference_within_a_metre() -> None:
    sys.path.insert(0, str(BENCH))
    try:
        from reference_engine import run_reference
    finally:
        sys.path.remove(str(BENCH))
    case = load_case("ce5")
    rng = np.random.default_rng(11)
    hw = np.array(case.half_widths)
    U = np.clip(rng.normal(0.0, hw / 3.0, size=(40, hw.size)), -hw, hw)
    alts = [9000.0, 7000.0, 5000.0, 3000.0, case.ground_altitude_m]
    inp = core_inputs(case, U)
    ref = run_reference(
        inp.y0, inp.params, inp.stages, inp.wind_altitude_m, inp.wind_east_mps, inp.wind_north_mps, alts,
        rtol=1e-9, atol_m=1e-5, max_step_s=0.05, threads=2,
    )  # fmt: skip
    r = simulate_batch(case, U, alts)
    assert not r.failed.any() and np.all(ref["status"] == 0)
    c = ref["crossings"]
    miss = np.hypot(r.east_m - c[:, :, 0], r.north_m - c[:, :, 1])
    assert miss.max() < 1.0
    np.testing.assert_allclose(r.time_s, c[:, :, 2], atol=0.05)
