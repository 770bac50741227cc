"""Heights: geopotential to geometric and back, above ground to above sea level.

Radiosondes (the University of Wyoming's HGHT) and reanalyses (ERA5's z / g0) report
*geopotential* heights; the engine flies *geometric* altitudes above sea level. With a latitude
the conversion uses the normal gravity and the effective Earth radius of that latitude
(List 1968, Smithsonian Meteorological Tables, 6th ed., as restated by Mahoney, "A discussion of
various measures of altitude", 2001):

    g(phi) = 9.780356 (1 + 0.0052885 sin^2 phi - 0.0000059 sin^2 2 phi)   m/s^2
    R(phi) = 6378137 / (1.006803 - 0.006706 sin^2 phi)                     m
    z      = R(phi) H / (g(phi) / g0 R(phi) - H)

Without a latitude it is the US Standard Atmosphere 1976's own sphere, z = r0 H / (r0 - H) with
r0 = 6 356 766 m, which is the inverse of what `app.engine.atmosphere` uses. At 10 km the two
differ from H by 10 to 30 m, and from each other by under 20 m.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from app.engine.atmosphere import G0_MPS2, R_EARTH_M

FloatArray = npt.NDArray[np.float64]


def _gravity_and_radius(latitude_deg: float) -> tuple[float, float]:
    s2 = math.sin(math.radians(latitude_deg)) ** 2
    s2_2 = math.sin(math.radians(2.0 * latitude_deg)) ** 2
    g = 9.780356 * (1.0 + 0.0052885 * s2 - 0.0000059 * s2_2)
    radius = 6_378_137.0 / (1.006803 - 0.006706 * s2)
    return g, radius


def geometric_from_geopotential_m(
    geopotential_height_m: npt.ArrayLike, latitude_deg: float | None = None
) -> FloatArray:
    """Geometric altitude (m) of geopotential heights (m, i.e. geopotential / g0).

    Parameters
    ----------
    geopotential_height_m : geopotential heights H, m (gpm).
    latitude_deg : the column's latitude; None uses the USSA76 sphere (r0 = 6 356 766 m).
    """
    h = np.asarray(geopotential_height_m, dtype=np.float64)
    if latitude_deg is None:
        return R_EARTH_M * h / (R_EARTH_M - h)
    g, radius = _gravity_and_radius(latitude_deg)
    return radius * h / (g / G0_MPS2 * radius - h)


def geopotential_from_geometric_m(altitude_m: npt.ArrayLike, latitude_deg: float | None = None) -> FloatArray:
    """Geopotential height (m) of geometric altitudes (m): the inverse of `geometric_from_geopotential_m`."""
    z = np.asarray(altitude_m, dtype=np.float64)
    if latitude_deg is None:
        return R_EARTH_M * z / (R_EARTH_M + z)
    g, radius = _gravity_and_radius(latitude_deg)
    return g / G0_MPS2 * radius * z / (radius + z)


def method_text(latitude_deg: float | None) -> str:
    """How `geometric_from_geopotential_m` converted, for provenance."""
    if latitude_deg is None:
        return "geopotential -> geometric on the USSA76 sphere, z = r0 H / (r0 - H), r0 = 6356766 m (no latitude)"
    return (
        f"geopotential -> geometric with normal gravity and effective radius at latitude {latitude_deg:.3f} deg "
        "(List 1968, Smithsonian Meteorological Tables)"
    )
