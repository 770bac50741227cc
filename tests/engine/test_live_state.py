"""A job from a tracked state flies the rest of the descent: it continues the nominal flight, its
uncertainty is the state's (not the deployment's), and its tube is smaller than the full one."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pytest
import shapely

from app.engine import load_case, simulate
from app.engine.geo import enu_to_lonlat
from app.engine.live.state import start_state
from app.engine.montecarlo import run_montecarlo
from app.engine.reach import compute_tube
from app.preflight import resolve
from app.spec import CaseError, JobKind, Spec
from app.spec.parameters import DEPLOYMENT_PARAMETERS, STATE_PARAMETERS


@pytest.fixture(scope="module")
def nominal():  # type: ignore[no-untyped-def]
    case = load_case("ce5")
    return case, simulate(case)


def state_at(case: Any, tr: Any, altitude_m: float, **half_widths: float) -> dict[str, Any]:
    """The nominal flight's state at an altitude, as a radar would report it."""
    i = int(np.nonzero(tr.altitude_m <= altitude_m)[0][0])
    lon, lat = enu_to_lonlat(case, tr.east_m[i], tr.north_m[i])
    t = float(tr.time_s[i])
    main_trigger = case.stages[1].trigger.value
    return {
        "time_s": t,
        "latitude_deg": float(lat),
        "longitude_deg": float(lon),
        "altitude_m": float(tr.altitude_m[i]),
        "velocity_enu_mps": [float(tr.v_east_mps[i]), float(tr.v_north_mps[i]), float(tr.v_up_mps[i])],
        "stage": case.stages[1].name,
        "time_in_stage_s": t - main_trigger,
        "half_widths": {"position_m": 50.0, "velocity_mps": 1.0, **half_widths},
    }


def spec_with_state(case: Any, state: dict[str, Any], job: dict[str, Any] | None = None) -> dict[str, Any]:
    d = copy.deepcopy(case.to_dict())
    d["state"] = state
    if job is not None:
        d["job"] = job
    return d


def test_a_state_on_the_nominal_path_continues_the_nominal_flight(nominal) -> None:  # type: ignore[no-untyped-def]
    case, tr = nominal
    spec = Spec.from_dict(spec_with_state(case, state_at(case, tr, 5000.0)))
    tracked = resolve(JobKind.simulate, spec).case
    r = tracked.simulate_batch(None, [3000.0, tracked.ground_altitude_m])
    assert not r.failed[0]
    # Attitude and rates come from the equilibrium, not the flown swing: metres, not tens of metres.
    miss = math.hypot(r.east_m[0, 1] - tr.landing_east_m, r.north_m[0, 1] - tr.landing_north_m)
    assert miss < 25.0
    assert r.time_s[0, 1] == pytest.approx(tr.descent_time_s, abs=0.5)
    # Both bodies start along the relative wind: the capsule below the hinge, the canopy above it.
    start = start_state(tracked, None)
    assert start is not None and start.stage == 1
    assert start.stage_time_s == pytest.approx(case.stages[1].trigger.value)


def test_the_state_uncertainty_replaces_the_deployment_uncertainty(nominal) -> None:  # type: ignore[no-untyped-def]
    case, tr = nominal
    tracked = resolve(JobKind.montecarlo, Spec.from_dict(spec_with_state(case, state_at(case, tr, 5000.0)))).case
    names = tracked.parameter_names
    assert not set(DEPLOYMENT_PARAMETERS) & set(names)
    assert set(STATE_PARAMETERS) <= set(names)
    assert {"wind_direction_deg", "wind_speed_pct", "density_pct", "drag_area_m2", "mass_kg"} <= set(names)
    hw = dict(zip(names, tracked.half_widths, strict=True))
    assert hw["state_east_m"] == hw["state_up_m"] == 50.0 and hw["state_v_up_mps"] == 1.0
    # A 50 m east offset of the state moves the landing about 50 m east (the air is the same).
    U = np.zeros((2, len(names)))
    U[1, names.index("state_east_m")] = 50.0
    r = tracked.simulate_batch(U, [tracked.ground_altitude_m])
    assert r.east_m[1, 0] - r.east_m[0, 0] == pytest.approx(50.0, abs=3.0)
    assert abs(r.north_m[1, 0] - r.north_m[0, 0]) < 3.0


def test_the_tube_from_a_state_is_smaller_and_holds_the_nominal_continuation(nominal) -> None:  # type: ignore[no-untyped-def]
    case, tr = nominal
    job = {"population": 12, "generations": 4, "n": 300, "seed": 5}
    res = resolve(JobKind.tube, Spec.from_dict(spec_with_state(case, state_at(case, tr, 5000.0), job)))
    assert res.settings.altitudes_m == (3000.0, 1000.0)  # only below the state
    result = compute_tube(res.case, res.settings, workers=1)
    ground = result.ring(case.ground_altitude_m)
    ring = shapely.Polygon(np.column_stack([ground.east_m, ground.north_m]))
    assert ring.contains(shapely.Point(tr.landing_east_m, tr.landing_north_m))
    full = run_montecarlo(case, 300, [case.ground_altitude_m], seed=6)
    # Smaller than an inner estimate of the full tube's ground set (the hull of a full Monte Carlo).
    assert ring.area < 0.5 * full.convex_hull_area_m2(case.ground_altitude_m)


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"altitude_m": 900.0}, "state.altitude_m"),
        ({"altitude_m": 11_500.0}, "state.altitude_m"),
        ({"stage": "reserve"}, "state.stage"),
        ({"velocity_enu_mps": [1.0, 2.0]}, "state.velocity_enu_mps"),
        ({"velocity_enu_mps": [1.0, 2.0, "x"]}, "state.velocity_enu_mps[2]"),
        ({"utc": "2020-12-01T15:00:00Z"}, "state.time_s"),  # both times
        ({"time_s": None, "utc": "2020-12-01T15:00:00Z"}, "state.utc"),  # no deployment UTC to subtract
        ({"time_s": None, "utc": "2020-12-01T15:00:00"}, "state.utc"),  # no zone
        ({"time_in_stage_s": 10_000.0}, "state.time_in_stage_s"),
        ({"half_widths": {"position_m": -1.0, "velocity_mps": 1.0}}, "state.half_widths.position_m"),
    ],
)
def test_bad_states_are_named(nominal, change: dict[str, Any], field: str) -> None:  # type: ignore[no-untyped-def]
    case, tr = nominal
    state = {k: v for k, v in {**state_at(case, tr, 5000.0), **change}.items() if v is not None}
    with pytest.raises(CaseError) as err:
        Spec.from_dict(spec_with_state(case, state))
    assert field in [p.field for p in err.value.problems], err.value.problems


def test_altitudes_above_the_state_are_refused(nominal) -> None:  # type: ignore[no-untyped-def]
    case, tr = nominal
    spec = Spec.from_dict(spec_with_state(case, state_at(case, tr, 5000.0), {"altitudes_m": [7000, 1000]}))
    with pytest.raises(CaseError) as err:
        resolve(JobKind.tube, spec)
    assert err.value.field == "job.altitudes_m[0]" and "tracked state" in err.value.message


def test_a_state_given_in_utc_is_timed_from_the_deployment_utc(nominal) -> None:  # type: ignore[no-untyped-def]
    case, tr = nominal
    state = state_at(case, tr, 5000.0)
    t = state.pop("time_s")
    d = spec_with_state(case, {**state, "utc": "2020-12-16T17:32:30.000+08:00", "time_in_stage_s": 100.0})
    assert t > 0
    d["deployment"]["utc"] = "2020-12-16T09:30:00Z"  # ... or 150 s after the deployment
    start = start_state(resolve(JobKind.simulate, Spec.from_dict(d)).case, None)
    assert start is not None and start.time_s == pytest.approx(150.0)
    d["deployment"]["utc"] = "2020-12-16T09:40:00Z"  # after the state: refused by name
    with pytest.raises(CaseError) as err:
        Spec.from_dict(d)
    assert "state.utc" in [p.field for p in err.value.problems]
