"""The day's atmosphere: density from a sounding's pressure, temperature and humidity, blended into USSA76.

Formulas (SI units):

- saturation vapour pressure over water, Bolton (1980, Mon. Wea. Rev. 108, eq. 10), 0.1 % from
  -35 to 35 C:  e_s(T) = 611.2 exp(17.67 (T - 273.15) / (T - 29.65))  Pa;
- vapour pressure e from, in this order of preference, the dewpoint e = e_s(Td), the mixing ratio
  e = p r / (eps + r), the specific humidity e = p q / (eps + (1 - eps) q), the relative humidity
  e = RH/100 e_s(T), with eps = M_w / M_d = 18.01528 / 28.9644 = 0.62198 (RH comes last: ERA5's is
  over ice below -23 C, which e_s over water would overstate);
- virtual temperature, Wallace & Hobbs (2006, Atmospheric Science, eq. 3.60):
  Tv = T / (1 - (e / p) (1 - eps));
- density, the ideal gas law with USSA76's dry-air gas constant Rd = R* / M0 = 287.053 J/(kg K):
  rho = p / (Rd Tv). With no humidity (e = 0) this is exactly the standard's own density formula,
  so a sounding of the standard atmosphere returns USSA76's density.

Above the sounding's top z_t the standard density is scaled by the sounding's ratio there,
k = rho(z_t) / rho_USSA76(z_t), and the scaling tapers linearly to none over `taper_m` (5 km):
rho(z) = rho_USSA76(z) [1 + (k - 1) max(0, 1 - (z - z_t) / taper_m)]; temperature the same way with
its offset. The profile continues on a 250 m grid to `ceiling_m` (40 km), so an engine that holds
the end value never holds a tropospheric density aloft, and linear interpolation between the rows
is within 0.03 % of the exponential. Below the lowest level, down to the ground when that is lower,
the ratio at the lowest level is held. Both are recorded in provenance as extrapolated.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from app.engine.atmosphere import M0_KG_PER_MOL, R_STAR_J_PER_MOL_K, standard_atmosphere
from app.winds.profile import ZERO_CELSIUS_K, CleanProfile, Profile, thin_indices
from app.winds.provenance import Provenance

FloatArray = npt.NDArray[np.float64]

RD_J_PER_KG_K = R_STAR_J_PER_MOL_K / M0_KG_PER_MOL
"""Dry-air gas constant of USSA76, J/(kg K)."""
EPSILON = 18.01528 / (M0_KG_PER_MOL * 1000.0)
"""Ratio of the molar masses of water vapour and dry air."""
TAPER_M = 5000.0
CEILING_M = 40_000.0
STEP_M = 250.0
MAX_MEASURED_LEVELS = 300
"""Measured rows kept in the table: with the rows below and above (at most 160 to 40 km) under 500."""


def saturation_vapour_pressure_pa(temperature_k: npt.ArrayLike) -> FloatArray:
    """Saturation vapour pressure over water (Pa) at a temperature (K): Bolton (1980) eq. 10."""
    t = np.asarray(temperature_k, dtype=np.float64)
    return 611.2 * np.exp(17.67 * (t - ZERO_CELSIUS_K) / (t - 29.65))


def vapour_pressure_pa(column: Profile) -> tuple[FloatArray, list[str]]:
    """Water-vapour pressure (Pa) per level, NaN where no humidity is given, and the measures used."""
    p = column.pressure_pa
    candidates = (
        ("dewpoint", saturation_vapour_pressure_pa(column.dewpoint_k)),
        ("mixing ratio", p * column.mixing_ratio_kg_kg / (EPSILON + column.mixing_ratio_kg_kg)),
        (
            "specific humidity",
            p * column.specific_humidity_kg_kg / (EPSILON + (1.0 - EPSILON) * column.specific_humidity_kg_kg),
        ),
        (
            "relative humidity",
            column.relative_humidity_pct / 100.0 * saturation_vapour_pressure_pa(column.temperature_k),
        ),
    )
    e = np.full(p.shape, np.nan)
    used: list[str] = []
    for name, value in candidates:
        fill = ~np.isfinite(e) & np.isfinite(value)
        if fill.any():
            used.append(name)
            e[fill] = np.maximum(value[fill], 0.0)  # a slightly negative reanalysis humidity is dry air
    return e, used


def virtual_temperature_k(
    temperature_k: npt.ArrayLike, vapour_pressure_pa: npt.ArrayLike, pressure_pa: npt.ArrayLike
) -> FloatArray:
    """Virtual temperature (K): Tv = T / (1 - (e/p)(1 - eps)) (Wallace & Hobbs 2006, eq. 3.60)."""
    t = np.asarray(temperature_k, dtype=np.float64)
    e = np.asarray(vapour_pressure_pa, dtype=np.float64)
    p = np.asarray(pressure_pa, dtype=np.float64)
    return t / (1.0 - e / p * (1.0 - EPSILON))


def air_density_kg_m3(pressure_pa: npt.ArrayLike, virtual_temperature: npt.ArrayLike) -> FloatArray:
    """Moist-air density (kg/m^3) from pressure (Pa) and virtual temperature (K): p / (Rd Tv)."""
    return np.asarray(pressure_pa, dtype=np.float64) / (
        RD_J_PER_KG_K * np.asarray(virtual_temperature, dtype=np.float64)
    )


def blend_into_standard(
    altitude_m: FloatArray,
    density_kg_m3: FloatArray,
    temperature_k: FloatArray,
    *,
    floor_m: float | None = None,
    taper_m: float = TAPER_M,
    ceiling_m: float = CEILING_M,
    step_m: float = STEP_M,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The measured levels extended below (ratio held) and above (ratio tapered into USSA76).

    Parameters
    ----------
    altitude_m, density_kg_m3, temperature_k : measured levels, altitudes strictly increasing.
    floor_m : extend down to this altitude (the ground) when it is below the lowest level.
    taper_m, ceiling_m, step_m : taper depth, top of the table and its spacing above the data, m.

    Returns
    -------
    altitudes (m), densities (kg/m^3) and temperatures (K) of the whole table.
    """
    z_bot, z_top = float(altitude_m[0]), float(altitude_m[-1])
    t_std, _, rho_std = standard_atmosphere(np.array([z_bot, z_top]))
    ratio_bot, ratio_top = density_kg_m3[0] / rho_std[0], density_kg_m3[-1] / rho_std[1]
    dt_bot, dt_top = temperature_k[0] - t_std[0], temperature_k[-1] - t_std[1]

    below = (
        np.arange(z_bot - step_m, floor_m - step_m, -step_m)[::-1]
        if floor_m is not None and floor_m < z_bot - 1.0
        else np.empty(0)
    )
    above = np.arange(z_top + step_m, ceiling_m + 0.5 * step_m, step_m) if z_top < ceiling_m else np.empty(0)
    t_b, _, rho_b = standard_atmosphere(below)
    t_a, _, rho_a = standard_atmosphere(above)
    taper = np.clip(1.0 - (above - z_top) / taper_m, 0.0, 1.0)
    z = np.concatenate([below, altitude_m, above])
    rho = np.concatenate([rho_b * ratio_bot, density_kg_m3, rho_a * (1.0 + (ratio_top - 1.0) * taper)])
    t = np.concatenate([t_b + dt_bot, temperature_k, t_a + dt_top * taper])
    return z, rho, t


def day_atmosphere(clean: CleanProfile, prov: Provenance, *, ground_m: float | None = None) -> dict[str, object]:
    """The spec's ``atmosphere`` object for a cleaned column: a ``profile`` table, or USSA76 when it cannot be made.

    A column with fewer than two levels carrying both pressure and temperature gives
    ``{"model": "ussa1976", "density_scale": 1.0}`` and says why in provenance.
    """
    col = clean.column
    usable = np.isfinite(col.pressure_pa) & np.isfinite(col.temperature_k) & (col.pressure_pa > 0.0)
    prov.levels["atmosphere"] = int(usable.sum())
    if usable.sum() < 2:
        prov.warnings.append(
            f"{int(usable.sum())} level(s) with both pressure and temperature: the atmosphere stays USSA76"
        )
        return {"model": "ussa1976", "density_scale": 1.0}
    sub = col.take(np.flatnonzero(usable))
    if sub.size > MAX_MEASURED_LEVELS:
        prov.warnings.append(
            f"{sub.size} levels with pressure and temperature thinned to {MAX_MEASURED_LEVELS} for the density table"
        )
        sub = sub.take(thin_indices(sub.altitude_m, MAX_MEASURED_LEVELS))
    e, used = vapour_pressure_pa(sub)
    dry = ~np.isfinite(e)
    prov.density = {
        "levels": int(sub.size),
        "vapour_pressure_from": used,
        "dry_levels": int(dry.sum()),
        "formulas": "e_s Bolton (1980); Tv = T / (1 - (e/p)(1 - eps)); rho = p / (Rd Tv), Rd = 287.053 J/(kg K)",
    }
    if dry.any():
        prov.warnings.append(
            f"no humidity at {int(dry.sum())} of {sub.size} levels: taken as dry there "
            "(too dense by (e/p)(1 - eps): 1.6 % saturated at 30 C and 1000 hPa, under 0.05 % below -30 C)"
        )
    tv = virtual_temperature_k(sub.temperature_k, np.where(dry, 0.0, e), sub.pressure_pa)
    rho = air_density_kg_m3(sub.pressure_pa, tv)
    z, rho_all, t_all = blend_into_standard(sub.altitude_m, rho, sub.temperature_k, floor_m=ground_m)
    z_bot, z_top = sub.altitude_m[0], sub.altitude_m[-1]
    _, _, rho_std = standard_atmosphere(np.array([z_bot, z_top]))
    prov.extrapolated.append(
        f"density above {z_top:.0f} m: USSA76 scaled by the sounding's ratio there ({rho[-1] / rho_std[1]:.4f}), "
        f"the scaling tapering linearly to none by {z_top + TAPER_M:.0f} m; USSA76 above, to {CEILING_M:.0f} m"
    )
    if z[0] < z_bot:
        prov.extrapolated.append(
            f"density below {z_bot:.0f} m down to {z[0]:.0f} m: USSA76 scaled by the ratio at the lowest level "
            f"({rho[0] / rho_std[0]:.4f})"
        )
    return {
        "model": "profile",
        "altitudes_m": [round(float(x), 2) for x in z],
        "density_kg_m3": [float(f"{x:.7g}") for x in rho_all],
        "temperature_k": [round(float(x), 3) for x in t_all],
    }
