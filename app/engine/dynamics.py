"""The 9-DOF right-hand side of the hinged parachute-capsule system (see docs/model.md).

Two rigid bodies, capsule (c) and parachute (p), share the hinge (riser confluence) point o.
Generalised coordinates: hinge position (3) and the attitudes of both bodies (3 + 3): nine degrees
of freedom. The state vector has 20 entries because attitudes are unit quaternions, which cannot
hit gimbal lock in any orientation:

    y[0:3]   hinge position, east/north/up, m
    y[3:6]   hinge velocity, east/north/up (world frame), m/s
    y[6:10]  capsule quaternion (w, x, y, z), body -> world
    y[10:13] capsule angular velocity, capsule body frame, rad/s
    y[13:17] parachute quaternion (w, x, y, z), body -> world
    y[17:20] parachute angular velocity, parachute body frame, rad/s

Each body's x axis points from the hinge towards its own centre (capsule: its centre of mass;
parachute: the canopy centre, where its mass, pressure centre and added mass are placed). The
nine unknown accelerations (hinge acceleration in the world frame, both angular accelerations in
body frames) solve a symmetric 9x9 system assembled from Newton-Euler about the hinge, with the
hinge force eliminated: total linear momentum of both bodies and the fluid's added momentum, and
each body's moment balance about the hinge (where the hinge force has no moment).

The 9x9 system is not solved by general elimination: its lower right 6x6 block (each body's
inertia about the hinge) is diagonal, so the hinge acceleration solves a symmetric positive 3x3
Schur complement (an LDL^T factorisation), and the six angular accelerations follow by
substitution (`solve_hinge_system`). Same equations, a tenth of the arithmetic.

Everything here is a pure numba function of (time, state, parameter arrays). Scalar parameter
layout: the `P_*` indices; per-stage layout: the `S_*` indices; state layout: the `Y_*` indices
(the single source of truth: `state_vector` builds a state from the capsule's motion).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from app.engine.atmosphere import G0_MPS2, table_density_kg_m3
from app.engine.jit import njit
from app.engine.wind import table_wind

NY = 20
"""Length of the state vector."""
Y_HINGE_POSITION_M = 0  # 3: east, north, up
Y_HINGE_VELOCITY_MPS = 3  # 3: world frame
Y_CAPSULE_QUATERNION = 6  # 4: (w, x, y, z), body -> world
Y_CAPSULE_RATE_RADPS = 10  # 3: capsule body frame
Y_PARACHUTE_QUATERNION = 13  # 4: (w, x, y, z), body -> world
Y_PARACHUTE_RATE_RADPS = 17  # 3: parachute body frame

# Scalar parameters of one trajectory.
P_CAPSULE_MASS_KG = 0
P_CAPSULE_IXX = 1
P_CAPSULE_IYY = 2
P_CAPSULE_IZZ = 3
P_CAPSULE_CG_M = 4
P_CAPSULE_CDS_M2 = 5
P_DENSITY_SCALE = 6
P_WIND_ROTATION_RAD = 7
P_WIND_SCALE = 8
P_GROUND_M = 9
P_MAX_TIME_S = 10
P_AERO_ON = 11
P_ADDED_MASS_ON = 12
P_HINGE_DAMPING_NMS = 13
P_RTOL = 14
P_ATOL_M = 15
P_MAX_STEP_S = 16
NP = 17

# Per-stage parameters of one trajectory.
S_TRIGGER_KIND = 0  # 0: time since deployment, 1: capsule altitude while descending
S_TRIGGER_VALUE = 1
S_CDS_M2 = 2
S_CDS_REEFED_M2 = 3
S_INFLATION_S = 4
S_REEFED_S = 5
S_DISREEF_S = 6
S_CANOPY_MASS_KG = 7
S_RISER_M = 8
S_ADDED_MASS_COEFF = 9
S_CMQ = 10
S_NORMAL_FACTOR = 11
S_TRANSVERSE_RATIO = 12
S_PACKED_MASS_KG = 13  # canopies still packed in the capsule while this stage flies
NS = 14

_GRAVITY_UP_MPS2 = -G0_MPS2


class Air(NamedTuple):
    """The air one descent flies through: a density table (`atmosphere.DensityTable`, unscaled:
    `P_DENSITY_SCALE` scales it) and the descent's wind table (`wind.fill_wind_table`, already
    rotated and scaled by its `P_WIND_ROTATION_RAD` and `P_WIND_SCALE`)."""

    density_kg_m3: npt.NDArray[np.float64]
    base_altitude_m: float  # altitude of the table's first value
    inv_step_per_m: float  # 1 / the table's grid step
    wind: npt.NDArray[np.float64]


class Phase(NamedTuple):
    """What `rhs` reads besides the time and the state: one descent's scalar parameters (`P_*`) and
    air, the attached stage's parameters (`S_*`), the time it was triggered (s) and the mass of the
    canopies still packed in the capsule (kg). A stage event starts a new phase."""

    params: npt.NDArray[np.float64]
    stage: npt.NDArray[np.float64]
    t_stage: float
    packed_mass_kg: float
    air: Air


@njit
def _air_at(altitude_m: float, air: Air, density_scale: float) -> tuple[float, float, float, float, float]:
    """Density (kg/m^3, scaled), wind (m/s) and its altitude gradient (1/s) at an altitude."""
    rho = table_density_kg_m3(altitude_m, air.density_kg_m3, air.base_altitude_m, air.inv_step_per_m) * density_scale
    we, wn, dwe, dwn = table_wind(altitude_m, air.wind)
    return rho, we, wn, dwe, dwn


@njit
def stage_drag_area_m2(stage: npt.NDArray[np.float64], since_trigger_s: float) -> float:
    """Drag area (m^2) of a stage at a time since its trigger: inflate, hold reefed, disreef (linear ramps)."""
    t_inf = stage[S_INFLATION_S]
    t_reef = stage[S_REEFED_S]
    t_dis = stage[S_DISREEF_S]
    reefed = stage[S_CDS_REEFED_M2]
    full = stage[S_CDS_M2]
    tau = since_trigger_s
    if tau <= 0.0:
        return 0.0
    if tau < t_inf:
        return reefed * tau / t_inf
    tau -= t_inf
    if tau < t_reef:
        return reefed
    tau -= t_reef
    if tau < t_dis:
        return reefed + (full - reefed) * tau / t_dis
    return full


@njit
def canopy_radius_m(drag_area_m2: float) -> float:
    """Inflated canopy radius (m) from the drag area, R = sqrt(CdS / (1.4 pi)) (RocketPy's relation)."""
    return math.sqrt(drag_area_m2 / (1.4 * math.pi))


@njit
def canopy_added_mass(
    added_mass_coeff: float, transverse_ratio: float, density_kg_m3: float, drag_area_m2: float
) -> tuple[float, float, float]:
    """Added mass of an inflated canopy: axial a11 (kg), transverse a33 (kg), rotational a66 (kg m^2).

    a11 = ka rho (2/3) pi R^3, the fluid of a hemispheroid of radius R = height R (RocketPy's form),
    so it scales with the local air density; a33 = ratio * a11; a66 = a33 R^2 / 5, the order of a
    solid of that size (small next to a33 * riser_length^2, which the hinge geometry adds).
    """
    radius = canopy_radius_m(drag_area_m2)
    a11 = added_mass_coeff * density_kg_m3 * (2.0 / 3.0) * math.pi * radius**3
    a33 = transverse_ratio * a11
    return a11, a33, 0.2 * a33 * radius * radius


@njit
def quat_to_dcm(q: npt.NDArray[np.float64], C: npt.NDArray[np.float64]) -> None:
    """Fill C (3x3) with the body->world rotation of the unit quaternion q = (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    n = w * w + x * x + y * y + z * z
    s = 2.0 / n
    C[0, 0] = 1.0 - s * (y * y + z * z)
    C[0, 1] = s * (x * y - w * z)
    C[0, 2] = s * (x * z + w * y)
    C[1, 0] = s * (x * y + w * z)
    C[1, 1] = 1.0 - s * (x * x + z * z)
    C[1, 2] = s * (y * z - w * x)
    C[2, 0] = s * (x * z - w * y)
    C[2, 1] = s * (y * z + w * x)
    C[2, 2] = 1.0 - s * (x * x + y * y)


@njit
def _mul(C: npt.NDArray[np.float64], v0: float, v1: float, v2: float) -> tuple[float, float, float]:
    return (
        C[0, 0] * v0 + C[0, 1] * v1 + C[0, 2] * v2,
        C[1, 0] * v0 + C[1, 1] * v1 + C[1, 2] * v2,
        C[2, 0] * v0 + C[2, 1] * v1 + C[2, 2] * v2,
    )


@njit
def _dcm(
    w: float, x: float, y: float, z: float
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """Body->world rotation of the quaternion (w, x, y, z), row by row (need not be unit)."""
    s = 2.0 / (w * w + x * x + y * y + z * z)
    return (
        1.0 - s * (y * y + z * z),
        s * (x * y - w * z),
        s * (x * z + w * y),
        s * (x * y + w * z),
        1.0 - s * (x * x + z * z),
        s * (y * z - w * x),
        s * (x * z - w * y),
        s * (y * z + w * x),
        1.0 - s * (x * x + y * y),
    )


@njit
def solve_hinge_system(
    s_iso: float,
    s_axis: float,
    p0: tuple[float, float, float],
    k1: float,
    c2: tuple[float, float, float],
    k2: float,
    c1: tuple[float, float, float],
    r: tuple[float, float, float],
) -> tuple[bool, float, float, float]:
    """Solve the hinge's 3x3 Schur complement S a = r by LDL^T; False if S is not positive definite.

    S = s_iso I + s_axis p0 p0^T - k1 c2 c2^T - k2 c1 c1^T: what is left of the 9x9 mass matrix
    once both bodies' (diagonal) inertias about the hinge are eliminated (see `rhs`).
    """
    s00 = s_iso + s_axis * p0[0] * p0[0] - k1 * c2[0] * c2[0] - k2 * c1[0] * c1[0]
    s11 = s_iso + s_axis * p0[1] * p0[1] - k1 * c2[1] * c2[1] - k2 * c1[1] * c1[1]
    s22 = s_iso + s_axis * p0[2] * p0[2] - k1 * c2[2] * c2[2] - k2 * c1[2] * c1[2]
    s10 = s_axis * p0[1] * p0[0] - k1 * c2[1] * c2[0] - k2 * c1[1] * c1[0]
    s20 = s_axis * p0[2] * p0[0] - k1 * c2[2] * c2[0] - k2 * c1[2] * c1[0]
    s21 = s_axis * p0[2] * p0[1] - k1 * c2[2] * c2[1] - k2 * c1[2] * c1[1]
    tiny = 1e-12 * (abs(s00) + abs(s11) + abs(s22))
    d0 = s00
    if not d0 > tiny:  # also NaN
        return False, 0.0, 0.0, 0.0
    l10 = s10 / d0
    l20 = s20 / d0
    d1 = s11 - l10 * s10
    if not d1 > tiny:
        return False, 0.0, 0.0, 0.0
    l21 = (s21 - l20 * s10) / d1
    d2 = s22 - l20 * s20 - l21 * l21 * d1
    if not d2 > tiny:
        return False, 0.0, 0.0, 0.0
    z0 = r[0]
    z1 = r[1] - l10 * z0
    z2 = r[2] - l20 * z0 - l21 * z1
    x2 = z2 / d2
    x1 = z1 / d1 - l21 * x2
    x0 = z0 / d0 - l10 * x1 - l20 * x2
    return True, x0, x1, x2


@njit
def capsule_com(y: npt.NDArray[np.float64], cg_m: float) -> tuple[float, float, float, float, float, float]:
    """Capsule centre-of-mass position (east, north, up; m) and velocity (m/s) from the state."""
    w, x, yq, z = y[6], y[7], y[8], y[9]
    n = w * w + x * x + yq * yq + z * z
    s = 2.0 / n
    # First column of the capsule DCM: its body x axis in the world frame.
    c0 = 1.0 - s * (yq * yq + z * z)
    c1 = s * (x * yq + w * z)
    c2 = s * (x * z - w * yq)
    # Second and third columns give omega x rho in the world frame: rho = cg * x_b,
    # omega x x_b = wz * y_b - wy * z_b.
    c01 = s * (x * yq - w * z)
    c11 = 1.0 - s * (x * x + z * z)
    c21 = s * (yq * z + w * x)
    c02 = s * (x * z + w * yq)
    c12 = s * (yq * z - w * x)
    c22 = 1.0 - s * (x * x + yq * yq)
    wy = y[11]
    wz = y[12]
    ve = y[3] + cg_m * (wz * c01 - wy * c02)
    vn = y[4] + cg_m * (wz * c11 - wy * c12)
    vu = y[5] + cg_m * (wz * c21 - wy * c22)
    return y[0] + cg_m * c0, y[1] + cg_m * c1, y[2] + cg_m * c2, ve, vn, vu


@njit
def rhs(t: float, y: npt.NDArray[np.float64], phase: Phase, dy: npt.NDArray[np.float64]) -> bool:
    """Time derivative of the state into `dy`; False if the mass matrix is singular (or the state NaN).

    Parameters
    ----------
    t : time since deployment, s.
    y : state (see module docstring).
    phase : the descent's parameters and air and the attached stage (`Phase`).
    dy : output, same layout as y.
    """
    P, stage, t_stage, packed_mass_kg, air = phase
    aero = P[P_AERO_ON] > 0.5
    mc = P[P_CAPSULE_MASS_KG] + packed_mass_kg
    lc = P[P_CAPSULE_CG_M]
    mp = stage[S_CANOPY_MASS_KG]
    lp = stage[S_RISER_M]
    cds = stage_drag_area_m2(stage, t - t_stage)
    radius = canopy_radius_m(cds)
    rho_scale = P[P_DENSITY_SCALE]

    # Rotations body -> world, element (row, column): column 0 is the body's axis from the hinge.
    c00, c01, c02, c10, c11, c12, c20, c21, c22 = _dcm(y[6], y[7], y[8], y[9])
    p00, p01, p02, p10, p11, p12, p20, p21, p22 = _dcm(y[13], y[14], y[15], y[16])
    vo0, vo1, vo2 = y[3], y[4], y[5]
    wc0, wc1, wc2 = y[10], y[11], y[12]
    wp0, wp1, wp2 = y[17], y[18], y[19]

    # --- capsule kinematics, body c: omega x rho_c = (0, xc1, xc2), rho_c = lc x_c
    xc1 = wc2 * lc
    xc2 = -wc1 * lc
    cenc0 = wc1 * xc2 - wc2 * xc1  # omega x (omega x rho)
    cenc1 = -wc0 * xc2
    cenc2 = wc0 * xc1
    # --- canopy point kinematics, body p
    xp1 = wp2 * lp
    xp2 = -wp1 * lp
    cenp0 = wp1 * xp2 - wp2 * xp1
    cenp1 = -wp0 * xp2
    cenp2 = wp0 * xp1

    alt_c = y[2] + lc * c20
    alt_p = y[2] + lp * p20

    # --- capsule aerodynamics (drag at its centre of mass), world frame
    fc0 = 0.0
    fc1 = 0.0
    fc2 = 0.0
    cds_c = P[P_CAPSULE_CDS_M2]
    if aero and cds_c > 0.0:
        rho_c, we, wn, _, _ = _air_at(alt_c, air, rho_scale)
        r0 = vo0 + c01 * xc1 + c02 * xc2 - we
        r1 = vo1 + c11 * xc1 + c12 * xc2 - wn
        r2 = vo2 + c21 * xc1 + c22 * xc2
        k = -0.5 * rho_c * math.sqrt(r0 * r0 + r1 * r1 + r2 * r2) * cds_c
        fc0 = k * r0
        fc1 = k * r1
        fc2 = k * r2

    # --- canopy relative velocity (body p) and air data
    rho_p, we, wn, dwe, dwn = _air_at(alt_p, air, rho_scale)
    u0 = vo0 - we
    u1 = vo1 - wn
    vr0 = p00 * u0 + p10 * u1 + p20 * vo2
    vr1 = p01 * u0 + p11 * u1 + p21 * vo2 + xp1
    vr2 = p02 * u0 + p12 * u1 + p22 * vo2 + xp2
    vp_up = vo2 + p21 * xp1 + p22 * xp2
    # Wind change seen by the moving canopy (steady but sheared wind): dw/dt = dw/dh * dh/dt, body p.
    de = dwe * vp_up
    dn = dwn * vp_up
    wd0 = p00 * de + p10 * dn
    wd1 = p01 * de + p11 * dn
    wd2 = p02 * de + p12 * dn

    fp0 = 0.0
    fp1 = 0.0
    fp2 = 0.0
    md1 = 0.0
    md2 = 0.0
    vrel = math.sqrt(vr0 * vr0 + vr1 * vr1 + vr2 * vr2)
    if aero and vrel > 1e-9 and cds > 0.0:
        # q CdS along the flow f = -v_r/|v_r|; axial part cos(alpha), normal part sin(alpha) * kn.
        qs = 0.5 * rho_p * vrel * cds
        kn = stage[S_NORMAL_FACTOR]
        fp0 = -qs * vr0
        fp1 = -qs * kn * vr1
        fp2 = -qs * kn * vr2
        diam = 2.0 * radius
        kd = 0.25 * rho_p * vrel * cds * diam * diam * stage[S_CMQ]
        md1 = kd * wp1
        md2 = kd * wp2

    # --- added (apparent) mass of the canopy: diag(a11, a33, a33) at the canopy centre, no weight
    a11 = 0.0
    a33 = 0.0
    a66 = 0.0
    if P[P_ADDED_MASS_ON] > 0.5 and cds > 0.0:
        a11, a33, a66 = canopy_added_mass(stage[S_ADDED_MASS_COEFF], stage[S_TRANSVERSE_RATIO], rho_p, cds)
    # F_am = -A (C^T a_o + dw x rho + cen_p - wdot - w x v_r) - w x (A v_r); the part without unknowns:
    g0 = cenp0 - wd0 - (wp1 * vr2 - wp2 * vr1)
    g1 = cenp1 - wd1 - (wp2 * vr0 - wp0 * vr2)
    g2 = cenp2 - wd2 - (wp0 * vr1 - wp1 * vr0)
    av0 = a11 * vr0
    av1 = a33 * vr1
    av2 = a33 * vr2
    f0 = fp0 - a11 * g0 - (wp1 * av2 - wp2 * av1)  # aerodynamic + added-mass force, body p
    f1 = fp1 - a33 * g1 - (wp2 * av0 - wp0 * av2)
    f2 = fp2 - a33 * g2 - (wp0 * av1 - wp1 * av0)
    # Munk moment -v_r x (A v_r) and the rotational added inertia's gyroscopic term (no axial part).
    mam1 = -(a11 - a33) * vr0 * vr2 + a66 * wp0 * wp2
    mam2 = (a11 - a33) * vr0 * vr1 - a66 * wp0 * wp1

    # --- inertias about the hinge (body frames)
    jc0 = P[P_CAPSULE_IXX]
    jc1 = P[P_CAPSULE_IYY] + mc * lc * lc
    jc2 = P[P_CAPSULE_IZZ] + mc * lc * lc
    # Canopy as a hemispherical shell of the inflated radius, lines and risers lumped with it.
    jp0 = mp * radius * radius * (2.0 / 3.0) + 1e-6
    jp1 = mp * radius * radius * (5.0 / 12.0) + mp * lp * lp

    # --- hinge damping on the relative angular velocity (world)
    kh = P[P_HINGE_DAMPING_NMS]
    dw0 = kh * (p00 * wp0 + p01 * wp1 + p02 * wp2 - (c00 * wc0 + c01 * wc1 + c02 * wc2))
    dw1 = kh * (p10 * wp0 + p11 * wp1 + p12 * wp2 - (c10 * wc0 + c11 * wc1 + c12 * wc2))
    dw2 = kh * (p20 * wp0 + p21 * wp1 + p22 * wp2 - (c20 * wc0 + c21 * wc1 + c22 * wc2))

    # --- right-hand side of the 9x9 system
    b0 = fc0 + p00 * f0 + p01 * f1 + p02 * f2 - mc * (c01 * cenc1 + c02 * cenc2 + c00 * cenc0)
    b0 -= mp * (p00 * cenp0 + p01 * cenp1 + p02 * cenp2)
    b1 = fc1 + p10 * f0 + p11 * f1 + p12 * f2 - mc * (c10 * cenc0 + c11 * cenc1 + c12 * cenc2)
    b1 -= mp * (p10 * cenp0 + p11 * cenp1 + p12 * cenp2)
    b2 = (mc + mp) * _GRAVITY_UP_MPS2 + fc2 + p20 * f0 + p21 * f1 + p22 * f2
    b2 -= mc * (c20 * cenc0 + c21 * cenc1 + c22 * cenc2) + mp * (p20 * cenp0 + p21 * cenp1 + p22 * cenp2)
    # capsule moments about the hinge: rho_c x (C^T (m g + F_c)) - w x J w + hinge torque C^T dw
    fz = fc2 + mc * _GRAVITY_UP_MPS2
    fcb1 = c01 * fc0 + c11 * fc1 + c21 * fz
    fcb2 = c02 * fc0 + c12 * fc1 + c22 * fz
    b3 = -(wc1 * jc2 * wc2 - wc2 * jc1 * wc1) + (c00 * dw0 + c10 * dw1 + c20 * dw2)
    b4 = -lc * fcb2 - (wc2 * jc0 * wc0 - wc0 * jc2 * wc2) + (c01 * dw0 + c11 * dw1 + c21 * dw2)
    b5 = lc * fcb1 - (wc0 * jc1 * wc1 - wc1 * jc0 * wc0) + (c02 * dw0 + c12 * dw1 + c22 * dw2)
    # parachute moments about the hinge (its weight in body p is m_p g C_p^T e_up)
    fpt1 = mp * _GRAVITY_UP_MPS2 * p21 + f1
    fpt2 = mp * _GRAVITY_UP_MPS2 * p22 + f2
    b6 = -(wp1 * jp1 * wp2 - wp2 * jp1 * wp1) - (p00 * dw0 + p10 * dw1 + p20 * dw2)
    b7 = -lp * fpt2 + md1 + mam1 - (wp2 * jp0 * wp0 - wp0 * jp1 * wp2) - (p01 * dw0 + p11 * dw1 + p21 * dw2)
    b8 = lp * fpt1 + md2 + mam2 - (wp0 * jp1 * wp1 - wp1 * jp0 * wp0) - (p02 * dw0 + p12 * dw1 + p22 * dw2)

    # --- mass matrix, by blocks: [[A, Bc, Bp], [Bc^T, Dc, 0], [Bp^T, 0, Dp]] with
    #   A  = (mc + mp) E + C_p diag(a11, a33, a33) C_p^T            (C_p orthonormal)
    #   Bc = -mc C_c [rho_c]x : columns (0, -mc lc c_2, mc lc c_1)   (c_j = column j of C_c)
    #   Bp = -C_p (mp E + A) [rho_p]x : columns (0, -am lp p_2, am lp p_1), am = mp + a33
    #   Dc = diag(jc0, jc1, jc2), Dp = diag(jp0, dp, dp), dp = jp1 + a33 lp^2 + a66
    dp = jp1 + a33 * lp * lp + a66
    if not (jc0 > 0.0 and jc1 > 0.0 and jc2 > 0.0 and dp > 0.0):  # also NaN
        return False
    mcl = mc * lc
    apl = (mp + a33) * lp
    kp = apl * apl / dp
    # Eliminating the angular accelerations leaves S a_o = r with
    #   S = A - Bc Dc^-1 Bc^T - Bp Dp^-1 Bp^T = (mc + mp + a33 - kp) E + (a11 - a33 + kp) p_0 p_0^T
    #       - (mcl^2 / jc1) c_2 c_2^T - (mcl^2 / jc2) c_1 c_1^T       (p_1 p_1^T + p_2 p_2^T = E - p_0 p_0^T)
    e4 = mcl * b4 / jc1
    e5 = mcl * b5 / jc2
    e7 = apl * b7 / dp
    e8 = apl * b8 / dp
    ok, ax, ay, az = solve_hinge_system(
        mc + mp + a33 - kp,
        a11 - a33 + kp,
        (p00, p10, p20),
        mcl * mcl / jc1,
        (c02, c12, c22),
        mcl * mcl / jc2,
        (c01, c11, c21),
        (
            b0 + e4 * c02 - e5 * c01 + e7 * p02 - e8 * p01,
            b1 + e4 * c12 - e5 * c11 + e7 * p12 - e8 * p11,
            b2 + e4 * c22 - e5 * c21 + e7 * p22 - e8 * p21,
        ),
    )
    if not ok:
        return False

    dy[0] = vo0
    dy[1] = vo1
    dy[2] = vo2
    dy[3] = ax
    dy[4] = ay
    dy[5] = az
    _quat_rate(y, 6, wc0, wc1, wc2, dy)
    dy[10] = b3 / jc0
    dy[11] = (b4 + mcl * (c02 * ax + c12 * ay + c22 * az)) / jc1
    dy[12] = (b5 - mcl * (c01 * ax + c11 * ay + c21 * az)) / jc2
    _quat_rate(y, 13, wp0, wp1, wp2, dy)
    dy[17] = b6 / jp0
    dy[18] = (b7 + apl * (p02 * ax + p12 * ay + p22 * az)) / dp
    dy[19] = (b8 - apl * (p01 * ax + p11 * ay + p21 * az)) / dp
    return True


@njit
def _quat_rate(
    y: npt.NDArray[np.float64], i: int, w0: float, w1: float, w2: float, dy: npt.NDArray[np.float64]
) -> None:
    """q_dot = 0.5 q (x) (0, omega) for a body->world quaternion and a body-frame rate."""
    qw, qx, qy, qz = y[i], y[i + 1], y[i + 2], y[i + 3]
    dy[i] = 0.5 * (-qx * w0 - qy * w1 - qz * w2)
    dy[i + 1] = 0.5 * (qw * w0 + qy * w2 - qz * w1)
    dy[i + 2] = 0.5 * (qw * w1 + qz * w0 - qx * w2)
    dy[i + 3] = 0.5 * (qw * w2 + qx * w1 - qy * w0)


@njit
def mechanical_energy_j(t: float, y: npt.NDArray[np.float64], phase: Phase) -> float:
    """Kinetic plus potential energy (J) of both rigid bodies (no fluid energy) at time t, for
    invariance checks (the canopy's size from its drag-area ramp at t)."""
    P, stage, t_stage, packed_mass_kg, _ = phase
    drag_area_m2 = stage_drag_area_m2(stage, t - t_stage)
    Cc = np.empty((3, 3))
    Cp = np.empty((3, 3))
    quat_to_dcm(y[6:10], Cc)
    quat_to_dcm(y[13:17], Cp)
    mc = P[P_CAPSULE_MASS_KG] + packed_mass_kg
    lc = P[P_CAPSULE_CG_M]
    mp = stage[S_CANOPY_MASS_KG]
    lp = stage[S_RISER_M]
    r = canopy_radius_m(drag_area_m2)
    wc = y[10:13]
    wp = y[17:20]
    vc = _mul(Cc, 0.0, wc[2] * lc, -wc[1] * lc)
    vp = _mul(Cp, 0.0, wp[2] * lp, -wp[1] * lp)
    e = 0.0
    for k in range(3):
        e += 0.5 * mc * (y[3 + k] + vc[k]) ** 2 + 0.5 * mp * (y[3 + k] + vp[k]) ** 2
    e += 0.5 * (P[P_CAPSULE_IXX] * wc[0] ** 2 + P[P_CAPSULE_IYY] * wc[1] ** 2 + P[P_CAPSULE_IZZ] * wc[2] ** 2)
    jp0 = mp * r * r * (2.0 / 3.0) + 1e-6
    jp1 = mp * r * r * (5.0 / 12.0)
    e += 0.5 * (jp0 * wp[0] ** 2 + jp1 * (wp[1] ** 2 + wp[2] ** 2))
    h_c = y[2] + lc * Cc[2, 0]
    h_p = y[2] + lp * Cp[2, 0]
    e += G0_MPS2 * (mc * h_c + mp * h_p)
    return e


def _rows(a: npt.ArrayLike, width: int, name: str) -> npt.NDArray[np.float64]:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim not in (1, 2) or arr.shape[-1] != width:
        raise ValueError(f"{name} must have shape ({width},) or (N, {width}), got {arr.shape}")
    return np.atleast_2d(arr)


def _unit_quaternions(q: npt.NDArray[np.float64], name: str) -> npt.NDArray[np.float64]:
    norm = np.linalg.norm(q, axis=1)
    if not np.all(np.isfinite(norm)) or np.any(norm < 1e-12):
        raise ValueError(f"{name} must be finite, non-zero quaternions (w, x, y, z)")
    return q / norm[:, None]


def state_vector(
    capsule_position_m: npt.ArrayLike,
    capsule_velocity_mps: npt.ArrayLike,
    capsule_quaternion: npt.ArrayLike,
    capsule_rate_radps: npt.ArrayLike,
    parachute_quaternion: npt.ArrayLike,
    parachute_rate_radps: npt.ArrayLike,
    cg_from_hinge_m: float,
) -> npt.NDArray[np.float64]:
    """Engine states (N, NY) from the capsule's tracked motion (the inverse of `capsule_com`).

    Parameters
    ----------
    capsule_position_m : (3,) or (N, 3) capsule centre of mass, east/north/up in the case's local
        frame, m (up = altitude above sea level).
    capsule_velocity_mps : (3,) or (N, 3) its velocity, east/north/up, m/s.
    capsule_quaternion, parachute_quaternion : (4,) or (N, 4) attitudes (w, x, y, z), body -> world,
        body x axis from the hinge towards the body's centre (normalised here).
    capsule_rate_radps, parachute_rate_radps : (3,) or (N, 3) angular velocities in each body's
        own frame, rad/s.
    cg_from_hinge_m : the case's `capsule.cg_from_hinge_m`, m.

    Any argument may be one row, broadcast against the others. The hinge position and velocity
    follow from the rigid capsule: r_o = r_c - C_c rho_c, v_o = v_c - C_c (omega_c x rho_c).
    """
    pos = _rows(capsule_position_m, 3, "capsule_position_m")
    vel = _rows(capsule_velocity_mps, 3, "capsule_velocity_mps")
    qc = _unit_quaternions(_rows(capsule_quaternion, 4, "capsule_quaternion"), "capsule_quaternion")
    wc = _rows(capsule_rate_radps, 3, "capsule_rate_radps")
    qp = _unit_quaternions(_rows(parachute_quaternion, 4, "parachute_quaternion"), "parachute_quaternion")
    wp = _rows(parachute_rate_radps, 3, "parachute_rate_radps")
    n = max(a.shape[0] for a in (pos, vel, qc, wc, qp, wp))
    if any(a.shape[0] not in (1, n) for a in (pos, vel, qc, wc, qp, wp)):
        raise ValueError(f"state_vector arguments must have 1 or {n} rows")
    y = np.zeros((n, NY))
    y[:, Y_CAPSULE_QUATERNION : Y_CAPSULE_QUATERNION + 4] = qc
    y[:, Y_CAPSULE_RATE_RADPS : Y_CAPSULE_RATE_RADPS + 3] = wc
    y[:, Y_PARACHUTE_QUATERNION : Y_PARACHUTE_QUATERNION + 4] = qp
    y[:, Y_PARACHUTE_RATE_RADPS : Y_PARACHUTE_RATE_RADPS + 3] = wp
    # capsule_com of a state with the hinge at rest at the origin is the CG offset and its velocity.
    for i in range(n):
        off = capsule_com(y[i], cg_from_hinge_m)
        y[i, 0:3] = pos[i % pos.shape[0]] - np.array(off[0:3])
        y[i, 3:6] = vel[i % vel.shape[0]] - np.array(off[3:6])
    return y
