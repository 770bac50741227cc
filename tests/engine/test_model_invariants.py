"""The 9-DOF model checked by invariants and analytic limits (DESIGN.md "The model")."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pytest

from app.engine import Case, load_case, simulate, simulate_batch
from app.engine.atmosphere import G0_MPS2, standard_atmosphere
from app.engine.dynamics import NY, S_PACKED_MASS_KG, Air, Phase, canopy_added_mass, mechanical_energy_j, quat_to_dcm
from app.engine.integrate import H_STATE, H_TIME, NH, STATUS_LANDED, STATUS_TIMEOUT, Batch, integrate_one, outputs
from app.engine.uncertainty import added_mass_coefficient, core_inputs
from app.engine.wind import NW


def ce5_dict() -> dict[str, Any]:
    return copy.deepcopy(load_case("ce5").to_dict())


def single_stage(d: dict[str, Any], **stage: float) -> dict[str, Any]:
    """Keep only the main canopy, fully open from the start (no inflation transient)."""
    main = d["stages"][-1]
    main.update(
        trigger={"kind": "time", "value_s": 0.0},
        reefed_drag_area_m2=stage.get("drag_area_m2", main["drag_area_m2"]),
        inflation_time_s=1e-3,
        reefed_time_s=0.0,
        disreef_time_s=1e-3,
    )
    main.update(stage)
    d["stages"] = [main]
    return d


def calm(d: dict[str, Any]) -> dict[str, Any]:
    d["wind"] = {"altitudes_m": [0.0], "speed_mps": [0.0], "direction_from_deg": [0.0]}
    return d


def run_history(case: Case, y0: np.ndarray | None = None, rows: int = 400_000):
    inp = core_inputs(case)
    start = inp.y0[:1] if y0 is None else y0[None, :]
    levels = np.array([case.ground_altitude_m])
    hist = np.empty((rows, NH))
    rho = inp.density
    wind = (inp.wind_altitude_m, inp.wind_east_mps, inp.wind_north_mps)
    batch = Batch(start, np.zeros(1), np.zeros(1, dtype=np.int64), np.zeros(1), inp.params[:1], inp.stages[:1],
                  rho.density_kg_m3, rho.base_altitude_m, 1.0 / rho.step_m, *wind, levels)  # fmt: skip
    out = outputs(batch)
    n = integrate_one(batch, 0, out, hist)
    return out[1][0], hist[:n], inp


def test_energy_is_conserved_without_aerodynamics_or_added_mass() -> None:
    d = single_stage(calm(ce5_dict()))
    d["model"] = {"aerodynamics": False, "apparent_mass": False, "hinge_damping_nms": 0.0}
    # Thrown upwards at 490 m/s from 11 km: 100 s of ballistic flight stays above the ground.
    d["deployment"].update(speed_mps=490.0, flight_path_angle_deg=-90.0)
    d["integrator"] = {"rtol": 1e-11, "atol_m": 1e-7, "max_step_s": 0.5, "max_time_s": 100.0}
    case = Case.from_dict(d)
    y0 = core_inputs(case).y0[0].copy()
    # Both bodies tumble about the hinge: a genuinely coupled two-body motion.
    y0[10:13] = [0.3, 0.8, -0.5]
    y0[17:20] = [0.2, -0.6, 0.9]
    status, hist, inp = run_history(case, y0)
    assert status == STATUS_TIMEOUT  # ran the full 100 s
    assert hist[-1, H_TIME] > 99.0
    stage = inp.stages[0][0]
    assert stage[S_PACKED_MASS_KG] == 0.0
    # The air is not read (no aerodynamics): any table will do.
    air = Air(np.ones(1), 0.0, 1.0, np.zeros((NW, 1)))
    phase = Phase(inp.params[0], stage, 0.0, 0.0, air)
    energies = np.array([mechanical_energy_j(row[H_TIME], row[H_STATE:], phase) for row in hist if row[H_TIME] > 0.01])
    drift = np.max(np.abs(energies - energies[0])) / abs(energies[0])
    assert drift < 1e-6
    # The tumbling is real: the parachute axis turns through large angles.
    C = np.empty((3, 3))
    axes_z = []
    for row in hist[:: max(1, len(hist) // 200)]:
        quat_to_dcm(row[H_STATE + 13 : H_STATE + 17], C)
        axes_z.append(C[2, 0])
    assert np.ptp(axes_z) > 1.0


def test_steady_descent_speed_matches_analytic_terminal_speed() -> None:
    d = single_stage(calm(ce5_dict()))
    d["capsule"]["drag_area_m2"] = 0.0
    d["deployment"].update(altitude_m=3000.0, speed_mps=15.0, flight_path_angle_deg=90.0)
    case = Case.from_dict(d)  # added mass on: it must not change the steady speed (it has no weight)
    r = simulate_batch(case, None, [1500.0, 1000.0])
    mass = case.capsule.mass_kg + case.stages[0].canopy_mass_kg
    rho = standard_atmosphere([1500.0, 1000.0])[2]
    analytic = np.sqrt(2 * mass * G0_MPS2 / (rho * case.stages[0].drag_area_m2))
    simulated = -r.v_up_mps[0]
    np.testing.assert_allclose(simulated, analytic, rtol=0.005)


def test_constant_wind_drift_equals_wind_times_descent_time() -> None:
    d = ce5_dict()
    wind_mps = 12.0
    d["wind"] = {"altitudes_m": [0.0], "speed_mps": [wind_mps], "direction_from_deg": [270.0]}  # from the west
    case = Case.from_dict(d)
    r = simulate_batch(case, None, [5000.0, 1000.0])
    # Far below the deployment transient the capsule moves with the air horizontally.
    assert r.v_east_mps[0, 0] == pytest.approx(wind_mps, rel=0.01)
    assert abs(r.v_north_mps[0, 0]) < 0.05 * wind_mps
    drift_east = r.east_m[0, 1] - r.east_m[0, 0]
    dt = r.time_s[0, 1] - r.time_s[0, 0]
    assert drift_east == pytest.approx(wind_mps * dt, rel=0.01)
    assert abs(r.north_m[0, 1] - r.north_m[0, 0]) < 0.01 * drift_east


def test_small_swing_period_matches_the_linearised_pendulum() -> None:
    # A canopy 1000 times heavier than the capsule descends at constant speed whatever the capsule
    # does, so the capsule swings about an unaccelerated hinge: T = 2 pi sqrt(J_hinge / (m g l)).
    d = single_stage(calm(ce5_dict()), drag_area_m2=5000.0, canopy_mass_kg=3.0e5, riser_length_m=0.5)
    d["model"] = {"aerodynamics": True, "apparent_mass": False, "hinge_damping_nms": 0.0}
    mass, cg, inertia = 300.0, 2.0, 10.0
    d["capsule"] = {
        "mass_kg": mass,
        "inertia_kgm2": [inertia, inertia, inertia],
        "cg_from_hinge_m": cg,
        "drag_area_m2": 0.0,
    }
    total = mass + 3.0e5
    rho = standard_atmosphere(2000.0)[2]
    v_terminal = math.sqrt(2 * total * G0_MPS2 / (rho * 5000.0))
    d["deployment"].update(altitude_m=2000.0, speed_mps=v_terminal, flight_path_angle_deg=90.0)
    d["integrator"] = {"rtol": 1e-9, "atol_m": 1e-5, "max_step_s": 0.05, "max_time_s": 20.0}
    case = Case.from_dict(d)
    y0 = core_inputs(case).y0[0].copy()
    tilt = math.radians(3.0)
    # Tilt the capsule about world east: q = q_tilt (x) q0.
    qt = np.array([math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0])
    q0 = y0[6:10].copy()
    w1, x1, y1, z1 = qt
    w2, x2, y2, z2 = q0
    y0[6:10] = [
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ]
    status, hist, _ = run_history(case, y0)
    assert status == STATUS_TIMEOUT  # swung for the whole 20 s
    C = np.empty((3, 3))
    north = np.empty(len(hist))
    for i, row in enumerate(hist):
        quat_to_dcm(row[H_STATE + 6 : H_STATE + 10], C)
        north[i] = C[1, 0]  # the capsule axis' northward lean
    t = hist[:, H_TIME]
    sign = np.sign(north)
    idx = np.nonzero(sign[:-1] * sign[1:] < 0)[0]
    crossings = t[idx] - north[idx] * (t[idx + 1] - t[idx]) / (north[idx + 1] - north[idx])
    assert len(crossings) >= 8
    period = 2 * np.mean(np.diff(crossings))
    analytic = 2 * math.pi * math.sqrt((inertia + mass * cg**2) / (mass * G0_MPS2 * cg))
    assert period == pytest.approx(analytic, rel=0.005)


def test_halving_the_step_moves_the_landing_point_less_than_one_metre() -> None:
    base = load_case("ce5")
    a = simulate_batch(base, None, [base.ground_altitude_m])
    mean_step_s = a.time_s[0, 0] / a.steps[0]
    d = base.to_dict()
    ig = d["integrator"]
    # Cap the step at half the mean step the default took, and tighten the error target by 2^5
    # (Dormand-Prince is fifth order), so every step is at most half as long.
    d["integrator"] = {**ig, "max_step_s": mean_step_s / 2, "rtol": ig["rtol"] / 32, "atol_m": ig["atol_m"] / 32}
    b = simulate_batch(Case.from_dict(d), None, [base.ground_altitude_m])
    assert b.steps[0] > 1.9 * a.steps[0]
    dist = math.hypot(a.east_m[0, 0] - b.east_m[0, 0], a.north_m[0, 0] - b.north_m[0, 0])
    assert dist < 1.0


def test_large_swing_has_no_attitude_singularity() -> None:
    case = load_case("ce5")
    y0 = core_inputs(case).y0[0].copy()
    y0[6:10] = [math.sqrt(0.5), 0.0, -math.sqrt(0.5), 0.0]  # capsule axis turned to point straight up
    y0[10:13] = [0.5, 2.0, -1.5]
    y0[17:20] = [0.0, 1.0, 1.0]
    status, hist, _ = run_history(case, y0)
    assert status == STATUS_LANDED
    states = hist[:, H_STATE:]
    assert np.all(np.isfinite(states))
    for base in (6, 13):
        np.testing.assert_allclose(np.linalg.norm(states[:, base : base + 4], axis=1), 1.0, atol=1e-9)
    C = np.empty((3, 3))
    down = []
    for row in states:
        quat_to_dcm(row[6:10], C)
        down.append(-C[2, 0])
    tilt_deg = np.degrees(np.arccos(np.clip(down, -1, 1)))
    assert tilt_deg.max() > 150.0  # passed through the horizontal, where Euler pitch is singular
    assert tilt_deg[-20:].max() < 30.0  # and came back to hang below the canopy


def test_added_mass_scales_with_air_density() -> None:
    ka = added_mass_coefficient(0.1)
    a_low = canopy_added_mass(ka, 0.5, 0.4, 40.0)
    a_high = canopy_added_mass(ka, 0.5, 1.2, 40.0)
    np.testing.assert_allclose(np.array(a_high) / np.array(a_low), 3.0)
    # ka(0.0432) ~ 1: the added mass is the displaced hemisphere of air.
    radius = math.sqrt(40.0 / (1.4 * math.pi))
    a11 = canopy_added_mass(added_mass_coefficient(0.0432), 0.5, 1.225, 40.0)[0]
    assert a11 == pytest.approx(1.225 * (2 / 3) * math.pi * radius**3, rel=0.01)


def test_added_mass_lengthens_the_deceleration_in_proportion_to_density() -> None:
    # Falling axially, (m + a11) dv/dt = m g - rho CdS v^2 / 2: the added mass stretches the time
    # to shed half of the excess speed by (m + a11) / m, and a11 grows with the air density.
    def half_time_s(density_scale: float, apparent_mass: bool) -> float:
        d = single_stage(calm(ce5_dict()))
        d["capsule"]["drag_area_m2"] = 0.0
        d["atmosphere"]["density_scale"] = density_scale
        d["model"] = {"aerodynamics": True, "apparent_mass": apparent_mass, "hinge_damping_nms": 0.0}
        d["deployment"].update(altitude_m=2500.0, speed_mps=30.0, flight_path_angle_deg=90.0)
        d["integrator"]["max_step_s"] = 0.002
        case = Case.from_dict(d)
        tr = simulate(case)
        v = -tr.v_up_mps
        m = case.capsule.mass_kg + case.stages[0].canopy_mass_kg
        rho = standard_atmosphere(2500.0)[2] * density_scale
        v_term = math.sqrt(2 * m * G0_MPS2 / (rho * case.stages[0].drag_area_m2))
        half = v_term + (30.0 - v_term) / 2
        i = int(np.argmax(v < half))
        return float(np.interp(half, [v[i], v[i - 1]], [tr.time_s[i], tr.time_s[i - 1]]))

    ratios = {}
    for scale in (1.0, 2.0):
        ratios[scale] = half_time_s(scale, True) / half_time_s(scale, False)
    mass = 298.0 + 12.0
    a11 = canopy_added_mass(added_mass_coefficient(0.1), 0.5, standard_atmosphere(2450.0)[2], 40.0)[0]
    assert ratios[1.0] == pytest.approx((mass + a11) / mass, rel=0.02)
    assert (ratios[2.0] - 1) / (ratios[1.0] - 1) == pytest.approx(2.0, rel=0.05)


def test_ce5_vertical_speed_at_one_km_is_within_the_published_figure() -> None:
    case = load_case("ce5")
    tr = simulate(case)
    assert tr.landed
    v_land = -tr.landing["v_up_mps"]
    assert 10.0 < v_land <= 11.8  # Huang Wei et al. 2021, Table 2: <= 11.8 m/s in flight
    assert tr.at_altitude(1000.0)["v_up_mps"] == pytest.approx(tr.landing["v_up_mps"], abs=0.05)


def test_history_and_batch_agree_on_the_landing_point() -> None:
    case = load_case("ce5")
    tr = simulate(case)
    r = simulate_batch(case, np.zeros((1, len(case.uncertainty))), [case.ground_altitude_m])
    assert r.east_m[0, 0] == pytest.approx(tr.landing_east_m, abs=1e-6)
    assert r.north_m[0, 0] == pytest.approx(tr.landing_north_m, abs=1e-6)
    assert tr.state.shape[1] == NY
