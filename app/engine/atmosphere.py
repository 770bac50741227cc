"""US Standard Atmosphere 1976, 0 to 86 km geometric altitude, with a density scale factor.

The layer table is the standard's (NOAA/NASA/USAF 1976, Table 4): base geopotential heights,
molecular-scale temperature lapse rates and base pressures. Density follows from the ideal gas
law with the standard's constants, so rho(0) = 1.2250 kg/m3 and rho(1 km) = 1.1117 kg/m3.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import numpy.typing as npt

G0_MPS2 = 9.80665
"""Standard gravity, m/s^2 (also used for the constant gravity of the dynamics)."""
R_EARTH_M = 6_356_766.0
"""Effective Earth radius for geopotential height, m."""
M0_KG_PER_MOL = 0.0289644
R_STAR_J_PER_MOL_K = 8.31432

_H_BASE_M = np.array([0.0, 11_000.0, 20_000.0, 32_000.0, 47_000.0, 51_000.0, 71_000.0, 84_852.0])
_LAPSE_K_PER_M = np.array([-0.0065, 0.0, 0.001, 0.0028, 0.0, -0.0028, -0.002, 0.0])
_T_BASE_K = np.array([288.15, 216.65, 216.65, 228.65, 270.65, 270.65, 214.65, 186.946])
_P_BASE_PA = np.array([101_325.0, 22_632.06, 5_474.889, 868.0187, 110.9063, 66.93887, 3.956420, 0.3734])


@nb.njit(cache=True)
def geopotential_height_m(altitude_m: float) -> float:
    """Geopotential height H = r0 z / (r0 + z) for a geometric altitude z, both in metres."""
    return R_EARTH_M * altitude_m / (R_EARTH_M + altitude_m)


@nb.njit(cache=True)
def ussa76(altitude_m: float) -> tuple[float, float, float]:
    """Temperature (K), pressure (Pa) and density (kg/m^3) at a geometric altitude (m).

    Below sea level the first layer is extended (valid to a few km); above 86 km the last layer
    is held isothermal, which is outside this product's use.
    """
    h = geopotential_height_m(altitude_m)
    i = 0
    while i < 7 and h >= _H_BASE_M[i + 1]:
        i += 1
    dh = h - _H_BASE_M[i]
    lapse = _LAPSE_K_PER_M[i]
    t_base = _T_BASE_K[i]
    p_base = _P_BASE_PA[i]
    gmr = G0_MPS2 * M0_KG_PER_MOL / R_STAR_J_PER_MOL_K
    if lapse == 0.0:
        t = t_base
        p = p_base * math.exp(-gmr * dh / t_base)
    else:
        t = t_base + lapse * dh
        p = p_base * (t_base / t) ** (gmr / lapse)
    rho = p * M0_KG_PER_MOL / (R_STAR_J_PER_MOL_K * t)
    return t, p, rho


@nb.njit(cache=True)
def density_kg_m3(altitude_m: float, density_scale: float) -> float:
    """Air density (kg/m^3) at a geometric altitude (m), multiplied by `density_scale` (1 = standard)."""
    return ussa76(altitude_m)[2] * density_scale


def standard_atmosphere(
    altitude_m: npt.ArrayLike,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Vectorised `ussa76`: temperature (K), pressure (Pa), density (kg/m^3) at altitudes (m)."""
    z = np.atleast_1d(np.asarray(altitude_m, dtype=np.float64))
    out = np.empty((3, z.size))
    for k, zk in enumerate(z.ravel()):
        out[:, k] = ussa76(float(zk))
    shape = np.shape(altitude_m)
    return out[0].reshape(shape), out[1].reshape(shape), out[2].reshape(shape)
