"""The public simulation entry points: one trajectory with its history, or a batch of crossings.

Descents start at deployment (the case's `deployment`), or from any state: a `StartState`
(a tracked capsule during the descent, issue 14).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np
import numpy.typing as npt

from app.engine.case import Case, CaseError
from app.engine.dynamics import (
    NY,
    P_CAPSULE_CG_M,
    Y_CAPSULE_QUATERNION,
    Y_PARACHUTE_QUATERNION,
    capsule_com,
)
from app.engine.geo import enu_to_lonlat
from app.engine.integrate import (
    H_CDS,
    H_STAGE,
    H_STATE,
    H_TIME,
    NH,
    STATUS_LANDED,
    STATUS_NAMES,
    X_EAST,
    X_NORTH,
    X_TIME,
    X_VEAST,
    X_VNORTH,
    X_VUP,
    Batch,
    Outputs,
    integrate_batch,
    integrate_one,
    integrate_serial,
    outputs,
)
from app.engine.uncertainty import CoreInputs, core_inputs, deviation_matrix

FloatArray = npt.NDArray[np.float64]

_HISTORY_ROWS = 200_000


@dataclass(frozen=True)
class StartState:
    """A descent's start other than deployment: a state during the flight (e.g. a tracked one).

    Attributes
    ----------
    state : (NY,) one state for every row, or (N, NY) one per row, in the layout of
        `app.engine.dynamics` (`Y_*`); build it with `app.engine.dynamics.state_vector` from the
        capsule's centre-of-mass position and velocity, both attitudes and both body rates.
    time_s : time since deployment at that state, s (scalar, or (N,)).
    stage : index into `case.stages` of the canopy attached at that time (scalar, or (N,)).
    stage_time_s : time since deployment at which that stage was triggered, s (scalar, or (N,)):
        its drag-area ramp (inflation, reefing, disreefing) continues from there.

    With a start, the deployment's uncertain parameters (deployment altitude, speed, flight-path
    angle, heading, east offset) no longer apply: their columns of U are ignored. The others
    (wind, density, drag area, mass) do, and later stages still trigger as the case says.
    """

    state: FloatArray
    time_s: float | FloatArray = 0.0
    stage: int | npt.NDArray[np.int64] = 0
    stage_time_s: float | FloatArray = 0.0

    def rows(self, case: Case, n: int) -> tuple[FloatArray, FloatArray, npt.NDArray[np.int64], FloatArray]:
        """Per-row (Y0, T0, K0, TS0) for n rows; CaseError naming `start.*` for a state that cannot fly."""
        y = np.asarray(self.state, dtype=np.float64)
        if y.ndim not in (1, 2) or y.shape[-1] != NY or (y.ndim == 2 and y.shape[0] not in (1, n)):
            raise CaseError("start.state", f"must have shape ({NY},) or ({n}, {NY}), got {y.shape}")
        if not np.all(np.isfinite(y)):
            raise CaseError("start.state", "must be finite")
        y0 = np.array(np.broadcast_to(y, (n, NY)))
        for name, base in (("capsule", Y_CAPSULE_QUATERNION), ("parachute", Y_PARACHUTE_QUATERNION)):
            norm = np.linalg.norm(y0[:, base : base + 4], axis=1)
            if np.any(norm < 1e-12):
                raise CaseError("start.state", f"the {name} quaternion must not be zero")
            y0[:, base : base + 4] /= norm[:, None]

        def per_row(value: object, name: str, dtype: type) -> npt.NDArray[np.generic]:
            arr: npt.NDArray[np.generic] = np.asarray(value, dtype=dtype)
            if arr.ndim > 1 or (arr.ndim == 1 and arr.shape[0] not in (1, n)):
                raise CaseError(f"start.{name}", f"must be a number or {n} numbers")
            if not np.all(np.isfinite(arr)):
                raise CaseError(f"start.{name}", "must be finite")
            return np.array(np.broadcast_to(arr, (n,)), dtype=dtype)

        t0 = per_row(self.time_s, "time_s", np.float64).astype(np.float64)
        k0 = per_row(self.stage, "stage", np.int64).astype(np.int64)
        ts0 = per_row(self.stage_time_s, "stage_time_s", np.float64).astype(np.float64)
        n_stages = len(case.stages)
        if np.any(k0 < 0) or np.any(k0 >= n_stages):
            raise CaseError("start.stage", f"must be a stage index 0..{n_stages - 1}")
        if np.any(ts0 > t0):
            raise CaseError("start.stage_time_s", "must not be after start.time_s")
        if np.any(t0 >= case.integrator.max_time_s):
            raise CaseError("start.time_s", f"must be before integrator.max_time_s ({case.integrator.max_time_s:g} s)")
        lc = case.capsule.cg_from_hinge_m
        for i in range(n):
            k = int(k0[i])
            if k + 1 >= n_stages:
                continue
            trig = case.stages[k + 1].trigger
            if trig.kind == "time" and trig.value < t0[i]:
                raise CaseError("start.stage", f"stage {k + 1} triggers at {trig.value:g} s, before start.time_s")
            if trig.kind != "time" and capsule_com(y0[i], lc)[2] <= trig.value:
                raise CaseError("start.stage", f"stage {k + 1} triggers at {trig.value:g} m, above the start state")
        return y0, t0, k0, ts0


@dataclass(frozen=True)
class Trajectory:
    """Time histories of one descent. Positions are the capsule centre of mass in the local frame.

    Attributes
    ----------
    time_s : (T,) times since deployment, s (the accepted integration steps).
    state : (T, 20) full state (see `app.engine.dynamics`).
    stage : (T,) index of the attached parachute stage.
    drag_area_m2 : (T,) drag area of the attached stage, m^2.
    east_m, north_m, altitude_m : (T,) capsule centre-of-mass position, m (altitude above sea level).
    v_east_mps, v_north_mps, v_up_mps : (T,) capsule centre-of-mass velocity, m/s.
    lon_deg, lat_deg : (T,) WGS84 position.
    status : "landed", or why the run stopped.
    """

    time_s: FloatArray
    state: FloatArray
    stage: npt.NDArray[np.int64]
    drag_area_m2: FloatArray
    east_m: FloatArray
    north_m: FloatArray
    altitude_m: FloatArray
    v_east_mps: FloatArray
    v_north_mps: FloatArray
    v_up_mps: FloatArray
    lon_deg: FloatArray
    lat_deg: FloatArray
    status: str
    steps: int
    rhs_evaluations: int
    landing: dict[str, float] = field(default_factory=dict)
    start_stage_time_s: float = 0.0
    """Trigger time of the stage attached at the first row, s (0 for a run from deployment)."""

    def start_state(self, index: int) -> StartState:
        """The `StartState` of row `index` (an accepted step): a run started there continues this one."""
        i = int(index) % self.time_s.size
        k = int(self.stage[i])
        earlier = np.nonzero(self.stage[:i] < k)[0]
        # The integrator lands a step on every trigger and switches stage after recording it, so
        # the trigger time is that of the last row still on the previous stage.
        stage_time = float(self.time_s[earlier[-1]]) if earlier.size else self.start_stage_time_s
        return StartState(state=self.state[i].copy(), time_s=float(self.time_s[i]), stage=k, stage_time_s=stage_time)

    @property
    def speed_mps(self) -> FloatArray:
        """Capsule speed over ground and vertical, m/s."""
        return np.sqrt(self.v_east_mps**2 + self.v_north_mps**2 + self.v_up_mps**2)

    @property
    def landed(self) -> bool:
        """True when the run reached the ground."""
        return self.status == "landed"

    @property
    def landing_east_m(self) -> float:
        """Landing point east of the origin, m (interpolated to the ground altitude)."""
        return self.landing.get("east_m", math.nan)

    @property
    def landing_north_m(self) -> float:
        """Landing point north of the origin, m."""
        return self.landing.get("north_m", math.nan)

    @property
    def descent_time_s(self) -> float:
        """Time from deployment to touchdown, s."""
        return self.landing.get("time_s", math.nan)

    def at_altitude(self, altitude_m: float) -> dict[str, float]:
        """State at the first downward crossing of an altitude (linear interpolation between steps)."""
        alt = self.altitude_m
        idx = np.nonzero((alt[:-1] > altitude_m) & (alt[1:] <= altitude_m))[0]
        if idx.size == 0:
            raise CaseError("altitude_m", f"{altitude_m:g} m is not crossed by this trajectory")
        i = int(idx[0])
        f = (alt[i] - altitude_m) / (alt[i] - alt[i + 1])

        def lerp(a: FloatArray) -> float:
            return float(a[i] + f * (a[i + 1] - a[i]))

        return {
            "altitude_m": altitude_m,
            "time_s": lerp(self.time_s),
            "east_m": lerp(self.east_m),
            "north_m": lerp(self.north_m),
            "v_east_mps": lerp(self.v_east_mps),
            "v_north_mps": lerp(self.v_north_mps),
            "v_up_mps": lerp(self.v_up_mps),
            "speed_mps": lerp(self.speed_mps),
        }


@dataclass(frozen=True)
class BatchResult:
    """Crossings of a batch of descents. Arrays are (N, L) for N rows and L altitudes; NaN = not crossed.

    `failed` marks rows that did not reach the ground (diverged, timed out, ...): their crossings
    above the failure are kept but they must not be used as landing points.
    """

    altitudes_m: FloatArray
    east_m: FloatArray
    north_m: FloatArray
    time_s: FloatArray
    v_east_mps: FloatArray
    v_north_mps: FloatArray
    v_up_mps: FloatArray
    status: npt.NDArray[np.int64]
    steps: npt.NDArray[np.int64]
    rhs_evaluations: npt.NDArray[np.int64]

    @property
    def failed(self) -> npt.NDArray[np.bool_]:
        """(N,) True where the run did not land."""
        return np.asarray(self.status != STATUS_LANDED)

    @property
    def n_failed(self) -> int:
        """Number of rows that did not land."""
        return int(np.count_nonzero(self.failed))

    def failure_counts(self) -> dict[str, int]:
        """Number of rows per failure reason."""
        out: dict[str, int] = {}
        for code in np.unique(self.status):
            if code != STATUS_LANDED:
                out[STATUS_NAMES[int(code)]] = int(np.count_nonzero(self.status == code))
        return out


def check_altitudes(
    case: Case, altitudes_m: npt.ArrayLike, field_name: str = "altitudes_m", *, below_deployment: bool = True
) -> FloatArray:
    """Validate requested altitudes: finite, within [ground, deployment]; returns a float array.

    With `below_deployment` False (descents from a `StartState`) only the ground bound applies:
    a level above the start is simply never crossed (NaN).
    """
    alts = np.atleast_1d(np.asarray(altitudes_m, dtype=np.float64))
    if alts.ndim != 1 or alts.size == 0:
        raise CaseError(field_name, "must be a non-empty list of altitudes in metres")
    for i, a in enumerate(alts):
        if not np.isfinite(a):
            raise CaseError(f"{field_name}[{i}]", "must be finite")
        if a < case.ground_altitude_m:
            raise CaseError(f"{field_name}[{i}]", f"{a:g} m is below the ground ({case.ground_altitude_m:g} m)")
        if below_deployment and a >= case.deployment.altitude_m:
            raise CaseError(
                f"{field_name}[{i}]", f"{a:g} m is not below the deployment altitude ({case.deployment.altitude_m:g} m)"
            )
    return alts


def _batch(
    inputs: CoreInputs, levels: FloatArray, start: tuple[FloatArray, FloatArray, npt.NDArray[np.int64], FloatArray]
) -> Batch:
    rho = inputs.density
    wind = (inputs.wind_altitude_m, inputs.wind_east_mps, inputs.wind_north_mps)
    return Batch(
        *start, inputs.params, inputs.stages, rho.density_kg_m3, rho.base_altitude_m, 1.0 / rho.step_m, *wind, levels
    )


def _integrate(
    inputs: CoreInputs, levels: FloatArray, start: tuple[FloatArray, FloatArray, npt.NDArray[np.int64], FloatArray]
) -> Outputs:
    # One row gains nothing from the thread pool but its wake-up.
    serial = start[0].shape[0] == 1 or numba.get_num_threads() == 1
    run = integrate_serial if serial else integrate_batch
    # Rows one at a time, not one block per thread: a descent costs milliseconds, and a thread that is
    # held up (another process on its core, a long descent) must not leave the others waiting. Set
    # here: inside the compiled function it would stop numba caching it.
    previous = numba.set_parallel_chunksize(1)
    try:
        return run(_batch(inputs, levels, start))
    finally:
        numba.set_parallel_chunksize(previous)


def _start_rows(
    case: Case, inputs: CoreInputs, start: StartState | None
) -> tuple[FloatArray, FloatArray, npt.NDArray[np.int64], FloatArray]:
    n = inputs.y0.shape[0]
    if start is None:
        return inputs.y0, np.zeros(n), np.zeros(n, dtype=np.int64), np.zeros(n)
    return start.rows(case, n)


def simulate_batch(
    case: Case, U: npt.ArrayLike | None, altitudes_m: npt.ArrayLike, *, start: StartState | None = None
) -> BatchResult:
    """Simulate N descents in parallel and record where each crosses each altitude.

    Parameters
    ----------
    case : the Case.
    U : (N, k) deviations from the base values, in the order and units of `case.uncertainty`
        (nominal = zeros); None for one nominal run (or, with a per-row `start`, N nominal rows).
    altitudes_m : (L,) altitudes above sea level, m; the ground altitude is a valid entry (landing).
    start : where the descents start (`StartState`: one state or one per row); None = deployment.

    Returns
    -------
    BatchResult with (N, L) east_m, north_m, time_s, velocities; NaN where an altitude is not crossed.
    A row whose run diverged or met a singular mass matrix is `failed`, never a landing.
    """
    inputs, levels, rows = prepare_batch(case, U, altitudes_m, start)
    return batch_result(levels, _integrate(inputs, levels, rows))


def prepare_batch(
    case: Case, U: npt.ArrayLike | None, altitudes_m: npt.ArrayLike, start: StartState | None = None
) -> tuple[CoreInputs, FloatArray, tuple[FloatArray, FloatArray, npt.NDArray[np.int64], FloatArray]]:
    """`simulate_batch`'s checks and arrays before integration: core inputs, levels, start rows."""
    levels = check_altitudes(case, altitudes_m, below_deployment=start is None)
    n_start = np.asarray(start.state).shape[0] if start is not None and np.ndim(start.state) == 2 else None
    Uarr = deviation_matrix(case, U, n_start)
    inputs = core_inputs(case, Uarr)
    return inputs, levels, _start_rows(case, inputs, start)


def batch_result(levels: FloatArray, out: Outputs) -> BatchResult:
    """The integrator's output arrays as a `BatchResult` (views, no copies)."""
    crossings, status, steps, calls, _ = out
    return BatchResult(
        altitudes_m=levels,
        east_m=crossings[:, :, X_EAST],
        north_m=crossings[:, :, X_NORTH],
        time_s=crossings[:, :, X_TIME],
        v_east_mps=crossings[:, :, X_VEAST],
        v_north_mps=crossings[:, :, X_VNORTH],
        v_up_mps=crossings[:, :, X_VUP],
        status=status,
        steps=steps,
        rhs_evaluations=calls,
    )


def simulate(case: Case, u: npt.ArrayLike | None = None, *, start: StartState | None = None) -> Trajectory:
    """Simulate one descent and return its full time history (one row per accepted step).

    Parameters
    ----------
    case : the Case.
    u : (k,) deviations from the base values (None = nominal).
    start : where the descent starts (`StartState` with one state); None = deployment.
    """
    Uarr = deviation_matrix(case, None if u is None else np.atleast_1d(np.asarray(u, dtype=np.float64)))
    if Uarr.shape[0] != 1:
        raise CaseError("u", "simulate takes one deviation vector; use simulate_batch for many")
    inputs = core_inputs(case, Uarr)
    rows0 = _start_rows(case, inputs, start)
    levels = np.array([case.ground_altitude_m])
    history = np.empty((_HISTORY_ROWS, NH))
    batch = _batch(inputs, levels, rows0)
    out = outputs(batch)
    rows = integrate_one(batch, 0, out, history)
    crossings = out[0][0]
    status, steps, calls = (int(a[0]) for a in out[1:4])
    hist = history[:rows].copy()
    state = hist[:, H_STATE : H_STATE + NY]
    lc = float(inputs.params[0, P_CAPSULE_CG_M])
    com = np.array([capsule_com(row, lc) for row in state]).reshape(-1, 6)
    lon, lat = enu_to_lonlat(case, com[:, 0], com[:, 1])
    landing: dict[str, float] = {}
    if status == STATUS_LANDED:
        landing = {
            "east_m": float(crossings[0, X_EAST]),
            "north_m": float(crossings[0, X_NORTH]),
            "time_s": float(crossings[0, X_TIME]),
            "v_east_mps": float(crossings[0, X_VEAST]),
            "v_north_mps": float(crossings[0, X_VNORTH]),
            "v_up_mps": float(crossings[0, X_VUP]),
        }
        lon_l, lat_l = enu_to_lonlat(case, landing["east_m"], landing["north_m"])
        landing["lon_deg"] = float(lon_l)
        landing["lat_deg"] = float(lat_l)
    return Trajectory(
        time_s=hist[:, H_TIME],
        state=state,
        stage=hist[:, H_STAGE].astype(np.int64),
        drag_area_m2=hist[:, H_CDS],
        east_m=com[:, 0],
        north_m=com[:, 1],
        altitude_m=com[:, 2],
        v_east_mps=com[:, 3],
        v_north_mps=com[:, 4],
        v_up_mps=com[:, 5],
        lon_deg=np.asarray(lon),
        lat_deg=np.asarray(lat),
        status=STATUS_NAMES[status],
        steps=steps,
        rhs_evaluations=calls,
        landing=landing,
        start_stage_time_s=float(rows0[3][0]),
    )
