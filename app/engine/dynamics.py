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

Everything here is a pure numba function of (time, state, parameter arrays). Scalar parameter
layout: the `P_*` indices; per-stage layout: the `S_*` indices.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import numpy.typing as npt

from app.engine.atmosphere import G0_MPS2, density_kg_m3
from app.engine.wind import wind_at

NY = 20
"""Length of the state vector."""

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


@nb.njit(cache=True)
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


@nb.njit(cache=True)
def canopy_radius_m(drag_area_m2: float) -> float:
    """Inflated canopy radius (m) from the drag area, R = sqrt(CdS / (1.4 pi)) (RocketPy's relation)."""
    return math.sqrt(drag_area_m2 / (1.4 * math.pi))


@nb.njit(cache=True)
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


@nb.njit(cache=True)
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


@nb.njit(cache=True)
def _cross(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@nb.njit(cache=True)
def _mul(C: npt.NDArray[np.float64], v0: float, v1: float, v2: float) -> tuple[float, float, float]:
    return (
        C[0, 0] * v0 + C[0, 1] * v1 + C[0, 2] * v2,
        C[1, 0] * v0 + C[1, 1] * v1 + C[1, 2] * v2,
        C[2, 0] * v0 + C[2, 1] * v1 + C[2, 2] * v2,
    )


@nb.njit(cache=True)
def _mul_t(C: npt.NDArray[np.float64], v0: float, v1: float, v2: float) -> tuple[float, float, float]:
    return (
        C[0, 0] * v0 + C[1, 0] * v1 + C[2, 0] * v2,
        C[0, 1] * v0 + C[1, 1] * v1 + C[2, 1] * v2,
        C[0, 2] * v0 + C[1, 2] * v1 + C[2, 2] * v2,
    )


@nb.njit(cache=True)
def solve_in_place(M: npt.NDArray[np.float64], b: npt.NDArray[np.float64]) -> bool:
    """Gaussian elimination with partial pivoting; b becomes the solution. False if M is singular."""
    n = b.size
    for col in range(n):
        piv = col
        best = abs(M[col, col])
        for r in range(col + 1, n):
            if abs(M[r, col]) > best:
                best = abs(M[r, col])
                piv = r
        if best < 1e-300 or not math.isfinite(best):
            return False
        if piv != col:
            for c in range(col, n):
                tmp = M[col, c]
                M[col, c] = M[piv, c]
                M[piv, c] = tmp
            tmp = b[col]
            b[col] = b[piv]
            b[piv] = tmp
        inv = 1.0 / M[col, col]
        for r in range(col + 1, n):
            f = M[r, col] * inv
            if f != 0.0:
                for c in range(col + 1, n):
                    M[r, c] -= f * M[col, c]
                b[r] -= f * b[col]
    for r in range(n - 1, -1, -1):
        acc = b[r]
        for c in range(r + 1, n):
            acc -= M[r, c] * b[c]
        b[r] = acc / M[r, r]
    return True


@nb.njit(cache=True)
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


@nb.njit(cache=True)
def rhs(
    t: float,
    y: npt.NDArray[np.float64],
    P: npt.NDArray[np.float64],
    stage: npt.NDArray[np.float64],
    t_stage: float,
    packed_mass_kg: float,
    wind_alt_m: npt.NDArray[np.float64],
    wind_east_mps: npt.NDArray[np.float64],
    wind_north_mps: npt.NDArray[np.float64],
    Cc: npt.NDArray[np.float64],
    Cp: npt.NDArray[np.float64],
    M: npt.NDArray[np.float64],
    b: npt.NDArray[np.float64],
    dy: npt.NDArray[np.float64],
) -> bool:
    """Time derivative of the state into `dy`; False if the mass matrix is singular.

    Parameters
    ----------
    t : time since deployment, s.
    y : state (see module docstring).
    P : scalar parameters (`P_*`).
    stage : the attached stage's parameters (`S_*`).
    t_stage : time at which that stage was triggered, s.
    packed_mass_kg : mass of canopies still packed in the capsule, kg.
    wind_alt_m, wind_east_mps, wind_north_mps : nominal wind table.
    Cc, Cp, M, b : work arrays (3x3, 3x3, 9x9, 9).
    dy : output, same layout as y.
    """
    aero = P[P_AERO_ON] > 0.5
    mc = P[P_CAPSULE_MASS_KG] + packed_mass_kg
    lc = P[P_CAPSULE_CG_M]
    mp = stage[S_CANOPY_MASS_KG]
    lp = stage[S_RISER_M]
    cds = stage_drag_area_m2(stage, t - t_stage)
    radius = canopy_radius_m(cds)

    quat_to_dcm(y[6:10], Cc)
    quat_to_dcm(y[13:17], Cp)
    vo0, vo1, vo2 = y[3], y[4], y[5]
    wc0, wc1, wc2 = y[10], y[11], y[12]
    wp0, wp1, wp2 = y[17], y[18], y[19]

    # --- capsule kinematics: rho_c = lc * x_c
    wxr_c = (0.0, wc2 * lc, -wc1 * lc)  # omega_c x rho_c, body
    cen_c = _cross(wc0, wc1, wc2, wxr_c[0], wxr_c[1], wxr_c[2])  # omega x (omega x rho), body
    # --- canopy point kinematics: rho_p = lp * x_p
    wxr_p = (0.0, wp2 * lp, -wp1 * lp)
    cen_p = _cross(wp0, wp1, wp2, wxr_p[0], wxr_p[1], wxr_p[2])

    alt_c = y[2] + lc * Cc[2, 0]
    alt_p = y[2] + lp * Cp[2, 0]

    # --- capsule aerodynamics (drag at its centre of mass), world frame
    fc0 = 0.0
    fc1 = 0.0
    fc2 = 0.0
    if aero and P[P_CAPSULE_CDS_M2] > 0.0:
        rho_c = density_kg_m3(alt_c, P[P_DENSITY_SCALE])
        we, wn, _, _ = wind_at(
            alt_c, wind_alt_m, wind_east_mps, wind_north_mps, P[P_WIND_ROTATION_RAD], P[P_WIND_SCALE]
        )
        vcw = _mul(Cc, wxr_c[0], wxr_c[1], wxr_c[2])
        r0 = vo0 + vcw[0] - we
        r1 = vo1 + vcw[1] - wn
        r2 = vo2 + vcw[2]
        speed = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        k = -0.5 * rho_c * speed * P[P_CAPSULE_CDS_M2]
        fc0 = k * r0
        fc1 = k * r1
        fc2 = k * r2

    # --- canopy relative velocity (body p) and air data
    rho_p = density_kg_m3(alt_p, P[P_DENSITY_SCALE])
    we, wn, dwe, dwn = wind_at(
        alt_p, wind_alt_m, wind_east_mps, wind_north_mps, P[P_WIND_ROTATION_RAD], P[P_WIND_SCALE]
    )
    vr = _mul_t(Cp, vo0 - we, vo1 - wn, vo2)
    vr0 = vr[0] + wxr_p[0]
    vr1 = vr[1] + wxr_p[1]
    vr2 = vr[2] + wxr_p[2]
    vp_up = vo2 + _mul(Cp, wxr_p[0], wxr_p[1], wxr_p[2])[2]
    # Wind change seen by the moving canopy (steady but sheared wind): dw/dt = dw/dh * dh/dt.
    wdot_b = _mul_t(Cp, dwe * vp_up, dwn * vp_up, 0.0)

    fp0 = 0.0
    fp1 = 0.0
    fp2 = 0.0
    md1 = 0.0
    md2 = 0.0
    vrel = math.sqrt(vr0 * vr0 + vr1 * vr1 + vr2 * vr2)
    if aero and vrel > 1e-9 and cds > 0.0:
        q = 0.5 * rho_p * vrel * vrel
        kn = stage[S_NORMAL_FACTOR]
        # Flow direction f = -v_r/|v_r|; axial part cos(alpha), normal part sin(alpha) * kn.
        fp0 = q * cds * (-vr0 / vrel)
        fp1 = q * cds * kn * (-vr1 / vrel)
        fp2 = q * cds * kn * (-vr2 / vrel)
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
    wxv = _cross(wp0, wp1, wp2, vr0, vr1, vr2)
    g0 = cen_p[0] - wdot_b[0] - wxv[0]
    g1 = cen_p[1] - wdot_b[1] - wxv[1]
    g2 = cen_p[2] - wdot_b[2] - wxv[2]
    wav = _cross(wp0, wp1, wp2, a11 * vr0, a33 * vr1, a33 * vr2)
    fam0 = -a11 * g0 - wav[0]
    fam1 = -a33 * g1 - wav[1]
    fam2 = -a33 * g2 - wav[2]
    # Munk moment -v_r x (A v_r) and the rotational added inertia's gyroscopic term.
    munk = _cross(vr0, vr1, vr2, a11 * vr0, a33 * vr1, a33 * vr2)
    gyro_a = _cross(wp0, wp1, wp2, 0.0, a66 * wp1, a66 * wp2)
    mam1 = -munk[1] - gyro_a[1]
    mam2 = -munk[2] - gyro_a[2]
    mam0 = -munk[0] - gyro_a[0]

    # --- inertias about the hinge (body frames)
    jc0 = P[P_CAPSULE_IXX]
    jc1 = P[P_CAPSULE_IYY] + mc * lc * lc
    jc2 = P[P_CAPSULE_IZZ] + mc * lc * lc
    # Canopy as a hemispherical shell of the inflated radius, lines and risers lumped with it.
    jp0 = mp * radius * radius * (2.0 / 3.0) + 1e-6
    jp1 = mp * radius * radius * (5.0 / 12.0) + mp * lp * lp
    jp2 = jp1

    # --- hinge damping on the relative angular velocity (world)
    kh = P[P_HINGE_DAMPING_NMS]
    wpw = _mul(Cp, wp0, wp1, wp2)
    wcw = _mul(Cc, wc0, wc1, wc2)
    tc = _mul_t(Cc, kh * (wpw[0] - wcw[0]), kh * (wpw[1] - wcw[1]), kh * (wpw[2] - wcw[2]))
    tp = _mul_t(Cp, -kh * (wpw[0] - wcw[0]), -kh * (wpw[1] - wcw[1]), -kh * (wpw[2] - wcw[2]))

    # --- mass matrix
    for i in range(9):
        for j in range(9):
            M[i, j] = 0.0
    am1 = mp + a33  # transverse mass of the canopy point (rigid + added)
    for i in range(3):
        for j in range(3):
            M[i, j] = Cp[i, 0] * a11 * Cp[j, 0] + Cp[i, 1] * a33 * Cp[j, 1] + Cp[i, 2] * a33 * Cp[j, 2]
        M[i, i] += mc + mp
        # d(a_c)/d(dw_c): -mc Cc [rho_c]x ; d(a_p)/d(dw_p): -Cp (mp + A) [rho_p]x
        M[i, 4] = -mc * lc * Cc[i, 2]
        M[i, 5] = mc * lc * Cc[i, 1]
        M[i, 7] = -am1 * lp * Cp[i, 2]
        M[i, 8] = am1 * lp * Cp[i, 1]
        M[4, i] = M[i, 4]
        M[5, i] = M[i, 5]
        M[7, i] = M[i, 7]
        M[8, i] = M[i, 8]
    M[3, 3] = jc0
    M[4, 4] = jc1
    M[5, 5] = jc2
    M[6, 6] = jp0
    M[7, 7] = jp1 + a33 * lp * lp + a66
    M[8, 8] = jp2 + a33 * lp * lp + a66

    # --- right-hand side
    cenc_w = _mul(Cc, cen_c[0], cen_c[1], cen_c[2])
    cenp_w = _mul(Cp, cen_p[0], cen_p[1], cen_p[2])
    fpw = _mul(Cp, fp0 + fam0, fp1 + fam1, fp2 + fam2)
    b[0] = fc0 + fpw[0] - mc * cenc_w[0] - mp * cenp_w[0]
    b[1] = fc1 + fpw[1] - mc * cenc_w[1] - mp * cenp_w[1]
    b[2] = (mc + mp) * _GRAVITY_UP_MPS2 + fc2 + fpw[2] - mc * cenc_w[2] - mp * cenp_w[2]

    # capsule moments about the hinge: rho_c x (C^T (m g + F_c)) - w x J w + hinge torque
    fcb = _mul_t(Cc, fc0, fc1, fc2 + mc * _GRAVITY_UP_MPS2)
    mcg = _cross(lc, 0.0, 0.0, fcb[0], fcb[1], fcb[2])
    gyc = _cross(wc0, wc1, wc2, jc0 * wc0, jc1 * wc1, jc2 * wc2)
    b[3] = mcg[0] - gyc[0] + tc[0]
    b[4] = mcg[1] - gyc[1] + tc[1]
    b[5] = mcg[2] - gyc[2] + tc[2]

    # parachute moments about the hinge
    gpb = _mul_t(Cp, 0.0, 0.0, mp * _GRAVITY_UP_MPS2)
    fpt0 = gpb[0] + fp0 + fam0
    fpt1 = gpb[1] + fp1 + fam1
    fpt2 = gpb[2] + fp2 + fam2
    mpg = _cross(lp, 0.0, 0.0, fpt0, fpt1, fpt2)
    gyp = _cross(wp0, wp1, wp2, jp0 * wp0, jp1 * wp1, jp2 * wp2)
    b[6] = mpg[0] + mam0 - gyp[0] + tp[0]
    b[7] = mpg[1] + md1 + mam1 - gyp[1] + tp[1]
    b[8] = mpg[2] + md2 + mam2 - gyp[2] + tp[2]

    if not solve_in_place(M, b):
        return False

    dy[0] = vo0
    dy[1] = vo1
    dy[2] = vo2
    dy[3] = b[0]
    dy[4] = b[1]
    dy[5] = b[2]
    _quat_rate(y, 6, wc0, wc1, wc2, dy)
    dy[10] = b[3]
    dy[11] = b[4]
    dy[12] = b[5]
    _quat_rate(y, 13, wp0, wp1, wp2, dy)
    dy[17] = b[6]
    dy[18] = b[7]
    dy[19] = b[8]
    return True


@nb.njit(cache=True)
def _quat_rate(
    y: npt.NDArray[np.float64], i: int, w0: float, w1: float, w2: float, dy: npt.NDArray[np.float64]
) -> None:
    """q_dot = 0.5 q (x) (0, omega) for a body->world quaternion and a body-frame rate."""
    qw, qx, qy, qz = y[i], y[i + 1], y[i + 2], y[i + 3]
    dy[i] = 0.5 * (-qx * w0 - qy * w1 - qz * w2)
    dy[i + 1] = 0.5 * (qw * w0 + qy * w2 - qz * w1)
    dy[i + 2] = 0.5 * (qw * w1 + qz * w0 - qx * w2)
    dy[i + 3] = 0.5 * (qw * w2 + qx * w1 - qy * w0)


@nb.njit(cache=True)
def mechanical_energy_j(
    y: npt.NDArray[np.float64],
    P: npt.NDArray[np.float64],
    stage: npt.NDArray[np.float64],
    drag_area_m2: float,
    packed_mass_kg: float,
) -> float:
    """Kinetic plus potential energy (J) of both rigid bodies (no fluid energy), for invariance checks."""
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
