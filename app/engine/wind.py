"""Horizontal wind profiles: altitude -> (east, north) wind, with the uncertainty as rotation and scale.

Profiles are tabulated as speed and meteorological direction (the direction the wind blows FROM,
degrees clockwise from north). They are interpolated linearly in altitude on the east/north
components, not on the angle, so a profile that turns through north has no 360-degree jump.
Outside the table the end values are held.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from app.engine.jit import njit


def wind_components_mps(
    speed_mps: npt.ArrayLike, direction_from_deg: npt.ArrayLike
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """East and north components (m/s) of winds given by speed and direction FROM (deg)."""
    s = np.asarray(speed_mps, dtype=np.float64)
    psi = np.radians(np.asarray(direction_from_deg, dtype=np.float64))
    # A wind FROM the north (psi = 0) blows towards the south: (0, -s).
    return -s * np.sin(psi), -s * np.cos(psi)


# Rows of a prepared wind table (`fill_wind_table`): one column per profile level.
W_ALTITUDE_M = 0
W_EAST_MPS = 1
W_NORTH_MPS = 2
W_DEAST_DH = 3  # slope of the segment above the level, 1/s (0 on the top level)
W_DNORTH_DH = 4
NW = 5


@njit
def fill_wind_table(
    table_altitude_m: npt.NDArray[np.float64],
    table_east_mps: npt.NDArray[np.float64],
    table_north_mps: npt.NDArray[np.float64],
    rotation_rad: float,
    scale: float,
    out: npt.NDArray[np.float64],
) -> None:
    """Rotate and scale a profile once per descent, with each segment's slope, into `out` (NW, n).

    Linear interpolation commutes with the rotation and the scale, so reading this table is the
    same wind as interpolating the nominal profile and rotating it at every call, without the
    sine, cosine and division per call.
    """
    n = table_altitude_m.size
    # Turning the FROM direction clockwise by delta turns the wind vector clockwise by delta.
    c = math.cos(rotation_rad)
    s = math.sin(rotation_rad)
    for i in range(n):
        e = table_east_mps[i]
        nn = table_north_mps[i]
        out[W_ALTITUDE_M, i] = table_altitude_m[i]
        out[W_EAST_MPS, i] = scale * (c * e + s * nn)
        out[W_NORTH_MPS, i] = scale * (-s * e + c * nn)
    for i in range(n - 1):
        dh = table_altitude_m[i + 1] - table_altitude_m[i]
        out[W_DEAST_DH, i] = (out[W_EAST_MPS, i + 1] - out[W_EAST_MPS, i]) / dh
        out[W_DNORTH_DH, i] = (out[W_NORTH_MPS, i + 1] - out[W_NORTH_MPS, i]) / dh
    out[W_DEAST_DH, n - 1] = 0.0
    out[W_DNORTH_DH, n - 1] = 0.0


@njit
def table_wind(altitude_m: float, W: npt.NDArray[np.float64]) -> tuple[float, float, float, float]:
    """Wind (m/s) and its altitude gradient (1/s) from a prepared table (`fill_wind_table`).

    Returns east_mps, north_mps, d_east_dh_per_s, d_north_dh_per_s; outside the table the end
    values are held (zero gradient).
    """
    n = W.shape[1]
    if n == 1 or not altitude_m > W[W_ALTITUDE_M, 0]:  # also NaN: never search with it
        return W[W_EAST_MPS, 0], W[W_NORTH_MPS, 0], 0.0, 0.0
    if altitude_m >= W[W_ALTITUDE_M, n - 1]:
        return W[W_EAST_MPS, n - 1], W[W_NORTH_MPS, n - 1], 0.0, 0.0
    lo = 0
    hi = n - 1
    while hi - lo > 1:  # W[0, lo] < altitude_m < W[0, hi]
        mid = (lo + hi) >> 1
        if W[W_ALTITUDE_M, mid] < altitude_m:
            lo = mid
        else:
            hi = mid
    d = altitude_m - W[W_ALTITUDE_M, lo]
    return (
        W[W_EAST_MPS, lo] + d * W[W_DEAST_DH, lo],
        W[W_NORTH_MPS, lo] + d * W[W_DNORTH_DH, lo],
        W[W_DEAST_DH, lo],
        W[W_DNORTH_DH, lo],
    )


@njit
def wind_at(
    altitude_m: float,
    table_altitude_m: npt.NDArray[np.float64],
    table_east_mps: npt.NDArray[np.float64],
    table_north_mps: npt.NDArray[np.float64],
    rotation_rad: float,
    scale: float,
) -> tuple[float, float, float, float]:
    """Wind (m/s) and its altitude gradient (1/s) at an altitude (one-off look-ups; the engine
    prepares the table once per descent instead).

    Parameters
    ----------
    altitude_m : geometric altitude, m.
    table_altitude_m, table_east_mps, table_north_mps : the profile, altitudes increasing.
    rotation_rad : added to the direction FROM (clockwise seen from above), rad.
    scale : multiplies the speed (1 = nominal).

    Returns
    -------
    east_mps, north_mps, d_east_dh_per_s, d_north_dh_per_s
    """
    W = np.empty((NW, table_altitude_m.size))
    fill_wind_table(table_altitude_m, table_east_mps, table_north_mps, rotation_rad, scale, W)
    return table_wind(altitude_m, W)
