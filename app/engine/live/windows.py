"""Crossing-time windows: when the capsule passes an altitude (or lands), earliest to latest.

A window is read off the crossing times of simulated runs at that altitude: the Monte Carlo cloud's
(every run that crossed; failed runs excluded) for the earliest and latest time, the nominal run's
for the nominal time. The tube's MOEA/D candidates are not used: they are chosen for their position
on the ring's boundary, not for their time, and the subproblem results carry positions only. With
2,000 runs the sample extremes sit near the 1/2000 and 1999/2000 quantiles of the time, so a
window is what the dispersion makes likely, not a bound over the whole box.

Times are seconds after deployment (the start of the recovery sequence, t = 0 of the case); with a
deployment UTC the result builders add their UTC twins (``app.engine.day.with_day``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["TimeWindow", "time_window"]


@dataclass(frozen=True)
class TimeWindow:
    """Earliest, nominal and latest crossing time at one altitude, s after deployment.

    Attributes
    ----------
    earliest_s, nominal_s, latest_s : float
        NaN when unknown (no run crossed; no nominal crossing).
    n_samples : int
        Runs whose crossing times make the window.
    source : str
        Which runs: "montecarlo" (the cloud) or "none".
    """

    earliest_s: float
    nominal_s: float
    latest_s: float
    n_samples: int
    source: str

    def properties(self) -> dict[str, Any]:
        """``time_earliest_s``, ``time_nominal_s``, ``time_latest_s`` (null when unknown), the
        sample count and the source."""

        def num(v: float) -> float | None:
            return round(v, 2) if math.isfinite(v) else None

        out: dict[str, Any] = {
            "time_earliest_s": num(self.earliest_s),
            "time_nominal_s": num(self.nominal_s),
            "time_latest_s": num(self.latest_s),
            "time_n_samples": self.n_samples,
            "time_source": self.source,
        }
        return out


def time_window(times_s: FloatArray, nominal_s: float = math.nan, source: str = "montecarlo") -> TimeWindow:
    """The window of a set of crossing times (non-finite entries, runs that did not cross, dropped)."""
    t = np.asarray(times_s, dtype=np.float64).ravel()
    t = t[np.isfinite(t)]
    if t.size == 0:
        return TimeWindow(math.nan, float(nominal_s), math.nan, 0, "none")
    return TimeWindow(float(t.min()), float(nominal_s), float(t.max()), int(t.size), source)
