"""The day's density: virtual temperature, the ideal gas, and the blend into USSA76 above the data."""

from __future__ import annotations

import numpy as np
import pytest

from app.engine.atmosphere import standard_atmosphere
from app.winds import import_bytes
from app.winds.density import (
    EPSILON,
    air_density_kg_m3,
    blend_into_standard,
    saturation_vapour_pressure_pa,
    virtual_temperature_k,
)


def test_saturation_vapour_pressure_against_the_reference_tables() -> None:
    # Over water: 6.112 hPa at 0 C, 23.39 hPa at 20 C, 42.47 hPa at 30 C (WMO-No. 8, Annex 4.B;
    # Buck 1981 gives 6.1121, 23.385, 42.452): Bolton's fit is within 0.2 %.
    e = saturation_vapour_pressure_pa(np.array([273.15, 293.15, 303.15]))
    assert e == pytest.approx([611.2, 2339.0, 4246.0], rel=2e-3)


def test_humidity_lowers_density_by_the_virtual_temperature_amount() -> None:
    """Saturated air at 30 C and 1000 hPa is 1.6 % lighter than dry air at the same p and T."""
    t_k, p_pa = 303.15, 100_000.0
    e = float(saturation_vapour_pressure_pa(t_k))
    moist = float(air_density_kg_m3(p_pa, virtual_temperature_k(t_k, e, p_pa)))
    dry = float(air_density_kg_m3(p_pa, t_k))
    # The textbook form: rho_moist / rho_dry = 1 - (1 - eps) e / p, and Tv ~ T (1 + 0.608 q).
    assert moist / dry == pytest.approx(1.0 - (1.0 - EPSILON) * e / p_pa, rel=1e-12)
    assert 0.983 < moist / dry < 0.985
    q = EPSILON * e / (p_pa - (1.0 - EPSILON) * e)
    assert float(virtual_temperature_k(t_k, e, p_pa)) == pytest.approx(t_k * (1.0 + 0.608 * q), abs=0.05)


def test_the_importer_applies_it_from_dewpoint_and_from_relative_humidity() -> None:
    head = "# reference: ASL geometric\naltitude_m,speed_mps,direction_deg,pressure_hpa,temperature_c,{hum}\n"
    rows = "0,1,0,1000,30,{a}\n500,1,0,943,27,{b}\n"
    dry = import_bytes((head.format(hum="remark") + rows.format(a="x", b="x")).encode(), "dry.csv").to_dict()
    wet = import_bytes((head.format(hum="dewpoint_c") + rows.format(a=30, b=27)).encode(), "wet.csv").to_dict()
    rh = import_bytes(
        (head.format(hum="relative_humidity_pct") + rows.format(a=100, b=100)).encode(), "rh.csv"
    ).to_dict()
    rho_dry = dry["atmosphere"]["density_kg_m3"][0]
    e = float(saturation_vapour_pressure_pa(303.15))
    assert wet["atmosphere"]["density_kg_m3"][0] == pytest.approx(rho_dry * (1.0 - (1.0 - EPSILON) * e / 1e5), rel=1e-6)
    assert rh["atmosphere"]["density_kg_m3"][:2] == pytest.approx(wet["atmosphere"]["density_kg_m3"][:2], rel=1e-6)
    assert rho_dry == pytest.approx(1e5 / (287.053 * 303.15), rel=1e-5)
    assert any("no humidity" in w for w in dry["provenance"]["warnings"])
    assert wet["provenance"]["density"]["vapour_pressure_from"] == ["dewpoint"]


def test_blend_scales_by_the_ratio_at_the_top_and_tapers_to_the_standard() -> None:
    z = np.arange(1_000.0, 10_001.0, 500.0)
    t_std, _, rho_std = standard_atmosphere(z)
    table_z, rho, t = blend_into_standard(z, 1.05 * rho_std, t_std + 3.0, floor_m=400.0)
    ref_t, _, ref_rho = standard_atmosphere(table_z)
    ratio = rho / ref_rho
    above = table_z > 10_000.0
    # 1.05 at the top, 1.025 half way through the 5 km taper, the standard from 15 km on, to 40 km.
    assert np.interp(12_500.0, table_z, ratio) == pytest.approx(1.025, abs=1e-9)
    assert np.all(np.abs(ratio[table_z >= 15_000.0] - 1.0) < 1e-12)
    assert np.all(np.diff(ratio[above]) <= 1e-12)
    assert table_z[-1] == 40_000.0
    assert np.interp(12_500.0, table_z, t - ref_t) == pytest.approx(1.5, abs=1e-9)
    # Below the lowest level, down to the ground: the ratio at the lowest level held.
    below = table_z < 1_000.0
    assert table_z[below].min() <= 400.0
    assert ratio[below] == pytest.approx(1.05, abs=1e-12)
    assert np.all(np.diff(table_z) > 0)


def test_the_table_is_fine_enough_for_linear_interpolation() -> None:
    """Between rows 250 m apart, linear interpolation is within 0.03 % of the exponential density (H = 6.3 km aloft)."""
    z = np.array([1_000.0, 2_000.0])
    _, _, rho_std = standard_atmosphere(z)
    table_z, rho, _ = blend_into_standard(z, rho_std, standard_atmosphere(z)[0])
    mid = 0.5 * (table_z[2:-1] + table_z[3:])  # rows above the data
    exact = standard_atmosphere(mid)[2]
    assert np.max(np.abs(np.interp(mid, table_z, rho) / exact - 1.0)) < 3e-4
