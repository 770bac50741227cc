"""Model verification against a measured descent trace (the paper's Figure 3 comparison).

A trace is time (s), altitude (m) and speed (m/s) of a descent. The model is flown from the
trace's first sample (altitude, speed, and the flight-path angle given or assumed), and compared
with the trace at the trace's own times.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from app.engine.case import Case, CaseError
from app.engine.simulation import Trajectory, simulate

FloatArray = npt.NDArray[np.float64]

_ALIASES = {
    "time_s": ("time_s", "time", "t"),
    "altitude_m": ("altitude_m", "altitude", "alt", "h"),
    "speed_mps": ("speed_mps", "speed", "velocity", "v"),
}


@dataclass(frozen=True)
class Trace:
    """A measured descent: times (s, increasing), altitudes (m) and speeds (m/s)."""

    time_s: FloatArray
    altitude_m: FloatArray
    speed_mps: FloatArray


def read_trace(path: str | Path) -> Trace:
    """Read a CSV trace with columns time, altitude, speed (SI names or the short ones)."""
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        header = {h.strip().lower(): h for h in (reader.fieldnames or [])}
        cols: dict[str, str] = {}
        for key, names in _ALIASES.items():
            found = next((header[n] for n in names if n in header), None)
            if found is None:
                raise CaseError(f"trace.{key}", f"column missing; expected one of {list(names)}")
            cols[key] = found
        rows = list(reader)
    if len(rows) < 3:
        raise CaseError("trace", "needs at least 3 rows")
    data: dict[str, FloatArray] = {}
    for key, col in cols.items():
        try:
            data[key] = np.array([float(r[col]) for r in rows])
        except ValueError as exc:
            raise CaseError(f"trace.{key}", f"not a number: {exc}") from None
        if not np.all(np.isfinite(data[key])):
            raise CaseError(f"trace.{key}", "contains NaN or infinity")
    if np.any(np.diff(data["time_s"]) <= 0):
        raise CaseError("trace.time_s", "times must be strictly increasing")
    return Trace(data["time_s"], data["altitude_m"], data["speed_mps"])


@dataclass(frozen=True)
class ValidationReport:
    """Errors of the model against a trace, at the trace's times."""

    trace: Trace
    trajectory: Trajectory
    model_altitude_m: FloatArray
    model_speed_mps: FloatArray

    def metrics(self) -> dict[str, Any]:
        """RMSE and largest absolute error of altitude (m) and speed (m/s), over the overlapping times."""
        ok = np.isfinite(self.model_altitude_m)
        da = self.model_altitude_m[ok] - self.trace.altitude_m[ok]
        dv = self.model_speed_mps[ok] - self.trace.speed_mps[ok]
        return {
            "samples_compared": int(ok.sum()),
            "altitude_rmse_m": float(np.sqrt(np.mean(da**2))),
            "altitude_max_error_m": float(np.max(np.abs(da))),
            "speed_rmse_mps": float(np.sqrt(np.mean(dv**2))),
            "speed_max_error_mps": float(np.max(np.abs(dv))),
            "speed_rmse_relative": float(np.sqrt(np.mean(dv**2)) / np.mean(self.trace.speed_mps[ok])),
        }


def validate_against_trace(case: Case, trace: Trace, flight_path_angle_deg: float | None = None) -> ValidationReport:
    """Fly the case from the trace's first sample and compare at the trace's times.

    The trace's first altitude and speed replace the case's deployment state; the deployment time
    is the trace's first time. The case's ground is lowered below the trace's last altitude if
    needed so the whole trace is covered.
    """
    d = case.to_dict()
    d["deployment"]["altitude_m"] = float(trace.altitude_m[0])
    d["deployment"]["speed_mps"] = float(trace.speed_mps[0])
    if flight_path_angle_deg is not None:
        d["deployment"]["flight_path_angle_deg"] = flight_path_angle_deg
    d["ground_altitude_m"] = min(d["ground_altitude_m"], float(trace.altitude_m.min()) - 1.0)
    d["integrator"]["max_time_s"] = max(d["integrator"]["max_time_s"], float(trace.time_s[-1] - trace.time_s[0]) + 60.0)
    tr = simulate(Case.from_dict(d))
    t = trace.time_s - trace.time_s[0]
    inside = t <= tr.time_s[-1]
    alt = np.full(t.shape, np.nan)
    spd = np.full(t.shape, np.nan)
    alt[inside] = np.interp(t[inside], tr.time_s, tr.altitude_m)
    spd[inside] = np.interp(t[inside], tr.time_s, tr.speed_mps)
    return ValidationReport(trace, tr, alt, spd)
