"""Descents started from a state during the flight (issue 14's tracked states) continue the flight."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.engine import CaseError, load_case, simulate, simulate_batch
from app.engine.dynamics import NY, P_CAPSULE_CG_M, capsule_com, state_vector
from app.engine.simulation import StartState
from app.engine.uncertainty import core_inputs


@pytest.fixture(scope="module")
def nominal():  # type: ignore[no-untyped-def]
    case = load_case("ce5")
    return case, simulate(case)


@pytest.mark.parametrize("time_s", [5.0, 15.0, 21.0, 31.0, 100.0, 400.0])
def test_a_run_started_on_the_nominal_path_lands_where_the_nominal_run_lands(nominal, time_s: float) -> None:  # type: ignore[no-untyped-def]
    # Drogue reefed and open, main inflating, disreefing, open: each stage's ramp must continue.
    case, tr = nominal
    i = int(np.searchsorted(tr.time_s, time_s))
    start = tr.start_state(i)
    assert start.stage == (0 if time_s < 20.0 else 1)
    assert start.stage_time_s == (0.0 if time_s < 20.0 else pytest.approx(20.0, abs=1e-9))
    r = simulate_batch(case, None, [case.ground_altitude_m], start=start)
    assert not r.failed[0]
    miss = math.hypot(r.east_m[0, 0] - tr.landing_east_m, r.north_m[0, 0] - tr.landing_north_m)
    assert miss < 1.0
    assert r.time_s[0, 0] == pytest.approx(tr.descent_time_s, abs=0.1)


def test_state_vector_rebuilds_the_engine_state_from_the_capsule_motion(nominal) -> None:  # type: ignore[no-untyped-def]
    case, tr = nominal
    lc = case.capsule.cg_from_hinge_m
    rows = tr.state[:: max(1, len(tr.state) // 25)]
    com = np.array([capsule_com(y, lc) for y in rows])
    built = state_vector(com[:, 0:3], com[:, 3:6], rows[:, 6:10], rows[:, 10:13], rows[:, 13:17], rows[:, 17:20], lc)
    np.testing.assert_allclose(built, rows, rtol=0, atol=1e-9)
    # One row broadcast against many; quaternions are normalised.
    one = state_vector(com[0, 0:3], com[0, 3:6], 2.0 * rows[0, 6:10], rows[0, 10:13], rows[0, 13:17],
                       rows[:3, 17:20], lc)  # fmt: skip
    assert one.shape == (3, NY)
    np.testing.assert_allclose(one[0], rows[0], atol=1e-9)
    with pytest.raises(ValueError, match="capsule_quaternion"):
        state_vector(com[0, 0:3], com[0, 3:6], np.zeros(4), rows[0, 10:13], rows[0, 13:17], rows[0, 17:20], lc)


def test_deployment_deviations_do_not_apply_to_a_started_run_but_the_air_does(nominal) -> None:  # type: ignore[no-untyped-def]
    case, tr = nominal
    start = tr.start_state(int(np.searchsorted(tr.time_s, 150.0)))
    names = case.parameter_names
    U = np.zeros((3, len(names)))
    U[1, names.index("deployment_altitude_m")] = 400.0
    U[1, names.index("speed_mps")] = -15.0
    U[1, names.index("heading_deg")] = 2.0
    U[2, names.index("wind_speed_pct")] = 5.0
    r = simulate_batch(case, U, [3000.0, case.ground_altitude_m], start=start)
    assert r.east_m[1, 1] == r.east_m[0, 1] and r.north_m[1, 1] == r.north_m[0, 1]
    # 5 % more wind over the remaining 450 s of drift at 5-30 m/s moves the landing by hundreds of metres.
    assert math.hypot(r.east_m[2, 1] - r.east_m[0, 1], r.north_m[2, 1] - r.north_m[0, 1]) > 100.0


def test_one_start_per_row_with_its_own_time(nominal) -> None:  # type: ignore[no-untyped-def]
    case, tr = nominal
    idx = [int(np.searchsorted(tr.time_s, t)) for t in (50.0, 250.0)]
    stage_time = tr.start_state(idx[0]).stage_time_s
    start = StartState(state=tr.state[idx], time_s=tr.time_s[idx], stage=1, stage_time_s=stage_time)
    r = simulate_batch(case, None, [case.ground_altitude_m], start=start)
    assert r.east_m.shape == (2, 1)
    miss = np.hypot(r.east_m[:, 0] - tr.landing_east_m, r.north_m[:, 0] - tr.landing_north_m)
    assert np.all(miss < 1.0)
    # A level above a start is simply not crossed, not an error.
    r2 = simulate_batch(case, None, [9500.0, case.ground_altitude_m], start=start)
    assert np.all(np.isnan(r2.east_m[:, 0])) and np.all(np.isfinite(r2.east_m[:, 1]))


def test_simulate_takes_a_start_and_keeps_its_stage_time(nominal) -> None:  # type: ignore[no-untyped-def]
    case, tr = nominal
    start = tr.start_state(int(np.searchsorted(tr.time_s, 24.0)))
    again = simulate(case, start=start)
    assert again.landed and again.start_stage_time_s == start.stage_time_s
    assert again.time_s[0] == start.time_s
    assert math.hypot(again.landing_east_m - tr.landing_east_m, again.landing_north_m - tr.landing_north_m) < 1.0
    # The restarted trajectory knows its own start: restarting it again is the same start.
    assert again.start_state(0).stage_time_s == start.stage_time_s


def test_bad_starts_name_the_field(nominal) -> None:  # type: ignore[no-untyped-def]
    case, tr = nominal
    y = tr.state[-50]
    lc = float(core_inputs(case).params[0, P_CAPSULE_CG_M])
    assert capsule_com(y, lc)[2] > case.ground_altitude_m
    cases = [
        (StartState(state=y[:10]), "start.state"),
        (StartState(state=np.full(NY, np.nan)), "start.state"),
        (StartState(state=y, time_s=500.0, stage=2), "start.stage"),
        (StartState(state=y, time_s=30.0, stage=0), "start.stage"),  # the main triggered at 20 s
        (StartState(state=y, time_s=500.0, stage=1, stage_time_s=600.0), "start.stage_time_s"),
        (StartState(state=y, time_s=1e6, stage=1, stage_time_s=20.0), "start.time_s"),
    ]
    for start, where in cases:
        with pytest.raises(CaseError) as err:
            simulate_batch(case, None, [case.ground_altitude_m], start=start)
        assert err.value.field == where
