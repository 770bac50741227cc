"""The cleaning every profile goes through, on small synthetic columns."""

from __future__ import annotations

import numpy as np
import pytest

from app.winds.errors import WindImportError
from app.winds.profile import Profile, clean_profile
from app.winds.provenance import Provenance


def _profile(z: list[float], **columns: list[float]) -> Profile:
    n = len(z)
    columns.setdefault("speed_mps", [5.0] * n)
    columns.setdefault("direction_from_deg", [270.0] * n)
    return Profile.from_columns([f"L{i}" for i in range(n)], altitude_m=z, **columns)


def _reasons(prov: Provenance) -> dict[str, list[str]]:
    return {reason.split(":")[0]: levels for reason, levels in prov.dropped.items()}


def test_a_level_whose_pressure_rises_with_height_is_dropped_whole() -> None:
    z = [1000.0, 1500.0, 2000.0, 2500.0, 3000.0]
    p = [900e2, 850e2, 860e2, 750e2, 700e2]  # L2 has a wrong height (or pressure)
    prov = Provenance("test", "t")
    clean = clean_profile(_profile(z, pressure_pa=p), prov)
    assert _reasons(prov)["pressure does not fall with height"] == ["L2"]
    assert list(clean.wind_altitude_m) == [1000.0, 1500.0, 2500.0, 3000.0]


def test_temperature_spikes_and_surface_heating_are_told_apart_from_real_inversions() -> None:
    z = [1000.0, 1030.0, 1500.0, 2000.0, 2500.0, 3000.0, 3500.0]
    t = [285.0, 270.0, 272.0, 268.0, 240.0, 262.0, 259.0]
    # L0: 15 K warmer than 30 m above it (heated sensor); L4: a cold spike; L1 -> L2 a real inversion.
    prov = Provenance("test", "t")
    clean = clean_profile(_profile(z, temperature_k=t), prov)
    assert _reasons(prov)["superadiabatic beyond the autoconvective lapse rate (34.2 K/km)"] == ["L0", "L4"]
    kept_t = clean.column.temperature_k
    assert np.isnan(kept_t[[0, 4]]).all() and np.isfinite(kept_t[[1, 2, 3, 5, 6]]).all()
    assert clean.wind_altitude_m.size == 7  # the winds stay


def test_a_steep_but_possible_lapse_rate_is_kept() -> None:
    # 30 K/km over 300 m: superadiabatic, but under the autoconvective 34.2 K/km.
    prov = Provenance("test", "t")
    clean_profile(_profile([1000.0, 1300.0, 2000.0], temperature_k=[280.0, 271.0, 266.0]), prov)
    assert not prov.dropped


def test_levels_without_height_and_nearly_equal_heights() -> None:
    z = [np.nan, 1000.0, 1000.3, 2000.0]
    prov = Provenance("test", "t")
    clean = clean_profile(_profile(z, speed_mps=[1.0, 4.0, 6.0, 8.0], direction_from_deg=[0.0, 90.0, 90.0, 90.0]), prov)
    reasons = _reasons(prov)
    assert reasons["no height"] == ["L0"]
    assert reasons["duplicate height"] == ["L1+L2"]
    assert clean.wind_speed_mps == pytest.approx([5.0, 8.0])
    assert clean.wind_altitude_m == pytest.approx([1000.15, 2000.0])


def test_opposite_winds_at_one_height_average_to_a_calm() -> None:
    prov = Provenance("test", "t")
    clean = clean_profile(
        _profile([500.0, 500.0, 900.0], speed_mps=[5.0, 5.0, 3.0], direction_from_deg=[90.0, 270.0, 0.0]), prov
    )
    assert clean.wind_speed_mps[0] == pytest.approx(0.0, abs=1e-12)


def test_a_speed_without_direction_is_not_a_calm() -> None:
    prov = Provenance("test", "t")
    clean = clean_profile(
        _profile([0.0, 100.0, 200.0], speed_mps=[3.0, 0.0, 4.0], direction_from_deg=[np.nan, np.nan, 10.0]), prov
    )
    assert list(clean.wind_altitude_m) == [100.0, 200.0]
    assert list(clean.wind_direction_from_deg) == [0.0, 10.0]


def test_fewer_than_two_wind_levels() -> None:
    with pytest.raises(WindImportError, match="0 usable wind level") as err:
        clean_profile(_profile([0.0, 100.0], speed_mps=[np.nan, np.nan]), Provenance("test", "t"), source="f.csv")
    assert err.value.source == "f.csv"


def test_a_dense_sounding_is_thinned_to_the_specs_table() -> None:
    """1 s radiosonde data (5 m steps to 25 km): at most 500 wind rows, and the wind still follows."""
    z = np.arange(1000.0, 26_000.0, 5.0)
    speed = 10.0 + 30.0 * np.exp(-(((z - 10_000.0) / 3000.0) ** 2))
    p = 101_325.0 * np.exp(-z / 8000.0)
    t = np.maximum(288.15 - 6.5e-3 * z, 216.65)
    prov = Provenance("test", "t")
    clean = clean_profile(_profile(list(z), speed_mps=list(speed), pressure_pa=list(p), temperature_k=list(t)), prov)
    assert clean.wind_altitude_m.size <= 500
    assert clean.wind_altitude_m[[0, -1]] == pytest.approx([1000.0, 25_995.0])
    between = np.interp(z, clean.wind_altitude_m, clean.wind_speed_mps)
    assert np.max(np.abs(between - speed)) < 0.05
    assert any("thinned" in w for w in prov.warnings)

    from app.winds.density import day_atmosphere

    atm = day_atmosphere(clean, prov)
    assert len(atm["altitudes_m"]) <= 500
