"""Batch integrator: Dormand-Prince 5(4) through transients, a Rosenbrock-W method through steady
phases, stage events and altitude crossings (numba).

One call integrates one descent from its start (deployment, or any tracked state) to the ground,
switching parachute stages at their triggers and recording the crossing of every requested
altitude by the capsule's centre of mass (cubic Hermite dense output on its position and velocity
inside the step). `integrate_batch` runs many descents in parallel threads (`numba.prange`), one
trajectory per iteration; `integrate_serial` is the same loop without the thread pool.

Step-size choice: the error per step is held to rtol relative plus atol absolute (position atol_m,
velocity atol_m per second, attitude atol_m / 10 m per radian), with a step cap `max_step_s`.
Steps land exactly on stage triggers and on the corners of the attached canopy's drag-area ramp
(end of inflation, start and end of disreefing), where the right-hand side has a kink.

Two methods, one model. While a canopy's drag area is constant (reefed hold, fully open), an
explicit method's step is set not by accuracy but by the stability of the fastest modes: the
lightly damped swing of the capsule under the canopy (-0.34 +- 6.85i 1/s for CE-5 under the main)
holds Dormand-Prince at 0.35 s whatever the tolerance. Parked at that boundary it also carries a
spurious, undamped swing (+-0.016 rad/s in the capsule's rates in steady descent, where the
converged solution's has decayed to 1e-5 rad/s). There the integrator hands over to ROS34PW2
(`app.engine.rosenbrock`): linearly implicit and L-stable, so its step is set by the error alone.

The hand-over is decided by evidence, not by a model of the spectrum: a few explicit steps into a
constant-drag phase, and then at growing intervals, the integrator tries one W step of `_W_GAIN`
times the explicit step; if it passes the error test, the W-method takes over (and the step
counts). A failed trial at a parked explicit step (h rho >= _PARKED_HRHO, rho by power iteration
on the trial's Jacobian) holds the explicit step at 0.85 of it for 40 steps, which damps the
spurious swing so that the next trial meets the solution, not the artefact. The W-method's error
target is `_W_TOL` times the case's: its steps are long and the horizontal position is a neutral
integral, so its local errors add up where Dormand-Prince's, held far below its tolerance by
stability, never did. The Jacobian is refreshed every `_JAC_EVERY` accepted W steps or after a
rejection, and the factorised iteration matrix is reused while the step does not change. The
W-method hands back when its steps fall below `_W_GAIN` times the explicit step it replaced, at
the start of a drag-area ramp, and at every stage event (openings are fast transients).
"""

from __future__ import annotations

import math
import os
from typing import NamedTuple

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
    P_WIND_ROTATION_RAD,
    P_WIND_SCALE,
    S_DISREEF_S,
    S_INFLATION_S,
    S_PACKED_MASS_KG,
    S_REEFED_S,
    S_TRIGGER_KIND,
    S_TRIGGER_VALUE,
    Y_CAPSULE_QUATERNION,
    Y_CAPSULE_RATE_RADPS,
    Y_PARACHUTE_QUATERNION,
    Y_PARACHUTE_RATE_RADPS,
    Air,
    Phase,
    capsule_com,
    rhs,
    stage_drag_area_m2,
)
from app.engine.jit import njit
from app.engine.rosenbrock import dynamic_jacobian, factorise, spectral_radius, w_step, workspace
from app.engine.wind import NW, fill_wind_table

# OpenMP's threads wait for work by spinning by default. Between two batches that spin takes the
# core the calling thread needs for the next batch's preparation: on 2 cores, 8-row batches on two
# threads ran at 290 descents/s spinning and 940 waiting passively (one thread: 810). libgomp reads
# this when numba first starts its thread pool, so it is set here, before any batch, unless the
# user has set it; a process that starts the pool before importing the engine keeps the default.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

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

# Work counters per descent (`integrate_batch`'s last output), for profiles and benchmarks.
C_EXPLICIT_STEPS = 0  # accepted Dormand-Prince steps
C_W_STEPS = 1  # accepted Rosenbrock-W steps
C_REJECTED = 2  # rejected steps, both methods
C_JACOBIANS = 3
C_FACTORISATIONS = 4
C_SWITCHES = 5  # hand-overs to the W-method (successful trials)
C_CROSSINGS = 6  # altitude crossings located
C_TRIALS = 7  # trial W steps
NC = 8

_MAX_STEPS = 2_000_000
# A trial W step of _W_GAIN times the explicit step _TRIAL_FIRST explicit steps into a phase of
# constant drag area, then after intervals doubling with each failed trial (up to _TRIAL_MAX); the
# W-method hands back after _W_SLOW_STEPS accepted steps in a row shorter than _W_GAIN times the
# explicit step it replaced.
_W_GAIN = 2.0
_TRIAL_FIRST = 4
_TRIAL_MAX = 512
_W_SLOW_STEPS = 4
_JAC_EVERY = 25
# After a failed trial, explicit steps are held for _BACKOFF_STEPS steps at this fraction of the
# step they had reached, if that step sits at Dormand-Prince's stability boundary (h rho >=
# _PARKED_HRHO, rho the dominant eigenvalue's modulus by power iteration on the trial's Jacobian;
# the region ends between 2.4 on the imaginary axis and 3.3 on the real one). Parked there, the
# method carries a spurious undamped swing; 0.85 of the step damps it (|R| 0.935 per step for the
# CE-5 swing instead of 1.000: 15 times smaller in 40 steps), so the next trial meets the solution,
# not the artefact. At most _BACKOFFS times per phase.
_EXPLICIT_BACKOFF = 0.85
_BACKOFF_STEPS = 40
_PARKED_HRHO = 2.0
_BACKOFFS = 3
# The W-method's error target, as a fraction of the case's tolerance (see the module docstring).
_W_TOL = 0.3
# The W-method keeps its step (and so its factorisation) while the controller would change it by
# less than this factor upwards.
_W_HOLD = 1.25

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


# Rows of the per-descent work array.
_K1, _K2, _K3, _K4, _K5, _K6, _K7, _YTMP, _YNEW, _SCALE, _ERR = range(11)
_NWORK = 11


@njit
def _hermite(p0: float, d0: float, p1: float, d1: float, h: float, s: float) -> float:
    s2 = s * s
    s3 = s2 * s
    return (2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * h * d0 + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * h * d1


@njit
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


@njit
def _error_norm(w: npt.NDArray[np.float64], y: npt.NDArray[np.float64], rtol: float) -> float:
    """RMS of err / (scale + rtol max(|y|, |y_new|)) over the state (NaN if any term is)."""
    acc = 0.0
    for i in range(NY):
        sc = w[_SCALE, i] + rtol * max(abs(y[i]), abs(w[_YNEW, i]))
        e = w[_ERR, i] / sc
        acc += e * e
    return math.sqrt(acc / NY)


@njit(inline="always")
def _dopri5_step(t: float, h: float, y: npt.NDArray[np.float64], w: npt.NDArray[np.float64], phase: Phase) -> bool:
    """One Dormand-Prince step from (t, y) with w[_K1] = f(t, y): w[_YNEW] = y(t + h), w[_K7] its
    derivative, w[_ERR] the error estimate. False if an evaluation failed."""
    k1 = w[_K1]
    k2 = w[_K2]
    k3 = w[_K3]
    k4 = w[_K4]
    k5 = w[_K5]
    k6 = w[_K6]
    k7 = w[_K7]
    yt = w[_YTMP]
    yn = w[_YNEW]
    for i in range(NY):
        yt[i] = y[i] + h * _A21 * k1[i]
    ok = rhs(t + _C2 * h, yt, phase, k2)
    for i in range(NY):
        yt[i] = y[i] + h * (_A31 * k1[i] + _A32 * k2[i])
    ok &= rhs(t + _C3 * h, yt, phase, k3)
    for i in range(NY):
        yt[i] = y[i] + h * (_A41 * k1[i] + _A42 * k2[i] + _A43 * k3[i])
    ok &= rhs(t + _C4 * h, yt, phase, k4)
    for i in range(NY):
        yt[i] = y[i] + h * (_A51 * k1[i] + _A52 * k2[i] + _A53 * k3[i] + _A54 * k4[i])
    ok &= rhs(t + _C5 * h, yt, phase, k5)
    for i in range(NY):
        yt[i] = y[i] + h * (_A61 * k1[i] + _A62 * k2[i] + _A63 * k3[i] + _A64 * k4[i] + _A65 * k5[i])
    ok &= rhs(t + h, yt, phase, k6)
    for i in range(NY):
        yn[i] = y[i] + h * (_B1 * k1[i] + _B3 * k3[i] + _B4 * k4[i] + _B5 * k5[i] + _B6 * k6[i])
    ok &= rhs(t + h, yn, phase, k7)
    err = w[_ERR]
    for i in range(NY):
        err[i] = h * (_E1 * k1[i] + _E3 * k3[i] + _E4 * k4[i] + _E5 * k5[i] + _E6 * k6[i] + _E7 * k7[i])
    return ok


class Batch(NamedTuple):
    """What `integrate_batch` flies: N descents' start rows, parameters and stages, the air they share
    and the altitudes whose downward crossings are recorded. Flat, not nested: numba hands a parallel
    loop one level of tuple."""

    y0: npt.NDArray[np.float64]  # (N, NY) initial states
    t0: npt.NDArray[np.float64]  # (N,) their times since deployment, s (0 at deployment)
    stage0: npt.NDArray[np.int64]  # (N,) indices of the stages attached then
    stage_time0: npt.NDArray[np.float64]  # (N,) times those stages were triggered, s (ramps run from there)
    params: npt.NDArray[np.float64]  # (N, NP) scalar parameters
    stages: npt.NDArray[np.float64]  # (N, n_stages, NS) stage tables
    density_kg_m3: npt.NDArray[np.float64]  # density table (`atmosphere.DensityTable`), unscaled
    density_base_altitude_m: float  # altitude of its first value
    density_inv_step_per_m: float  # 1 / its grid step
    wind_altitude_m: npt.NDArray[np.float64]  # nominal wind profile, rotated and scaled per row (`_air`)
    wind_east_mps: npt.NDArray[np.float64]
    wind_north_mps: npt.NDArray[np.float64]
    levels_m: npt.NDArray[np.float64]  # (L,) altitudes, m


@njit
def _air(batch: Batch, P: npt.NDArray[np.float64]) -> Air:
    """The batch's air as one descent with parameters P flies through it (its wind rotated and scaled)."""
    W = np.empty((NW, batch.wind_altitude_m.size))
    rotation = P[P_WIND_ROTATION_RAD]
    fill_wind_table(batch.wind_altitude_m, batch.wind_east_mps, batch.wind_north_mps, rotation, P[P_WIND_SCALE], W)
    return Air(batch.density_kg_m3, batch.density_base_altitude_m, batch.density_inv_step_per_m, W)


@njit
def _record(
    history: npt.NDArray[np.float64], row: int, t: float, k: int, phase: Phase, y: npt.NDArray[np.float64]
) -> None:
    """History row `row`: time, stage index, drag area, state."""
    history[row, H_TIME] = t
    history[row, H_STAGE] = k
    history[row, H_CDS] = stage_drag_area_m2(phase.stage, t - phase.t_stage)
    history[row, H_STATE:] = y


Outputs = tuple[
    npt.NDArray[np.float64], npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64]
]


@njit
def outputs(batch: Batch) -> Outputs:
    """The batch's output arrays: crossings (N, L, NX) NaN where not crossed, status (N,), accepted
    steps (N,), rhs calls (N,), work counters (N, NC)."""
    n = batch.y0.shape[0]
    return (
        np.full((n, batch.levels_m.size, NX), np.nan),
        np.zeros(n, dtype=np.int64),
        np.zeros(n, dtype=np.int64),
        np.zeros(n, dtype=np.int64),
        np.zeros((n, NC), dtype=np.int64),
    )


@njit
def integrate_one(batch: Batch, row: int, out: Outputs, history: npt.NDArray[np.float64]) -> int:
    """Integrate one descent of a batch into its row of `out` (`outputs`: crossings, pre-filled with
    NaN, status, accepted steps, right-hand-side evaluations, work counters added to); history gets
    one row (NH) per accepted step, up to its length (pass a (0, NH) array to record nothing).
    Returns the history rows written."""
    status, steps, calls = out[1:4]
    status[row], steps[row], calls[row], n_hist = _fly(batch, row, out, history)
    return n_hist


@njit
def _fly(batch: Batch, row: int, out: Outputs, history: npt.NDArray[np.float64]) -> tuple[int, int, int, int]:
    """`integrate_one` but for the status, accepted steps, right-hand-side evaluations and history
    rows written, which it returns."""
    crossings = out[0][row]
    counters = out[4][row]
    P = batch.params[row]
    stages = batch.stages[row]
    levels_m = batch.levels_m
    y = batch.y0[row].copy()
    w = np.empty((_NWORK, NY))
    ws = workspace(w[_K1], w[_YNEW], w[_ERR])
    air = _air(batch, P)
    k1 = w[_K1]

    n_stages = stages.shape[0]
    n_levels = levels_m.size
    rtol, atol_m, max_step = P[P_RTOL], P[P_ATOL_M], P[P_MAX_STEP_S]
    t_max, ground, lc = P[P_MAX_TIME_S], P[P_GROUND_M], P[P_CAPSULE_CG_M]
    for i in range(NY):
        w[_SCALE, i] = atol_m if i < 6 else atol_m * 0.1

    k = batch.stage0[row]
    phase = Phase(P, stages[k], batch.stage_time0[row], stages[k, S_PACKED_MASS_KG], air)
    t = batch.t0[row]
    h = min(0.01, max_step)
    n_steps = 0
    n_rhs = 1
    n_hist = 0
    # Error of the last accepted step, for the PI step controller (Gustafsson): at the stability
    # limit of the stiff canopy modes a plain controller oscillates and rejects many steps.
    err_prev = 1e-4
    implicit = False  # the W-method is stepping
    trial_every = _TRIAL_FIRST
    since_trial = 0  # explicit steps since the last trial (or stage event)
    h_explicit = 0.0  # explicit step when the W-method took over (the step it has to beat)
    h_cap = math.inf  # cap on explicit steps after a failed trial
    cap_left = 0  # explicit steps the cap still holds
    n_backoff = 0  # back-offs in this phase
    n_slow = 0  # consecutive W steps that did not beat the explicit one by _W_GAIN
    jac_age = _JAC_EVERY  # accepted W steps since the Jacobian
    jac_fresh = False  # Jacobian taken at the current point
    h_lu = -1.0  # step the factorisation is for (negative: none)
    rejected_last = False
    if not rhs(t, y, phase, k1):
        return STATUS_SINGULAR, 0, n_rhs, 0
    com0 = capsule_com(y, lc)

    if history.shape[0] > 0:
        _record(history, 0, t, k, phase, y)
        n_hist = 1

    while True:
        if t >= t_max:
            return STATUS_TIMEOUT, n_steps, n_rhs, n_hist
        if n_steps >= _MAX_STEPS or h < 1e-9:
            return STATUS_STEP_UNDERFLOW, n_steps, n_rhs, n_hist
        h = min(h, max_step, t_max - t + 1e-9)
        if not implicit:
            h = min(h, h_cap)
        t_next = math.inf
        if k + 1 < n_stages and stages[k + 1, S_TRIGGER_KIND] < 0.5:
            t_next = stages[k + 1, S_TRIGGER_VALUE]
        corner, hold = _drag_area_phase(phase.stage, t - phase.t_stage)
        t_corner = phase.t_stage + corner
        if implicit and not hold:
            implicit = False  # a drag-area ramp begins: the explicit method follows it
            h = min(h, h_explicit)
        trial = (
            not implicit
            and hold
            and since_trial >= trial_every
            and max_step >= _W_GAIN * h
            and t + _W_GAIN * h < min(t_next, t_max, t_corner)
        )
        if trial:
            # One W step of _W_GAIN h from here: if it passes the error test, the W-method takes over.
            counters[C_TRIALS] += 1
            since_trial = 0
            h_explicit = h
            h = _W_GAIN * h
            jac_age = _JAC_EVERY
        # Land exactly on a time trigger of the next stage, and on the corners of the drag-area ramp
        # (where the right-hand side has a kink, and the method may change).
        time_event = False
        corner_event = False
        if t + h >= t_next:
            h = max(t_next - t, 1e-9)
            time_event = True
        elif t + h >= t_corner:
            h = max(t_corner - t, 1e-9)
            corner_event = True

        if implicit or trial:
            if rejected_last and not jac_fresh:
                jac_age = _JAC_EVERY  # a stale Jacobian may be why: take a new one
            if jac_age >= _JAC_EVERY:
                if not dynamic_jacobian(t, y, phase, ws):
                    return STATUS_SINGULAR, n_steps, n_rhs, n_hist
                n_rhs += NY - 2
                counters[C_JACOBIANS] += 1
                jac_age = 0
                jac_fresh = True
                h_lu = -1.0
            if h != h_lu:
                counters[C_FACTORISATIONS] += 1
                if not factorise(h, y, ws):
                    # I / (h gamma) - J singular (not seen in practice): step explicitly instead.
                    implicit = False
                    h_lu = -1.0
                    h = min(h, h_explicit)
                    trial_every = min(2 * trial_every, _TRIAL_MAX)
                    continue
                h_lu = h
            ok = w_step(t, h, y, ws, phase)
            n_rhs += 3
        else:
            ok = _dopri5_step(t, h, y, w, phase)
            n_rhs += 6
        if not ok:
            return STATUS_SINGULAR, n_steps, n_rhs, n_hist

        enorm = _error_norm(w, y, rtol)
        if implicit or trial:
            enorm *= 1.0 / _W_TOL
        if trial:
            if not enorm <= 1.0:
                # The W-method cannot take the longer step here: carry on explicitly, try later.
                h = h_explicit
                h_cap = math.inf
                cap_left = 0
                if n_backoff < _BACKOFFS and h * spectral_radius(y, ws) >= _PARKED_HRHO:
                    n_backoff += 1
                    h_cap = _EXPLICIT_BACKOFF * h
                    cap_left = _BACKOFF_STEPS
                    trial_every = _BACKOFF_STEPS
                else:
                    trial_every = min(2 * trial_every, _TRIAL_MAX)
                continue
            implicit = True
            n_slow = 0
            counters[C_SWITCHES] += 1
        if not math.isfinite(enorm):
            if h < 1e-6:
                return STATUS_DIVERGED, n_steps, n_rhs, n_hist
            h *= 0.1
            rejected_last = True
            counters[C_REJECTED] += 1
            continue
        if enorm > 1.0:
            if implicit:
                h *= max(0.2, 0.9 * enorm ** (-1.0 / 3.0))
            else:
                h *= max(0.2, 0.9 * enorm**-0.2)
            rejected_last = True
            counters[C_REJECTED] += 1
            continue

        ynew = w[_YNEW]
        # Accepted: renormalise the quaternions (the exact flow keeps them unit).
        for base in (Y_CAPSULE_QUATERNION, Y_PARACHUTE_QUATERNION):
            qn = math.sqrt(ynew[base] ** 2 + ynew[base + 1] ** 2 + ynew[base + 2] ** 2 + ynew[base + 3] ** 2)
            for i in range(4):
                ynew[base + i] /= qn
        for i in range(3):
            if abs(ynew[Y_CAPSULE_RATE_RADPS + i]) > 1e3 or abs(ynew[Y_PARACHUTE_RATE_RADPS + i]) > 1e3:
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
                counters[C_CROSSINGS] += 1

        t += h
        n_steps += 1
        for i in range(NY):
            y[i] = ynew[i]
        if implicit:
            # The W-method has no first-same-as-last stage: evaluate at the new point.
            if not rhs(t, y, phase, k1):
                return STATUS_SINGULAR, n_steps, n_rhs, n_hist
            n_rhs += 1
            counters[C_W_STEPS] += 1
            jac_age += 1
            jac_fresh = False
        else:
            for i in range(NY):
                k1[i] = w[_K7, i]
            counters[C_EXPLICIT_STEPS] += 1
            since_trial += 1
            if cap_left > 0:
                cap_left -= 1
                if cap_left == 0:
                    h_cap = math.inf
        rejected_last = False
        landed = com1[2] <= ground
        com0 = com1

        if n_hist > 0 and n_hist < history.shape[0]:
            _record(history, n_hist, t, k, phase, y)
            n_hist += 1

        if landed:
            return STATUS_LANDED, n_steps, n_rhs, n_hist
        if corner_event:
            since_trial = 0
            trial_every = _TRIAL_FIRST
            h_cap = math.inf
            cap_left = 0
            n_backoff = 0

        if time_event and k + 1 < n_stages:
            # The next stage is attached; the previous one is released at this instant.
            k += 1
            phase = Phase(P, stages[k], t, stages[k, S_PACKED_MASS_KG], air)
            if not rhs(t, y, phase, k1):
                return STATUS_SINGULAR, n_steps, n_rhs, n_hist
            n_rhs += 1
            h = min(h, 0.01)
            # A canopy opening is a fast transient: the explicit method follows it.
            implicit = False
            since_trial = 0
            trial_every = _TRIAL_FIRST
            h_cap = math.inf
            cap_left = 0
            n_backoff = 0

        e_now = max(enorm, 1e-10)
        if implicit:
            fac = min(5.0, max(0.2, 0.9 * e_now ** (-1.0 / 3.0)))
            if 1.0 <= fac < _W_HOLD:
                fac = 1.0  # keep the factorisation
            n_slow = n_slow + 1 if h < _W_GAIN * h_explicit else 0
            h *= fac
            if n_slow >= _W_SLOW_STEPS:
                implicit = False
                h = min(h, h_explicit)
        else:
            fac = min(5.0, max(0.2, 0.9 * e_now**-0.14 * err_prev**0.08))
            err_prev = e_now
            h *= fac


@njit
def _drag_area_phase(stage: npt.NDArray[np.float64], since_trigger_s: float) -> tuple[float, bool]:
    """Next corner of a stage's drag-area ramp after `since_trigger_s` (s since the trigger; inf if
    none), and whether the drag area is constant now (reefed hold or fully open)."""
    tau = since_trigger_s + 1e-9  # a step that landed on a corner is past it
    c1 = stage[S_INFLATION_S]
    c2 = c1 + stage[S_REEFED_S]
    c3 = c2 + stage[S_DISREEF_S]
    if tau < c1:
        return c1, False
    if tau < c2:
        return c2, True
    if tau < c3:
        return c3, False
    return math.inf, True


@njit(parallel=True)
def integrate_batch(batch: Batch) -> Outputs:
    """Integrate N descents in parallel (call it with `numba.set_parallel_chunksize(1)`: rows one at a
    time, see `simulation._integrate`); returns `outputs`' arrays, filled."""
    out = outputs(batch)
    for i in nb.prange(batch.y0.shape[0]):
        integrate_one(batch, i, out, np.empty((0, NH)))
    return out


@njit
def integrate_serial(batch: Batch) -> Outputs:
    """`integrate_batch` on the calling thread (no thread-pool wake-up): for one or two rows."""
    out = outputs(batch)
    for i in range(batch.y0.shape[0]):
        integrate_one(batch, i, out, np.empty((0, NH)))
    return out
