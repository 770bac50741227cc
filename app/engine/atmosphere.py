"""US Standard Atmosphere 1976, 0 to 86 km geometric altitude, and the density table the engine reads.

The layer table is the standard's (NOAA/NASA/USAF 1976, Table 4): base geopotential heights,
molecular-scale temperature lapse rates and base pressures. Density follows from the ideal gas
law with the standard's constants, so rho(0) = 1.2250 kg/m3 and rho(1 km) = 1.1117 kg/m3.

The right-hand side does not evaluate the standard (a power and a layer search, twice per call):
it reads a `DensityTable`, density on a uniform altitude grid, built once per case. Any profile
(the standard, or a day's sounding) becomes such a table through `density_table`, so every
atmosphere costs the same per step; `standard_density_table` is the USSA76 one.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from app.engine.jit import njit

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


@njit
def geopotential_height_m(altitude_m: float) -> float:
    """Geopotential height H = r0 z / (r0 + z) for a geometric altitude z, both in metres."""
    return R_EARTH_M * altitude_m / (R_EARTH_M + altitude_m)


@njit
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


@njit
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


DENSITY_STEP_M = 10.0
"""Grid spacing of density tables, m. Linear interpolation on it is within 4.3e-7 relative of an
exponential profile whose scale height is 5.4 km (the smallest in USSA76 below 86 km): the error is
step^2 / (8 H^2). Within one step of a layer base, where the lapse rate jumps, it is up to
(jump in d ln rho / dz) step / 4: 2.5e-5 at the tropopause. The air column through a descent
(what the drag integrates) is the standard's to 1e-7 (tests/engine/test_integrator.py)."""
STANDARD_TABLE_BOTTOM_M = -1_000.0
"""Lowest altitude of the standard table, m (ground below sea level exists: the Dead Sea is -430 m)."""
STANDARD_TABLE_TOP_M = 90_000.0
"""Highest altitude of the standard table, m (the standard stops at 86 km; above it, isothermal)."""


@dataclass(frozen=True)
class DensityTable:
    """Air density on a uniform altitude grid: `density_kg_m3[i]` at `base_altitude_m + i * step_m`.

    The engine interpolates linearly between grid points and holds the end values outside the
    grid. The uncertain density (`density_pct`) and the case's `density_scale` multiply it per row.
    """

    base_altitude_m: float
    step_m: float
    density_kg_m3: npt.NDArray[np.float64]

    @property
    def top_altitude_m(self) -> float:
        """Altitude of the last grid point, m."""
        return self.base_altitude_m + self.step_m * (self.density_kg_m3.size - 1)

    def at(self, altitude_m: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Density (kg/m^3) at altitudes (m), read exactly as the engine reads it."""
        z = np.asarray(altitude_m, dtype=np.float64)
        out = np.empty(z.size)
        flat = z.ravel()
        for k in range(flat.size):
            out[k] = table_density_kg_m3(float(flat[k]), self.density_kg_m3, self.base_altitude_m, 1.0 / self.step_m)
        return out.reshape(z.shape)


def density_table(
    altitudes_m: npt.ArrayLike, density_kg_m3: npt.ArrayLike, step_m: float = DENSITY_STEP_M
) -> DensityTable:
    """Resample any density profile onto the engine's uniform grid.

    Parameters
    ----------
    altitudes_m : (n,) strictly increasing geometric altitudes of the samples, m (n >= 2).
    density_kg_m3 : (n,) positive densities there, kg/m^3.
    step_m : grid spacing, m.

    Returns
    -------
    DensityTable from the lowest to (at least) the highest sample. Between samples the density is
    interpolated linearly in its logarithm (exact for an isothermal layer; samples 1 km apart in a
    layer with the standard lapse rate are within 3e-4 relative of it); outside the samples the engine holds the end
    values, so a profile that stops below the flight (a radiosonde that burst early) must be
    blended into a model atmosphere before it comes here.
    """
    z = np.asarray(altitudes_m, dtype=np.float64).ravel()
    rho = np.asarray(density_kg_m3, dtype=np.float64).ravel()
    if z.size < 2 or z.size != rho.size:
        raise ValueError("density_table needs at least two (altitude, density) samples of equal length")
    if not (np.all(np.isfinite(z)) and np.all(np.isfinite(rho))):
        raise ValueError("density_table samples must be finite")
    if np.any(np.diff(z) <= 0.0):
        raise ValueError("density_table altitudes must be strictly increasing")
    if np.any(rho <= 0.0):
        raise ValueError("density_table densities must be positive")
    if not step_m > 0.0:
        raise ValueError("density_table step_m must be positive")
    n = math.ceil((z[-1] - z[0]) / step_m - 1e-9) + 1
    grid = z[0] + step_m * np.arange(n)
    values = np.exp(np.interp(grid, z, np.log(rho)))
    values.setflags(write=False)
    return DensityTable(base_altitude_m=float(z[0]), step_m=float(step_m), density_kg_m3=values)


@njit
def _standard_density_grid(base_m: float, step_m: float, n: int) -> npt.NDArray[np.float64]:
    out = np.empty(n)
    for i in range(n):
        out[i] = ussa76(base_m + step_m * i)[2]
    return out


@functools.cache
def standard_density_table() -> DensityTable:
    """USSA76 density on the engine's grid, -1 km to 90 km (built once per process, on first use)."""
    n = round((STANDARD_TABLE_TOP_M - STANDARD_TABLE_BOTTOM_M) / DENSITY_STEP_M) + 1
    values = _standard_density_grid(STANDARD_TABLE_BOTTOM_M, DENSITY_STEP_M, n)
    values.setflags(write=False)
    return DensityTable(base_altitude_m=STANDARD_TABLE_BOTTOM_M, step_m=DENSITY_STEP_M, density_kg_m3=values)


@njit
def table_density_kg_m3(
    altitude_m: float, table_kg_m3: npt.NDArray[np.float64], base_altitude_m: float, inv_step_per_m: float
) -> float:
    """Density (kg/m^3) at an altitude (m) from a uniform-grid table (linear; end values held)."""
    x = (altitude_m - base_altitude_m) * inv_step_per_m
    last = table_kg_m3.size - 1
    if not x > 0.0:  # also NaN: never index with it
        return table_kg_m3[0]
    if x >= last:
        return table_kg_m3[last]
    i = int(x)
    f = x - i
    return table_kg_m3[i] + f * (table_kg_m3[i + 1] - table_kg_m3[i])
