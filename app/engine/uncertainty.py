"""Parameter vectors <-> the numeric arrays of the compiled core.

One convention everywhere (DESIGN.md): u holds deviations from the case's base values in the
units of `case.uncertainty`, nominal u = 0, bounds [-half_width, +half_width]. This module turns
a batch U (N, k) into the initial states and parameter tables `integrate_batch` takes, and
checks that every row is still a system that can fly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from app.engine.case import Case, CaseError
from app.engine.dynamics import (
    NP,
    NS,
    NY,
    P_ADDED_MASS_ON,
    P_AERO_ON,
    P_ATOL_M,
    P_CAPSULE_CDS_M2,
    P_CAPSULE_CG_M,
    P_CAPSULE_IXX,
    P_CAPSULE_IYY,
    P_CAPSULE_IZZ,
    P_CAPSULE_MASS_KG,
    P_DENSITY_SCALE,
    P_GROUND_M,
    P_HINGE_DAMPING_NMS,
    P_MAX_STEP_S,
    P_MAX_TIME_S,
    P_RTOL,
    P_WIND_ROTATION_RAD,
    P_WIND_SCALE,
    S_ADDED_MASS_COEFF,
    S_CANOPY_MASS_KG,
    S_CDS_M2,
    S_CDS_REEFED_M2,
    S_CMQ,
    S_DISREEF_S,
    S_INFLATION_S,
    S_NORMAL_FACTOR,
    S_PACKED_MASS_KG,
    S_REEFED_S,
    S_RISER_M,
    S_TRANSVERSE_RATIO,
    S_TRIGGER_KIND,
    S_TRIGGER_VALUE,
)
from app.engine.wind import wind_components_mps

FloatArray = npt.NDArray[np.float64]


def added_mass_coefficient(porosity: float) -> float:
    """Added-mass coefficient ka of a canopy of geometric porosity p (RocketPy's fit, ka(0.0432) ~ 1).

    ka = 1.068 (1 - 1.465 p - 0.25975 p^2 + 1.2626 p^3); the added mass is ka rho (2/3) pi R^3.
    """
    p = porosity
    return 1.068 * (1.0 - 1.465 * p - 0.25975 * p**2 + 1.2626 * p**3)


@dataclass(frozen=True)
class CoreInputs:
    """Arrays for `integrate_batch`: initial states, scalar parameters, stage tables and the wind table."""

    y0: FloatArray  # (N, NY)
    params: FloatArray  # (N, NP)
    stages: FloatArray  # (N, n_stages, NS)
    wind_altitude_m: FloatArray
    wind_east_mps: FloatArray
    wind_north_mps: FloatArray


def _direction_quaternion(d: FloatArray) -> FloatArray:
    """Unit quaternions (N, 4) turning body x onto the unit vectors d (N, 3), body y kept horizontal."""
    n = d.shape[0]
    up = np.array([0.0, 0.0, 1.0])
    y_axis = np.cross(np.broadcast_to(up, (n, 3)), d)
    norm = np.linalg.norm(y_axis, axis=1)
    # A vertical axis has no horizontal normal: pick east-north-based y arbitrarily but deterministically.
    vertical = norm < 1e-9
    y_axis[vertical] = np.array([0.0, 1.0, 0.0])
    norm[vertical] = 1.0
    y_axis /= norm[:, None]
    z_axis = np.cross(d, y_axis)
    R = np.stack([d, y_axis, z_axis], axis=2)  # columns are the body axes in the world frame
    return _dcm_to_quat(R)


def _dcm_to_quat(R: FloatArray) -> FloatArray:
    """Shepperd's method, vectorised: rotation matrices (N, 3, 3) -> quaternions (N, 4) (w, x, y, z)."""
    n = R.shape[0]
    q = np.empty((n, 4))
    tr = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    for i in range(n):
        m = R[i]
        if tr[i] > 0:
            s = 2.0 * math.sqrt(1.0 + tr[i])
            q[i] = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
        elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
            s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
            q[i] = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
        elif m[1, 1] > m[2, 2]:
            s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
            q[i] = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
        else:
            s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
            q[i] = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    return q / np.linalg.norm(q, axis=1)[:, None]


def deviation_matrix(case: Case, U: npt.ArrayLike | None, n: int | None = None) -> FloatArray:
    """Check and return U as an (N, k) float array; None means one nominal row (or n nominal rows)."""
    k = len(case.uncertainty)
    if U is None:
        return np.zeros((n or 1, k))
    arr = np.asarray(U, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != k:
        raise CaseError("U", f"must have shape (N, {k}) in the order {list(case.parameter_names)}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise CaseError(f"U[{bad[0]}, {bad[1]}]", f"{case.parameter_names[bad[1]]} is not finite")
    return arr


def core_inputs(case: Case, U: npt.ArrayLike | None = None) -> CoreInputs:
    """Build the compiled core's inputs for each row of deviations U (N, k).

    Raises CaseError naming the row and parameter when a deviation makes the system unflyable
    (non-positive mass or drag area, deployment below the ground).
    """
    Uarr = deviation_matrix(case, U)
    n = Uarr.shape[0]

    def col(name: str) -> FloatArray:
        if name in case.parameter_names:
            return Uarr[:, case.parameter_names.index(name)]
        return np.zeros(n)

    cap = case.capsule
    dep = case.deployment
    params = np.zeros((n, NP))
    params[:, P_CAPSULE_MASS_KG] = cap.mass_kg + col("mass_kg")
    params[:, P_CAPSULE_IXX] = cap.inertia_kgm2[0]
    params[:, P_CAPSULE_IYY] = cap.inertia_kgm2[1]
    params[:, P_CAPSULE_IZZ] = cap.inertia_kgm2[2]
    params[:, P_CAPSULE_CG_M] = cap.cg_from_hinge_m
    params[:, P_CAPSULE_CDS_M2] = cap.drag_area_m2
    params[:, P_DENSITY_SCALE] = case.atmosphere.density_scale * (1.0 + col("density_pct") / 100.0)
    params[:, P_WIND_ROTATION_RAD] = np.radians(col("wind_direction_deg"))
    params[:, P_WIND_SCALE] = 1.0 + col("wind_speed_pct") / 100.0
    params[:, P_GROUND_M] = case.ground_altitude_m
    params[:, P_MAX_TIME_S] = case.integrator.max_time_s
    params[:, P_AERO_ON] = 1.0 if case.model.aerodynamics else 0.0
    params[:, P_ADDED_MASS_ON] = 1.0 if case.model.apparent_mass else 0.0
    params[:, P_HINGE_DAMPING_NMS] = case.model.hinge_damping_nms
    params[:, P_RTOL] = case.integrator.rtol
    params[:, P_ATOL_M] = case.integrator.atol_m
    params[:, P_MAX_STEP_S] = case.integrator.max_step_s

    n_st = len(case.stages)
    stages = np.zeros((n, n_st, NS))
    masses = [s.canopy_mass_kg for s in case.stages]
    for i, s in enumerate(case.stages):
        row = stages[:, i, :]
        row[:, S_TRIGGER_KIND] = 0.0 if s.trigger.kind == "time" else 1.0
        row[:, S_TRIGGER_VALUE] = s.trigger.value
        row[:, S_CDS_M2] = s.drag_area_m2
        row[:, S_CDS_REEFED_M2] = s.reefed_drag_area_m2
        row[:, S_INFLATION_S] = s.inflation_time_s
        row[:, S_REEFED_S] = s.reefed_time_s
        row[:, S_DISREEF_S] = s.disreef_time_s
        row[:, S_CANOPY_MASS_KG] = s.canopy_mass_kg
        row[:, S_RISER_M] = s.riser_length_m
        row[:, S_ADDED_MASS_COEFF] = added_mass_coefficient(s.porosity)
        row[:, S_CMQ] = s.pitch_damping_cmq
        row[:, S_NORMAL_FACTOR] = s.normal_force_factor
        row[:, S_TRANSVERSE_RATIO] = s.transverse_added_mass_ratio
        row[:, S_PACKED_MASS_KG] = sum(masses[i + 1 :])
    # The drag-area uncertainty is on the last (main) canopy; reefing keeps its ratio.
    last = stages[:, -1, :]
    full = last[:, S_CDS_M2] + col("drag_area_m2")
    last[:, S_CDS_REEFED_M2] *= full / case.stages[-1].drag_area_m2
    last[:, S_CDS_M2] = full

    altitude = dep.altitude_m + col("deployment_altitude_m")
    speed = dep.speed_mps + col("speed_mps")
    gamma = np.radians(dep.flight_path_angle_deg + col("flight_path_angle_deg"))
    chi = np.radians(dep.heading_deg + col("heading_deg"))

    _check_rows(case, params[:, P_CAPSULE_MASS_KG], "mass_kg", "must leave a positive capsule mass")
    _check_rows(case, full, "drag_area_m2", "must leave a positive main drag area")
    _check_rows(case, speed + 1e-9, "speed_mps", "must leave a non-negative deployment speed", allow_zero=True)
    _check_rows(case, params[:, P_DENSITY_SCALE], "density_pct", "must leave a positive air density")
    _check_rows(case, altitude - case.ground_altitude_m, "deployment_altitude_m", "must stay above the ground")

    y0 = np.zeros((n, NY))
    velocity = np.stack(
        [speed * np.cos(gamma) * np.sin(chi), speed * np.cos(gamma) * np.cos(chi), -speed * np.sin(gamma)], axis=1
    )
    direction = velocity / np.maximum(np.linalg.norm(velocity, axis=1), 1e-12)[:, None]
    still = np.linalg.norm(velocity, axis=1) < 1e-9
    direction[still] = np.array([0.0, 0.0, -1.0])
    # Capsule leads along the velocity (heat shield first); the canopy trails behind the hinge.
    qc = _direction_quaternion(direction)
    qp = _direction_quaternion(-direction)
    lc = cap.cg_from_hinge_m
    y0[:, 0] = dep.east_offset_m + col("east_offset_m") - lc * direction[:, 0]
    y0[:, 1] = dep.north_offset_m - lc * direction[:, 1]
    # The deployment altitude is the capsule centre of mass's, like every reported altitude.
    y0[:, 2] = altitude - lc * direction[:, 2]
    y0[:, 3:6] = velocity
    y0[:, 6:10] = qc
    y0[:, 13:17] = qp

    we, wn = wind_components_mps(case.wind.speed_mps, case.wind.direction_from_deg)
    return CoreInputs(
        y0=y0,
        params=params,
        stages=stages,
        wind_altitude_m=np.asarray(case.wind.altitudes_m, dtype=np.float64),
        wind_east_mps=np.ascontiguousarray(we, dtype=np.float64),
        wind_north_mps=np.ascontiguousarray(wn, dtype=np.float64),
    )


def _check_rows(case: Case, values: FloatArray, name: str, message: str, allow_zero: bool = False) -> None:
    bad = values < 0.0 if allow_zero else values <= 0.0
    if np.any(bad):
        row = int(np.argmax(bad))
        where = f"U[{row}, {case.parameter_names.index(name)}]" if name in case.parameter_names else name
        raise CaseError(where, f"{name} deviation {message}")
