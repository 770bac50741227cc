"""Model access: a Case through the engine, or a stand-in map with its own methods.

The model is either an :class:`app.engine.Case` (simulated by ``app.engine.simulate_batch``) or any
object with its own ``simulate_batch(U, altitudes_m)``, ``nominal_track()`` and
``enu_to_lonlat(east_m, north_m)`` methods (:class:`app.engine.reach.linear.LinearMap`). Also the
array and progress-callback types the other modules share.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
Progress = Callable[[float, str], None]


def _simulate(
    case: Any, U: FloatArray, altitudes_m: Sequence[float]
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Crossings (east, north) of shape (N, A) in metres and failed (N,) for deviation rows U."""
    own = getattr(case, "simulate_batch", None)
    if callable(own):
        res = own(U, list(altitudes_m))
    else:
        import app.engine as engine

        res = engine.simulate_batch(case, U, list(altitudes_m))
    east = np.asarray(res.east_m, dtype=np.float64).reshape(len(U), len(altitudes_m))
    north = np.asarray(res.north_m, dtype=np.float64).reshape(len(U), len(altitudes_m))
    failed = np.asarray(res.failed, dtype=bool).reshape(len(U))
    # A failed run may carry partial crossings; they are not data.
    east = np.where(failed[:, None], np.nan, east)
    north = np.where(failed[:, None], np.nan, north)
    return east, north, failed


def _nominal_track(case: Any) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Nominal trajectory (u = 0): east, north, altitude arrays in metres."""
    own = getattr(case, "nominal_track", None)
    if callable(own):
        e, n, h = own()
    else:
        import app.engine as engine

        traj = engine.simulate(case)
        e, n, h = traj.east_m, traj.north_m, traj.altitude_m
    return (np.asarray(e, dtype=np.float64), np.asarray(n, dtype=np.float64), np.asarray(h, dtype=np.float64))


def _to_lonlat(case: Any, east_m: FloatArray, north_m: FloatArray) -> tuple[FloatArray, FloatArray]:
    own = getattr(case, "enu_to_lonlat", None)
    if callable(own):
        lon, lat = own(east_m, north_m)
    else:
        from app.engine.geo import enu_to_lonlat

        lon, lat = enu_to_lonlat(case, east_m, north_m)
    return np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)
