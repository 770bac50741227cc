"""Model access for the tube: calls of the descent-model protocol with their results as arrays.

The model is anything that satisfies :class:`app.engine.descent_model.DescentModel`: an
:class:`app.engine.Case` (the 9-DOF engine) or a stand-in map with a known image
(:class:`app.engine.reach.linear.LinearMap`). Also the array and progress-callback types the other
modules share.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from app.engine.descent_model import DescentModel, FloatArray, Progress

__all__ = ["DescentModel", "FloatArray", "Progress"]


def _simulate(
    case: DescentModel, U: FloatArray, altitudes_m: Sequence[float]
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Crossings (east, north) of shape (N, A) in metres and failed (N,) for deviation rows U."""
    res = case.simulate_batch(U, list(altitudes_m))
    east = np.asarray(res.east_m, dtype=np.float64).reshape(len(U), len(altitudes_m))
    north = np.asarray(res.north_m, dtype=np.float64).reshape(len(U), len(altitudes_m))
    failed = np.asarray(res.failed, dtype=bool).reshape(len(U))
    # A failed run may carry partial crossings; they are not data.
    east = np.where(failed[:, None], np.nan, east)
    north = np.where(failed[:, None], np.nan, north)
    return east, north, failed


def _nominal_track(case: DescentModel) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Nominal trajectory (u = 0): east, north, altitude arrays in metres."""
    e, n, h = case.nominal_track()
    return (np.asarray(e, dtype=np.float64), np.asarray(n, dtype=np.float64), np.asarray(h, dtype=np.float64))


def _to_lonlat(case: DescentModel, east_m: FloatArray, north_m: FloatArray) -> tuple[FloatArray, FloatArray]:
    lon, lat = case.enu_to_lonlat(east_m, north_m)
    return np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)
