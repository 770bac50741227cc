"""Batch integrator: adaptive Dormand-Prince 5(4) with stage events and altitude crossings (numba).

One call integrates one descent from deployment to the ground, switching parachute stages at
their triggers and recording the crossing of every requested altitude by the capsule's centre of
mass (interpolated inside the step by cubic Hermite on position and velocity). `integrate_batch`
runs many descents in parallel threads (`numba.prange`), one trajectory per iteration.

Step-size choice: the error per step is held to rtol relative plus atol absolute (position atol_m,
velocity atol_m per second, attitude atol_m / 10 m per radian), with a step cap `max_step_s`. The
default (rtol 1e-6, atol 1 cm, cap 1 s) keeps the CE-5 landing point within 1 m of a run at
tolerances 1000 times tighter; bench/simulate.py measures that figure on every run.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import numpy.typing as npt

from app.engine.dynamics import (
    NY,
    P_ATOL_M,
    P_CAPSULE_CG_M,
    P_GROUND_M,
    P_MAX_STEP_S,
    P_MAX_TIME_S,
    P_RTOL,
    S_PACKED_MASS_KG,
    S_TRIGGER_KIND,
    S_TRIGGER_VALUE,
    capsule_com,
    rhs,
    stage_drag_area_m2,
)

STATUS_LANDED = 0
STATUS_DIVERGED = 1
STATUS_TIMEOUT = 2
STATUS_STEP_UNDERFLOW = 3
STATUS_SINGULAR = 4
STATUS_NAMES = ("landed", "diverged", "timeout", "step underflow", "singular mass matrix")

# Crossing record columns.
X_EAST = 0
X_NORTH = 1
X_TIME = 2
X_VEAST = 3
X_VNORTH = 4
X_VUP = 5
NX = 6

# Recorded history columns: time, stage index, drag area, then the state.
H_TIME = 0
H_STAGE = 1
H_CDS = 2
H_STATE = 3
NH = H_STATE + NY

_MAX_STEPS = 2_000_000

# Dormand-Prince 5(4) tableau.
_C2, _C3, _C4, _C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
_A21 = 1 / 5
_A31, _A32 = 3 / 40, 9 / 40
_A41, _A42, _A43 = 44 / 45, -56 / 15, 32 / 9
_A51, _A52, _A53, _A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
_A61, _A62, _A63, _A64, _A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
_B1, _B3, _B4, _B5, _B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
_E1, _E3, _E4, _E5, _E6, _E7 = (
    71 / 57600,
    -71 / 16695,
    71 / 1920,
    -17253 / 339200,
    22 / 525,
    -1 / 40,
)


@nb.njit(cache=True)
def _hermite(p0: float, d0: float, p1: float, d1: float, h: float, s: float) -> float:
    s2 = s * s
    s3 = s2 * s
    return (2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * h * d0 + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * h * d1


@nb.njit(cache=True)
def _crossing_fraction(z0: float, vz0: float, z1: float, vz1: float, h: float, level: float) -> float:
    """Fraction s in [0, 1] of the step at which the Hermite altitude passes `level` downwards."""
    lo = 0.0
    hi = 1.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if _hermite(z0, vz0, z1, vz1, h, mid) > level:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@nb.njit(cache=True)
def integrate_one(
    y0: npt.NDArray[np.float64],
    P: npt.NDArray[np.float64],
    stages: npt.NDArray[np.float64],
    wind_alt_m: npt.NDArray[np.float64],
    wind_east_mps: npt.NDArray[np.float64],
    wind_north_mps: npt.NDArray[np.float64],
    levels_m: npt.NDArray[np.float64],
    crossings: npt.NDArray[np.float64],
    history: npt.NDArray[np.float64],
) -> tuple[int, int, int, int]:
    """Integrate one descent.

    Parameters
    ----------
    y0 : initial state (NY,).
    P : scalar parameters (NP,).
    stages : stage table (n_stages, NS).
    wind_alt_m, wind_east_mps, wind_north_mps : nominal wind table.
    levels_m : altitudes (m) whose downward crossings are recorded.
    crossings : output (len(levels_m), NX), pre-filled with NaN by the caller.
    history : output (n_rows, NH) of accepted steps; pass a (0, NH) array to record nothing.

    Returns
    -------
    status, accepted steps, right-hand-side evaluations, history rows written.
    """
    y = y0.copy()
    ynew = np.empty(NY)
    ytmp = np.empty(NY)
    k1 = np.empty(NY)
    k2 = np.empty(NY)
    k3 = np.empty(NY)
    k4 = np.empty(NY)
    k5 = np.empty(NY)
    k6 = np.empty(NY)
    k7 = np.empty(NY)
    Cc = np.empty((3, 3))
    Cp = np.empty((3, 3))
    M = np.empty((9, 9))
    b = np.empty(9)
    scale = np.empty(NY)

    n_stages = stages.shape[0]
    n_levels = levels_m.size
    rtol = P[P_RTOL]
    atol_m = P[P_ATOL_M]
    max_step = P[P_MAX_STEP_S]
    t_max = P[P_MAX_TIME_S]
    ground = P[P_GROUND_M]
    lc = P[P_CAPSULE_CG_M]
    for i in range(NY):
        scale[i] = atol_m if i < 6 else atol_m * 0.1

    k = 0
    t_stage = 0.0
    packed = stages[0, S_PACKED_MASS_KG]
    t = 0.0
    h = min(0.01, max_step)
    n_steps = 0
    n_rhs = 1
    n_hist = 0
    # Error of the last accepted step, for the PI step controller (Gustafsson): at the stability
    # limit of the stiff canopy modes a plain controller oscillates and rejects many steps.
    err_prev = 1e-4
    if not rhs(t, y, P, stages[0], t_stage, packed, wind_alt_m, wind_east_mps, wind_north_mps, Cc, Cp, M, b, k1):
        return STATUS_SINGULAR, 0, n_rhs, 0
    com0 = capsule_com(y, lc)

    if history.shape[0] > 0:
        history[0, H_TIME] = t
        history[0, H_STAGE] = 0
        history[0, H_CDS] = 0.0
        history[0, H_STATE:] = y
        n_hist = 1

    while True:
        if t >= t_max:
            return STATUS_TIMEOUT, n_steps, n_rhs, n_hist
        if n_steps >= _MAX_STEPS or h < 1e-9:
            return STATUS_STEP_UNDERFLOW, n_steps, n_rhs, n_hist
        h = min(h, max_step, t_max - t + 1e-9)
        # Land exactly on a time trigger of the next stage.
        time_event = False
        if k + 1 < n_stages and stages[k + 1, S_TRIGGER_KIND] < 0.5:
            t_next = stages[k + 1, S_TRIGGER_VALUE]
            if t + h >= t_next:
                h = max(t_next - t, 1e-9)
                time_event = True
        st = stages[k]

        for i in range(NY):
            ytmp[i] = y[i] + h * _A21 * k1[i]
        ok = rhs(t + _C2 * h, ytmp, P, st, t_stage, packed, wind_alt_m, wind_east_mps, wind_north_mps, Cc, Cp, M, b, k2)
        for i in range(NY):
            ytmp[i] = y[i] + h * (_A31 * k1[i] + _A32 * k2[i])
        ok &= rhs(
            t + _C3 * h, ytmp, P, st, t_stage, packed, wind_alt_m, wind_east_mps, wind_north_mps, Cc, Cp, M, b, k3
        )
        for i in range(NY):
            ytmp[i] = y[i] + h * (_A41 * k1[i] + _A42 * k2[i] + _A43 * k3[i])
        ok &= rhs(
            t + _C4 * h, ytmp, P, st, t_stage, packed, wind_alt_m, wind_east_mps, wind_north_mps, Cc, Cp, M, b, k4
        )
        for i in range(NY):
            ytmp[i] = y[i] + h * (_A51 * k1[i] + _A52 * k2[i] + _A53 * k3[i] + _A54 * k4[i])
        ok &= rhs(
            t + _C5 * h, ytmp, P, st, t_stage, packed, wind_alt_m, wind_east_mps, wind_north_mps, Cc, Cp, M, b, k5
        )
        for i in range(NY):
            ytmp[i] = y[i] + h * (_A61 * k1[i] + _A62 * k2[i] + _A63 * k3[i] + _A64 * k4[i] + _A65 * k5[i])
        ok &= rhs(t + h, ytmp, P, st, t_stage, packed, wind_alt_m, wind_east_mps, wind_north_mps, Cc, Cp, M, b, k6)
        for i in range(NY):
            ynew[i] = y[i] + h * (_B1 * k1[i] + _B3 * k3[i] + _B4 * k4[i] + _B5 * k5[i] + _B6 * k6[i])
        ok &= rhs(t + h, ynew, P, st, t_stage, packed, wind_alt_m, wind_east_mps, wind_north_mps, Cc, Cp, M, b, k7)
        n_rhs += 6
        if not ok:
            return STATUS_SINGULAR, n_steps, n_rhs, n_hist

        acc = 0.0
        for i in range(NY):
            e = h * (_E1 * k1[i] + _E3 * k3[i] + _E4 * k4[i] + _E5 * k5[i] + _E6 * k6[i] + _E7 * k7[i])
            sc = scale[i] + rtol * max(abs(y[i]), abs(ynew[i]))
            acc += (e / sc) ** 2
        enorm = math.sqrt(acc / NY)
        if not math.isfinite(enorm):
            if h < 1e-6:
                return STATUS_DIVERGED, n_steps, n_rhs, n_hist
            h *= 0.1
            continue
        if enorm > 1.0:
            h *= max(0.2, 0.9 * enorm**-0.2)
            continue

        # Accepted: renormalise the quaternions (the exact flow keeps them unit).
        for base in (6, 13):
            qn = math.sqrt(ynew[base] ** 2 + ynew[base + 1] ** 2 + ynew[base + 2] ** 2 + ynew[base + 3] ** 2)
            for i in range(4):
                ynew[base + i] /= qn
        for i in range(10, 13):
            if abs(ynew[i]) > 1e3 or abs(ynew[i + 7]) > 1e3:
                return STATUS_DIVERGED, n_steps, n_rhs, n_hist

        com1 = capsule_com(ynew, lc)
        # Altitude trigger of the next stage inside this step: shorten the step to the crossing.
        if k + 1 < n_stages and stages[k + 1, S_TRIGGER_KIND] > 0.5:
            level = stages[k + 1, S_TRIGGER_VALUE]
            if com1[2] <= level < com0[2]:
                s = _crossing_fraction(com0[2], com0[5], com1[2], com1[5], h, level)
                if s * h > 1e-6 and s < 0.999999:
                    h = s * h
                    continue
                time_event = True

        # Record crossings of requested levels (and the ground) inside the step.
        for j in range(n_levels):
            lv = levels_m[j]
            if math.isnan(crossings[j, X_TIME]) and com1[2] <= lv < com0[2]:
                s = _crossing_fraction(com0[2], com0[5], com1[2], com1[5], h, lv)
                crossings[j, X_EAST] = _hermite(com0[0], com0[3], com1[0], com1[3], h, s)
                crossings[j, X_NORTH] = _hermite(com0[1], com0[4], com1[1], com1[4], h, s)
                crossings[j, X_TIME] = t + s * h
                crossings[j, X_VEAST] = com0[3] + s * (com1[3] - com0[3])
                crossings[j, X_VNORTH] = com0[4] + s * (com1[4] - com0[4])
                crossings[j, X_VUP] = com0[5] + s * (com1[5] - com0[5])

        t += h
        n_steps += 1
        for i in range(NY):
            y[i] = ynew[i]
            k1[i] = k7[i]
        landed = com1[2] <= ground
        com0 = com1

        if n_hist > 0 and n_hist < history.shape[0]:
            history[n_hist, H_TIME] = t
            history[n_hist, H_STAGE] = k
            history[n_hist, H_CDS] = stage_drag_area_m2(stages[k], t - t_stage)
            history[n_hist, H_STATE:] = y
            n_hist += 1

        if landed:
            return STATUS_LANDED, n_steps, n_rhs, n_hist

        if time_event and k + 1 < n_stages:
            # The next stage is attached; the previous one is released at this instant.
            k += 1
            t_stage = t
            packed = stages[k, S_PACKED_MASS_KG]
            if not rhs(
                t, y, P, stages[k], t_stage, packed, wind_alt_m, wind_east_mps, wind_north_mps, Cc, Cp, M, b, k1
            ):
                return STATUS_SINGULAR, n_steps, n_rhs, n_hist
            n_rhs += 1
            h = min(h, 0.01)

        e_now = max(enorm, 1e-10)
        fac = min(5.0, max(0.2, 0.9 * e_now**-0.14 * err_prev**0.08))
        err_prev = e_now
        h *= fac


@nb.njit(cache=True, parallel=True)
def integrate_batch(
    Y0: npt.NDArray[np.float64],
    P: npt.NDArray[np.float64],
    stages: npt.NDArray[np.float64],
    wind_alt_m: npt.NDArray[np.float64],
    wind_east_mps: npt.NDArray[np.float64],
    wind_north_mps: npt.NDArray[np.float64],
    levels_m: npt.NDArray[np.float64],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Integrate N descents in parallel.

    Parameters
    ----------
    Y0 : (N, NY) initial states. P : (N, NP) scalar parameters. stages : (N, n_stages, NS).
    wind_* : the nominal wind table shared by all rows. levels_m : (L,) altitudes to record.

    Returns
    -------
    crossings (N, L, NX) NaN where not crossed, status (N,), accepted steps (N,), rhs calls (N,).
    """
    n = Y0.shape[0]
    n_levels = levels_m.size
    crossings = np.full((n, n_levels, 6), np.nan)
    status = np.zeros(n, dtype=np.int64)
    steps = np.zeros(n, dtype=np.int64)
    calls = np.zeros(n, dtype=np.int64)
    for i in nb.prange(n):
        hist = np.empty((0, NH))
        s, st, nc, _ = integrate_one(
            Y0[i], P[i], stages[i], wind_alt_m, wind_east_mps, wind_north_mps, levels_m, crossings[i], hist
        )
        status[i] = s
        steps[i] = st
        calls[i] = nc
    return crossings, status, steps, calls
