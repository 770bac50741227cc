"""Horizontal wind profiles: altitude -> (east, north) wind, with the uncertainty as rotation and scale.

Profiles are tabulated as speed and meteorological direction (the direction the wind blows FROM,
degrees clockwise from north). They are interpolated linearly in altitude on the east/north
components, not on the angle, so a profile that turns through north has no 360-degree jump.
Outside the table the end values are held.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import numpy.typing as npt


def wind_components_mps(
    speed_mps: npt.ArrayLike, direction_from_deg: npt.ArrayLike
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """East and north components (m/s) of winds given by speed and direction FROM (deg)."""
    s = np.asarray(speed_mps, dtype=np.float64)
    psi = np.radians(np.asarray(direction_from_deg, dtype=np.float64))
    # A wind FROM the north (psi = 0) blows towards the south: (0, -s).
    return -s * np.sin(psi), -s * np.cos(psi)


@nb.njit(cache=True)
def wind_at(
    altitude_m: float,
    table_altitude_m: npt.NDArray[np.float64],
    table_east_mps: npt.NDArray[np.float64],
    table_north_mps: npt.NDArray[np.float64],
    rotation_rad: float,
    scale: float,
) -> tuple[float, float, float, float]:
    """Wind (m/s) and its altitude gradient (1/s) at an altitude.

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
    n = table_altitude_m.size
    if n == 1 or altitude_m <= table_altitude_m[0]:
        we = table_east_mps[0]
        wn = table_north_mps[0]
        dwe = 0.0
        dwn = 0.0
    elif altitude_m >= table_altitude_m[n - 1]:
        we = table_east_mps[n - 1]
        wn = table_north_mps[n - 1]
        dwe = 0.0
        dwn = 0.0
    else:
        i = np.searchsorted(table_altitude_m, altitude_m) - 1
        h0 = table_altitude_m[i]
        dh = table_altitude_m[i + 1] - h0
        f = (altitude_m - h0) / dh
        dwe = (table_east_mps[i + 1] - table_east_mps[i]) / dh
        dwn = (table_north_mps[i + 1] - table_north_mps[i]) / dh
        we = table_east_mps[i] + f * dwe * dh
        wn = table_north_mps[i] + f * dwn * dh
    # Turning the FROM direction clockwise by delta turns the wind vector clockwise by delta.
    c = math.cos(rotation_rad)
    s = math.sin(rotation_rad)
    re = scale * (c * we + s * wn)
    rn = scale * (-s * we + c * wn)
    rde = scale * (c * dwe + s * dwn)
    rdn = scale * (-s * dwe + c * dwn)
    return re, rn, rde, rdn
