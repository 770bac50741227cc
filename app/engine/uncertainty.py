"""Parameter vectors <-> the numeric arrays of the compiled core.

One convention everywhere (DESIGN.md): u holds deviations from the case's base values in the
units of `case.uncertainty`, nominal u = 0, bounds [-half_width, +half_width]. This module turns
a batch U (N, k) into the initial states and parameter tables `integrate_batch` takes, and
checks that every row is still a system that can fly.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from app.engine.atmosphere import DensityTable, density_table, standard_density_table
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
    Y_CAPSULE_QUATERNION,
    Y_HINGE_POSITION_M,
    Y_HINGE_VELOCITY_MPS,
    Y_PARACHUTE_QUATERNION,
)
from app.engine.jit import njit
from app.engine.wind import wind_components_mps
from app.spec import ProfileAtmosphere

FloatArray = npt.NDArray[np.float64]


def added_mass_coefficient(porosity: float) -> float:
    """Added-mass coefficient ka of a canopy of geometric porosity p (RocketPy's fit, ka(0.0432) ~ 1).

    ka = 1.068 (1 - 1.465 p - 0.25975 p^2 + 1.2626 p^3); the added mass is ka rho (2/3) pi R^3.
    """
    p = porosity
    return 1.068 * (1.0 - 1.465 * p - 0.25975 * p**2 + 1.2626 * p**3)


@dataclass(frozen=True)
class CoreInputs:
    """Arrays for `integrate_batch`: initial states, scalar parameters, stage tables, wind and air."""

    y0: FloatArray  # (N, NY)
    params: FloatArray  # (N, NP)
    stages: FloatArray  # (N, n_stages, NS)
    wind_altitude_m: FloatArray
    wind_east_mps: FloatArray
    wind_north_mps: FloatArray
    density: DensityTable  # unscaled: P_DENSITY_SCALE multiplies it per row


def density_table_for(case: Case) -> DensityTable:
    """The case's air density table, before `atmosphere.density_scale` and `density_pct`.

    USSA76 for ``model: "ussa1976"``; a day's ``profile`` (``tubes wind import`` blends a sounding into
    USSA76 above its top, and the spec checks that it spans the flight) is resampled onto the same
    grid, once per profile. The scale and the density uncertainty multiply either table per row.
    """
    atm = case.atmosphere
    if isinstance(atm, ProfileAtmosphere):
        return _profile_table(atm.altitudes_m, atm.density_kg_m3)
    return standard_density_table()


@functools.lru_cache(maxsize=16)
def _profile_table(altitudes_m: tuple[float, ...], density_kg_m3: tuple[float, ...]) -> DensityTable:
    return density_table(altitudes_m, density_kg_m3)


@njit
def _body_quaternion(d0: float, d1: float, d2: float) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) turning body x onto the unit vector d, body y kept horizontal
    (Shepperd's method on the rotation whose columns are the body axes in the world frame)."""
    # y = up x d; a vertical axis has no horizontal normal: take north, arbitrarily but deterministically.
    y0 = -d1
    y1 = d0
    norm = math.sqrt(y0 * y0 + y1 * y1)
    if norm < 1e-9:
        y0, y1, norm = 0.0, 1.0, 1.0
    y0 /= norm
    y1 /= norm
    y2 = 0.0
    z0 = d1 * y2 - d2 * y1
    z1 = d2 * y0 - d0 * y2
    z2 = d0 * y1 - d1 * y0
    m00, m01, m02 = d0, y0, z0
    m10, m11, m12 = d1, y1, z1
    m20, m21, m22 = d2, y2, z2
    tr = m00 + m11 + m22
    if tr > 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return q[0] / n, q[1] / n, q[2] / n, q[3] / n


@njit
def _deployment_states(
    east_m: FloatArray,
    north_m: FloatArray,
    altitude_m: FloatArray,
    speed_mps: FloatArray,
    flight_path_rad: FloatArray,
    heading_rad: FloatArray,
    cg_from_hinge_m: float,
) -> FloatArray:
    """Initial states (N, NY) at deployment: the capsule leads along the velocity (heat shield
    first), the canopy trails behind the hinge, neither rotates; positions are the capsule CG's."""
    n = east_m.size
    y = np.zeros((n, NY))
    for i in range(n):
        cg = math.cos(flight_path_rad[i])
        v0 = speed_mps[i] * cg * math.sin(heading_rad[i])
        v1 = speed_mps[i] * cg * math.cos(heading_rad[i])
        v2 = -speed_mps[i] * math.sin(flight_path_rad[i])
        vn = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        if vn < 1e-9:
            d0, d1, d2 = 0.0, 0.0, -1.0
        else:
            d0, d1, d2 = v0 / max(vn, 1e-12), v1 / max(vn, 1e-12), v2 / max(vn, 1e-12)
        y[i, Y_HINGE_POSITION_M] = east_m[i] - cg_from_hinge_m * d0
        y[i, Y_HINGE_POSITION_M + 1] = north_m[i] - cg_from_hinge_m * d1
        y[i, Y_HINGE_POSITION_M + 2] = altitude_m[i] - cg_from_hinge_m * d2
        y[i, Y_HINGE_VELOCITY_MPS] = v0
        y[i, Y_HINGE_VELOCITY_MPS + 1] = v1
        y[i, Y_HINGE_VELOCITY_MPS + 2] = v2
        qc = _body_quaternion(d0, d1, d2)
        qp = _body_quaternion(-d0, -d1, -d2)
        for k in range(4):
            y[i, Y_CAPSULE_QUATERNION + k] = qc[k]
            y[i, Y_PARACHUTE_QUATERNION + k] = qp[k]
    return y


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
    (non-positive mass or drag area, deployment below the ground). Built from one template row
    per table, since the batches of lock-step optimisers and live re-prediction are small and
    this runs once per call.
    """
    Uarr = deviation_matrix(case, U)
    n = Uarr.shape[0]
    index = {name: i for i, name in enumerate(case.parameter_names)}
    zeros = np.zeros(n)

    def col(name: str) -> FloatArray:
        i = index.get(name)
        return zeros if i is None else Uarr[:, i]

    cap = case.capsule
    dep = case.deployment
    row = np.zeros(NP)
    row[P_CAPSULE_MASS_KG] = cap.mass_kg
    row[P_CAPSULE_IXX] = cap.inertia_kgm2[0]
    row[P_CAPSULE_IYY] = cap.inertia_kgm2[1]
    row[P_CAPSULE_IZZ] = cap.inertia_kgm2[2]
    row[P_CAPSULE_CG_M] = cap.cg_from_hinge_m
    row[P_CAPSULE_CDS_M2] = cap.drag_area_m2
    row[P_DENSITY_SCALE] = case.atmosphere.density_scale
    row[P_WIND_SCALE] = 1.0
    row[P_GROUND_M] = case.ground_altitude_m
    row[P_MAX_TIME_S] = case.integrator.max_time_s
    row[P_AERO_ON] = 1.0 if case.model.aerodynamics else 0.0
    row[P_ADDED_MASS_ON] = 1.0 if case.model.apparent_mass else 0.0
    row[P_HINGE_DAMPING_NMS] = case.model.hinge_damping_nms
    row[P_RTOL] = case.integrator.rtol
    row[P_ATOL_M] = case.integrator.atol_m
    row[P_MAX_STEP_S] = case.integrator.max_step_s
    params = np.repeat(row[None, :], n, axis=0)
    params[:, P_CAPSULE_MASS_KG] += col("mass_kg")
    params[:, P_DENSITY_SCALE] *= 1.0 + col("density_pct") / 100.0
    params[:, P_WIND_ROTATION_RAD] = np.radians(col("wind_direction_deg"))
    params[:, P_WIND_SCALE] += col("wind_speed_pct") / 100.0

    n_st = len(case.stages)
    table = np.zeros((n_st, NS))
    masses = [s.canopy_mass_kg for s in case.stages]
    for i, s in enumerate(case.stages):
        table[i, S_TRIGGER_KIND] = 0.0 if s.trigger.kind == "time" else 1.0
        table[i, S_TRIGGER_VALUE] = s.trigger.value
        table[i, S_CDS_M2] = s.drag_area_m2
        table[i, S_CDS_REEFED_M2] = s.reefed_drag_area_m2
        table[i, S_INFLATION_S] = s.inflation_time_s
        table[i, S_REEFED_S] = s.reefed_time_s
        table[i, S_DISREEF_S] = s.disreef_time_s
        table[i, S_CANOPY_MASS_KG] = s.canopy_mass_kg
        table[i, S_RISER_M] = s.riser_length_m
        table[i, S_ADDED_MASS_COEFF] = added_mass_coefficient(s.porosity)
        table[i, S_CMQ] = s.pitch_damping_cmq
        table[i, S_NORMAL_FACTOR] = s.normal_force_factor
        table[i, S_TRANSVERSE_RATIO] = s.transverse_added_mass_ratio
        table[i, S_PACKED_MASS_KG] = sum(masses[i + 1 :])
    stages = np.repeat(table[None, :, :], n, axis=0)
    # The drag-area uncertainty is on the last (main) canopy; reefing keeps its ratio.
    last = stages[:, -1, :]
    full = last[:, S_CDS_M2] + col("drag_area_m2")
    last[:, S_CDS_REEFED_M2] *= full / case.stages[-1].drag_area_m2
    last[:, S_CDS_M2] = full

    altitude = dep.altitude_m + col("deployment_altitude_m")
    speed = dep.speed_mps + col("speed_mps")

    _check_rows(case, params[:, P_CAPSULE_MASS_KG], "mass_kg", "must leave a positive capsule mass")
    _check_rows(case, full, "drag_area_m2", "must leave a positive main drag area")
    _check_rows(case, speed + 1e-9, "speed_mps", "must leave a non-negative deployment speed", allow_zero=True)
    _check_rows(case, params[:, P_DENSITY_SCALE], "density_pct", "must leave a positive air density")
    _check_rows(case, altitude - case.ground_altitude_m, "deployment_altitude_m", "must stay above the ground")

    # The deployment altitude is the capsule centre of mass's, like every reported altitude.
    y0 = _deployment_states(
        dep.east_offset_m + col("east_offset_m"),
        dep.north_offset_m + zeros,
        altitude,
        speed,
        np.radians(dep.flight_path_angle_deg + col("flight_path_angle_deg")),
        np.radians(dep.heading_deg + col("heading_deg")),
        float(cap.cg_from_hinge_m),
    )

    we, wn = wind_components_mps(case.wind.speed_mps, case.wind.direction_from_deg)
    return CoreInputs(
        y0=y0,
        params=params,
        stages=stages,
        wind_altitude_m=np.asarray(case.wind.altitudes_m, dtype=np.float64),
        wind_east_mps=np.ascontiguousarray(we, dtype=np.float64),
        wind_north_mps=np.ascontiguousarray(wn, dtype=np.float64),
        density=density_table_for(case),
    )


def _check_rows(case: Case, values: FloatArray, name: str, message: str, allow_zero: bool = False) -> None:
    bad = values < 0.0 if allow_zero else values <= 0.0
    if np.any(bad):
        row = int(np.argmax(bad))
        where = f"U[{row}, {case.parameter_names.index(name)}]" if name in case.parameter_names else name
        raise CaseError(where, f"{name} deviation {message}")
