"""The Rosenbrock-W method ROS34PW2 and its structured iteration matrix (numba).

ROS34PW2 (Rang & Angermann, BIT 45, 2005) is a four-stage, order-3, L-stable Rosenbrock-W method
with an order-2 embedded solution. Being a W-method, it keeps its order with *any* matrix W in
place of the Jacobian; W only decides how well the stiff modes are damped. That freedom is used
twice here:

* W's kinematic rows are the exact derivatives of the kinematics, which are known in closed form:
  the positions' rate is the velocity, and each quaternion's rate is q_dot = (1/2) Omega(omega) q.
  Only the nine dynamic rows (hinge acceleration, both angular accelerations) come from forward
  differences of the right-hand side (18 evaluations: nothing depends on the horizontal position).
* The iteration matrix I / (h gamma) - W (20x20) is then solved by eliminating the kinematic
  unknowns: the positions' directly, each quaternion's through the closed-form inverse of
  d I - (1/2) Omega, (d I - S)^-1 = (d I + S) / (d^2 + |omega|^2 / 4) for the skew S = Omega / 2,
  which leaves a 9x9 system in the velocity and rate unknowns (LU with partial pivoting). A solve
  costs about 300 floating-point operations instead of 800 for a dense 20x20 one, and the
  factorisation about 700 instead of 5,300.

The method is written in the transformed variables of Hairer & Wanner (IV.7.25), which avoid a
matrix-vector product per stage: (I / (h gamma) - W) u_i = f(y + sum_j a_ij u_j) + sum_j c_ij u_j / h,
y1 = y + sum_i m_i u_i.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from app.engine.dynamics import (
    NY,
    Y_CAPSULE_QUATERNION,
    Y_CAPSULE_RATE_RADPS,
    Y_HINGE_POSITION_M,
    Y_HINGE_VELOCITY_MPS,
    Y_PARACHUTE_QUATERNION,
    Y_PARACHUTE_RATE_RADPS,
    Phase,
    rhs,
)
from app.engine.jit import njit

ND = 9
"""Dynamic rows of the state: hinge velocity (3), capsule rate (3), parachute rate (3)."""
_DYN = np.array(
    [Y_HINGE_VELOCITY_MPS + i for i in range(3)]
    + [Y_CAPSULE_RATE_RADPS + i for i in range(3)]
    + [Y_PARACHUTE_RATE_RADPS + i for i in range(3)]
)
_QUAT = (Y_CAPSULE_QUATERNION, Y_PARACHUTE_QUATERNION)
_RATE = (Y_CAPSULE_RATE_RADPS, Y_PARACHUTE_RATE_RADPS)
_ALT = Y_HINGE_POSITION_M + 2


_Coefficients = tuple[float, ...]


def _tableau() -> tuple[float, _Coefficients, _Coefficients, _Coefficients, _Coefficients, _Coefficients]:
    """ROS34PW2 (Rang & Angermann 2005, Table 4.2) transformed: gamma, stage times alpha_i, a and c
    (row-wise strict lower triangles), m, and the error weights e (main minus embedded solution)."""
    g = 0.435866521508459
    alpha = np.array(
        [[0, 0, 0, 0], [0.87173304301691801, 0, 0, 0], [0.84457060015369423, -0.11299064236484185, 0, 0], [0, 0, 1, 0]]
    )
    gamma = np.array(
        [
            [g, 0, 0, 0],
            [-0.87173304301691801, g, 0, 0],
            [-0.90338057013044082, 0.054180672388095326, g, 0],
            [0.24212380706095346, -1.2232505839045147, 0.54526025533510214, g],
        ]
    )
    b = np.array([0.24212380706095346, -1.2232505839045147, 1.545260255335102, 0.435866521508459])
    b_embedded = np.array([0.37810903145819369, -0.096042292212423178, 0.5, 0.2179332607542295])
    inv = np.linalg.inv(gamma)
    a = alpha @ inv
    c = np.diag(1.0 / np.diag(gamma)) - inv
    low = [(i, j) for i in range(4) for j in range(i)]
    return (
        g,
        tuple(float(x) for x in alpha.sum(axis=1)),
        tuple(float(a[i, j]) for i, j in low),
        tuple(float(c[i, j]) for i, j in low),
        tuple(float(x) for x in b @ inv),
        tuple(float(x) for x in (b - b_embedded) @ inv),
    )


GAMMA, _ALPHA, _A, _C, _M, _E = _tableau()
_A21, _A31, _A32, _A41, _A42, _A43 = _A
_C21, _C31, _C32, _C41, _C42, _C43 = _C
_M1, _M2, _M3, _M4 = _M
_E1, _E2, _E3, _E4 = _E
_T2, _T3, _T4 = _ALPHA[1], _ALPHA[2], _ALPHA[3]

# Rows of the W step's work array.
_U1, _U2, _U3, _U4, _YT, _F, _Z = range(7)
NWORK = 7


class Workspace(NamedTuple):
    """Arrays of one descent's W-method (`workspace`)."""

    Jd: npt.NDArray[np.float64]  # dynamic Jacobian rows (ND, NY)
    GT: npt.NDArray[np.float64]  # the reduced solve G^T (NY - 2, ND)
    LU: npt.NDArray[np.float64]  # the 9x9 LU G is built from (ND, ND)
    piv: npt.NDArray[np.int64]  # its pivots (ND,)
    A: npt.NDArray[np.float64]  # per body the quaternion block (d I - S)^-1 (2, 4, 4)
    X: npt.NDArray[np.float64]  # per body (1/2) Xi(q) (2, 4, 3)
    work: npt.NDArray[np.float64]  # the stage work rows (NWORK, NY), also scratch between steps
    f0: npt.NDArray[np.float64]  # (NY,) f(t, y) at the step's start, from the caller
    ynew: npt.NDArray[np.float64]  # (NY,) output: the step's result
    err: npt.NDArray[np.float64]  # (NY,) output: its error estimate (main minus embedded solution)


@njit
def workspace(f0: npt.NDArray[np.float64], ynew: npt.NDArray[np.float64], err: npt.NDArray[np.float64]) -> Workspace:
    """A zeroed `Workspace` around the caller's rows f0, ynew and err (the integrator's own)."""
    return Workspace(
        np.zeros((ND, NY)),
        np.zeros((NY - 2, ND)),
        np.zeros((ND, ND)),
        np.zeros(ND, dtype=np.int64),
        np.zeros((2, 4, 4)),
        np.zeros((2, 4, 3)),
        np.zeros((NWORK, NY)),
        f0,
        ynew,
        err,
    )


@njit
def lu_factor(A: npt.NDArray[np.float64], piv: npt.NDArray[np.int64]) -> bool:
    """LU with partial pivoting in place (row swaps in piv, the reciprocal of U's diagonal stored on
    the diagonal); False if singular."""
    n = A.shape[0]
    for col in range(n):
        p = col
        best = abs(A[col, col])
        for r in range(col + 1, n):
            v = abs(A[r, col])
            if v > best:
                best = v
                p = r
        if not best > 1e-300:  # also NaN
            return False
        piv[col] = p
        if p != col:
            for c in range(n):
                tmp = A[col, c]
                A[col, c] = A[p, c]
                A[p, c] = tmp
        inv = 1.0 / A[col, col]
        A[col, col] = inv
        for r in range(col + 1, n):
            f = A[r, col] * inv
            A[r, col] = f
            if f != 0.0:
                for c in range(col + 1, n):
                    A[r, c] -= f * A[col, c]
    return True


@njit
def lu_solve(LU: npt.NDArray[np.float64], piv: npt.NDArray[np.int64], b: npt.NDArray[np.float64]) -> None:
    """Solve with `lu_factor`'s output; b (length n) overwritten by the solution."""
    n = LU.shape[0]
    for i in range(n):
        p = piv[i]
        if p != i:
            tmp = b[i]
            b[i] = b[p]
            b[p] = tmp
    for i in range(n):
        acc = b[i]
        for j in range(i):
            acc -= LU[i, j] * b[j]
        b[i] = acc
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= LU[i, j] * b[j]
        b[i] = acc * LU[i, i]


@njit
def dynamic_jacobian(t: float, y: npt.NDArray[np.float64], phase: Phase, ws: Workspace) -> bool:
    """Forward differences (from ws.f0 = f(t, y)) of the dynamic rows of df/dy into ws.Jd (ND, NY);
    False if an evaluation failed. Columns 0 and 1 stay zero: the motion does not depend on the
    horizontal position."""
    Jd = ws.Jd
    f0 = ws.f0
    ytmp = ws.work[_YT]
    ftmp = ws.work[_F]
    for i in range(NY):
        ytmp[i] = y[i]
    for r in range(ND):
        Jd[r, 0] = 0.0
        Jd[r, 1] = 0.0
    for j in range(2, NY):
        d = 1.5e-8 * max(abs(y[j]), 1.0)
        ytmp[j] = y[j] + d
        if not rhs(t, ytmp, phase, ftmp):
            return False
        ytmp[j] = y[j]
        inv = 1.0 / d
        for r in range(ND):
            Jd[r, j] = (ftmp[_DYN[r]] - f0[_DYN[r]]) * inv
    return True


@njit
def factorise(h: float, y: npt.NDArray[np.float64], ws: Workspace) -> bool:
    """Prepare solves with I / (h gamma) - W, W = exact kinematic rows at y + the dynamic rows ws.Jd;
    False if singular.

    Eliminating the altitude (u_alt = (r_alt + u_vup) / d) and both quaternions
    (u_q = A (r_q + X u_omega)) leaves M z = r_dyn + J_alt r_alt / d + sum_b J_qb A_b r_qb for the
    nine dynamic unknowns z, with M = d I - J_dyn - J_alt e_vup^T / d - sum_b J_qb A_b X_b on the
    rate columns. z is then one product, z = G r[2:], with G = M^-1 [J_alt / d, E_dyn, J_q A]
    arranged by state index: G^T is stored, so the solve runs along contiguous rows.
    """
    Jd, GT, LU, piv, A, X, work = ws[:7]
    zs = work[_Z, :ND]
    d = 1.0 / (h * GAMMA)
    for b in range(2):
        iq = _QUAT[b]
        iw = _RATE[b]
        qw, qx, qy, qz = y[iq], y[iq + 1], y[iq + 2], y[iq + 3]
        w0, w1, w2 = 0.5 * y[iw], 0.5 * y[iw + 1], 0.5 * y[iw + 2]
        # S = (1/2) Omega(omega): q_dot = S q; (d I - S)^-1 = (d I + S) / (d^2 + |omega / 2|^2).
        k = 1.0 / (d * d + w0 * w0 + w1 * w1 + w2 * w2)
        A[b, 0, 0] = d * k
        A[b, 0, 1] = -w0 * k
        A[b, 0, 2] = -w1 * k
        A[b, 0, 3] = -w2 * k
        A[b, 1, 0] = w0 * k
        A[b, 1, 1] = d * k
        A[b, 1, 2] = w2 * k
        A[b, 1, 3] = -w1 * k
        A[b, 2, 0] = w1 * k
        A[b, 2, 1] = -w2 * k
        A[b, 2, 2] = d * k
        A[b, 2, 3] = w0 * k
        A[b, 3, 0] = w2 * k
        A[b, 3, 1] = w1 * k
        A[b, 3, 2] = -w0 * k
        A[b, 3, 3] = d * k
        # X = (1/2) Xi(q): q_dot = X omega.
        X[b, 0, 0] = -0.5 * qx
        X[b, 0, 1] = -0.5 * qy
        X[b, 0, 2] = -0.5 * qz
        X[b, 1, 0] = 0.5 * qw
        X[b, 1, 1] = -0.5 * qz
        X[b, 1, 2] = 0.5 * qy
        X[b, 2, 0] = 0.5 * qz
        X[b, 2, 1] = 0.5 * qw
        X[b, 2, 2] = -0.5 * qx
        X[b, 3, 0] = -0.5 * qy
        X[b, 3, 1] = 0.5 * qx
        X[b, 3, 2] = 0.5 * qw
    # Right-hand-side map R (ND x (NY - 2)) into GT^T's place first: column j - 2 for state j.
    for r in range(ND):
        for j in range(NY - 2):
            GT[j, r] = 0.0
        GT[_ALT - 2, r] = Jd[r, _ALT] / d
        GT[_DYN[r] - 2, r] = 1.0
        for b in range(2):
            iq = _QUAT[b]
            for m in range(4):
                acc = 0.0
                for n in range(4):
                    acc += Jd[r, iq + n] * A[b, n, m]
                GT[iq + m - 2, r] = acc
    for r in range(ND):
        for c in range(ND):
            LU[r, c] = -Jd[r, _DYN[c]]
        LU[r, r] += d
        LU[r, 2] -= Jd[r, _ALT] / d
        for b in range(2):
            iq = _QUAT[b]
            for c in range(3):
                acc = 0.0
                for m in range(4):
                    acc += GT[iq + m - 2, r] * X[b, m, c]
                LU[r, 3 + 3 * b + c] -= acc
    if not lu_factor(LU, piv):
        return False
    for j in range(NY - 2):
        for r in range(ND):
            zs[r] = GT[j, r]
        lu_solve(LU, piv, zs)
        for r in range(ND):
            GT[j, r] = zs[r]
    return True


@njit
def solve(h: float, ws: Workspace, u: npt.NDArray[np.float64]) -> None:
    """u <- (I / (h gamma) - W)^-1 u with `factorise`'s output in ws (for the same h)."""
    GT = ws.GT
    A = ws.A
    X = ws.X
    zs = ws.work[_Z, :ND]
    d = 1.0 / (h * GAMMA)
    for r in range(ND):
        zs[r] = 0.0
    for j in range(NY - 2):
        uj = u[j + 2]
        for r in range(ND):
            zs[r] += GT[j, r] * uj
    for b in range(2):
        iq = _QUAT[b]
        z0 = zs[3 + 3 * b]
        z1 = zs[4 + 3 * b]
        z2 = zs[5 + 3 * b]
        r0 = u[iq] + X[b, 0, 0] * z0 + X[b, 0, 1] * z1 + X[b, 0, 2] * z2
        r1 = u[iq + 1] + X[b, 1, 0] * z0 + X[b, 1, 1] * z1 + X[b, 1, 2] * z2
        r2 = u[iq + 2] + X[b, 2, 0] * z0 + X[b, 2, 1] * z1 + X[b, 2, 2] * z2
        r3 = u[iq + 3] + X[b, 3, 0] * z0 + X[b, 3, 1] * z1 + X[b, 3, 2] * z2
        for m in range(4):
            u[iq + m] = A[b, m, 0] * r0 + A[b, m, 1] * r1 + A[b, m, 2] * r2 + A[b, m, 3] * r3
    for i in range(3):
        u[Y_HINGE_POSITION_M + i] = (u[Y_HINGE_POSITION_M + i] + zs[i]) / d
    for r in range(ND):
        u[_DYN[r]] = zs[r]


@njit
def w_matvec(
    y: npt.NDArray[np.float64], Jd: npt.NDArray[np.float64], v: npt.NDArray[np.float64], out: npt.NDArray[np.float64]
) -> None:
    """out = W v, W = exact kinematic rows at y + the dynamic rows Jd (for the power iteration)."""
    for i in range(3):
        out[Y_HINGE_POSITION_M + i] = v[Y_HINGE_VELOCITY_MPS + i]
    for b in range(2):
        iq = _QUAT[b]
        iw = _RATE[b]
        qw, qx, qy, qz = y[iq], y[iq + 1], y[iq + 2], y[iq + 3]
        w0, w1, w2 = y[iw], y[iw + 1], y[iw + 2]
        a0, a1, a2, a3 = v[iq], v[iq + 1], v[iq + 2], v[iq + 3]
        o0, o1, o2 = v[iw], v[iw + 1], v[iw + 2]
        out[iq] = 0.5 * (-w0 * a1 - w1 * a2 - w2 * a3 - qx * o0 - qy * o1 - qz * o2)
        out[iq + 1] = 0.5 * (w0 * a0 + w2 * a2 - w1 * a3 + qw * o0 - qz * o1 + qy * o2)
        out[iq + 2] = 0.5 * (w1 * a0 - w2 * a1 + w0 * a3 + qz * o0 + qw * o1 - qx * o2)
        out[iq + 3] = 0.5 * (w2 * a0 + w1 * a1 - w0 * a2 - qy * o0 + qx * o1 + qw * o2)
    for r in range(ND):
        acc = 0.0
        for j in range(NY):
            acc += Jd[r, j] * v[j]
        out[_DYN[r]] = acc


@njit
def spectral_radius(y: npt.NDArray[np.float64], ws: Workspace) -> float:
    """Modulus of W's dominant eigenvalue (1/s) by power iteration: the geometric mean growth over
    the last 8 of 24 products, which averages out the rotation of a complex pair."""
    Jd = ws.Jd
    v = ws.work[_YT]
    u = ws.work[_F]
    for i in range(NY):
        v[i] = 1.0 + 0.1 * i  # not orthogonal to anything in particular
    log_growth = 0.0
    for it in range(24):
        w_matvec(y, Jd, v, u)
        norm = 0.0
        for i in range(NY):
            norm += u[i] * u[i]
        norm = math.sqrt(norm)
        if not norm > 0.0:
            return 0.0
        for i in range(NY):
            v[i] = u[i] / norm
        if it >= 16:
            log_growth += math.log(norm)
    return math.exp(log_growth / 8.0)


@njit(inline="always")
def w_step(t: float, h: float, y: npt.NDArray[np.float64], ws: Workspace, phase: Phase) -> bool:
    """One ROS34PW2 step from (t, y) with ws.f0 = f(t, y), factorised for h: ws.ynew = y(t + h),
    ws.err the error estimate (main minus embedded). False if an evaluation failed."""
    f0 = ws.f0
    ynew = ws.ynew
    err = ws.err
    work = ws.work
    u1, u2, u3, u4, yt, f = work[_U1], work[_U2], work[_U3], work[_U4], work[_YT], work[_F]
    inv_h = 1.0 / h
    for i in range(NY):
        u1[i] = f0[i]
    solve(h, ws, u1)
    for i in range(NY):
        yt[i] = y[i] + _A21 * u1[i]
    ok = rhs(t + _T2 * h, yt, phase, f)
    for i in range(NY):
        u2[i] = f[i] + _C21 * inv_h * u1[i]
    solve(h, ws, u2)
    for i in range(NY):
        yt[i] = y[i] + _A31 * u1[i] + _A32 * u2[i]
    ok &= rhs(t + _T3 * h, yt, phase, f)
    for i in range(NY):
        u3[i] = f[i] + inv_h * (_C31 * u1[i] + _C32 * u2[i])
    solve(h, ws, u3)
    for i in range(NY):
        yt[i] = y[i] + _A41 * u1[i] + _A42 * u2[i] + _A43 * u3[i]
    ok &= rhs(t + _T4 * h, yt, phase, f)
    for i in range(NY):
        u4[i] = f[i] + inv_h * (_C41 * u1[i] + _C42 * u2[i] + _C43 * u3[i])
    solve(h, ws, u4)
    for i in range(NY):
        ynew[i] = y[i] + _M1 * u1[i] + _M2 * u2[i] + _M3 * u3[i] + _M4 * u4[i]
        err[i] = _E1 * u1[i] + _E2 * u2[i] + _E3 * u3[i] + _E4 * u4[i]
    return ok
