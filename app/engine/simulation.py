"""The public simulation entry points: one trajectory with its history, or a batch of crossings."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from app.engine.case import Case, CaseError
from app.engine.dynamics import NY, P_CAPSULE_CG_M, capsule_com
from app.engine.geo import enu_to_lonlat
from app.engine.integrate import (
    H_CDS,
    H_STAGE,
    H_STATE,
    H_TIME,
    NH,
    NX,
    STATUS_LANDED,
    STATUS_NAMES,
    X_EAST,
    X_NORTH,
    X_TIME,
    X_VEAST,
    X_VNORTH,
    X_VUP,
    integrate_batch,
    integrate_one,
)
from app.engine.uncertainty import core_inputs, deviation_matrix

FloatArray = npt.NDArray[np.float64]

_HISTORY_ROWS = 200_000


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


def check_altitudes(case: Case, altitudes_m: npt.ArrayLike, field_name: str = "altitudes_m") -> FloatArray:
    """Validate requested altitudes: finite, within [ground, deployment]; returns a float array."""
    alts = np.atleast_1d(np.asarray(altitudes_m, dtype=np.float64))
    if alts.ndim != 1 or alts.size == 0:
        raise CaseError(field_name, "must be a non-empty list of altitudes in metres")
    for i, a in enumerate(alts):
        if not np.isfinite(a):
            raise CaseError(f"{field_name}[{i}]", "must be finite")
        if a < case.ground_altitude_m:
            raise CaseError(f"{field_name}[{i}]", f"{a:g} m is below the ground ({case.ground_altitude_m:g} m)")
        if a >= case.deployment.altitude_m:
            raise CaseError(
                f"{field_name}[{i}]", f"{a:g} m is not below the deployment altitude ({case.deployment.altitude_m:g} m)"
            )
    return alts


def simulate_batch(case: Case, U: npt.ArrayLike | None, altitudes_m: npt.ArrayLike) -> BatchResult:
    """Simulate N descents in parallel and record where each crosses each altitude.

    Parameters
    ----------
    case : the Case.
    U : (N, k) deviations from the base values, in the order and units of `case.uncertainty`
        (nominal = zeros); None for one nominal run.
    altitudes_m : (L,) altitudes above sea level, m; the ground altitude is a valid entry (landing).

    Returns
    -------
    BatchResult with (N, L) east_m, north_m, time_s, velocities; NaN where an altitude is not crossed.
    """
    levels = check_altitudes(case, altitudes_m)
    Uarr = deviation_matrix(case, U)
    inputs = core_inputs(case, Uarr)
    crossings, status, steps, calls = integrate_batch(
        inputs.y0,
        inputs.params,
        inputs.stages,
        inputs.wind_altitude_m,
        inputs.wind_east_mps,
        inputs.wind_north_mps,
        levels,
    )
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


def simulate(case: Case, u: npt.ArrayLike | None = None) -> Trajectory:
    """Simulate one descent and return its full time history (one row per accepted step).

    Parameters
    ----------
    case : the Case.
    u : (k,) deviations from the base values (None = nominal).
    """
    Uarr = deviation_matrix(case, None if u is None else np.atleast_1d(np.asarray(u, dtype=np.float64)))
    if Uarr.shape[0] != 1:
        raise CaseError("u", "simulate takes one deviation vector; use simulate_batch for many")
    inputs = core_inputs(case, Uarr)
    levels = np.array([case.ground_altitude_m])
    crossings = np.full((1, NX), np.nan)
    history = np.empty((_HISTORY_ROWS, NH))
    status, steps, calls, rows = integrate_one(
        inputs.y0[0],
        inputs.params[0],
        inputs.stages[0],
        inputs.wind_altitude_m,
        inputs.wind_east_mps,
        inputs.wind_north_mps,
        levels,
        crossings,
        history,
    )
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
        steps=int(steps),
        rhs_evaluations=int(calls),
        landing=landing,
    )
