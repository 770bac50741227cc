"""Atmosphere against the standard's table, wind conventions, and the local frame <-> WGS84."""

from __future__ import annotations

import numpy as np
import pytest

from app.engine.atmosphere import density_kg_m3, standard_atmosphere
from app.engine.geo import enu_to_lonlat_deg, lonlat_to_enu_m, ring_coordinates
from app.engine.wind import wind_at, wind_components_mps

# US Standard Atmosphere 1976, Table I (geometric altitude): T (K), p (Pa), rho (kg/m3).
USSA76_TABLE = [
    (0.0, 288.150, 101_325.0, 1.2250),
    (1_000.0, 281.651, 89_874.6, 1.1117),
    (5_000.0, 255.676, 54_048.3, 0.73643),
    (10_000.0, 223.252, 26_499.9, 0.41351),
    (11_000.0, 216.774, 22_699.9, 0.36480),
    (15_000.0, 216.650, 12_111.8, 0.19476),
    (20_000.0, 216.650, 5_529.3, 0.088910),
    (30_000.0, 226.509, 1_197.0, 0.018410),
]


@pytest.mark.parametrize(("z", "t", "p", "rho"), USSA76_TABLE)
def test_atmosphere_matches_the_standard_table(z: float, t: float, p: float, rho: float) -> None:
    tt, pp, rr = standard_atmosphere(z)
    assert float(tt) == pytest.approx(t, abs=0.01)
    assert float(pp) == pytest.approx(p, rel=2e-4)
    assert float(rr) == pytest.approx(rho, rel=2e-4)


def test_density_scale_multiplies_density() -> None:
    assert density_kg_m3(3000.0, 1.3) == pytest.approx(1.3 * density_kg_m3(3000.0, 1.0))


def test_meteorological_direction_is_where_the_wind_comes_from() -> None:
    e, n = wind_components_mps([10.0, 10.0], [270.0, 0.0])
    np.testing.assert_allclose(e, [10.0, 0.0], atol=1e-12)  # from the west blows east
    np.testing.assert_allclose(n, [0.0, -10.0], atol=1e-12)  # from the north blows south


def test_wind_rotation_and_scale_and_interpolation() -> None:
    alts = np.array([0.0, 1000.0])
    e, n = wind_components_mps([10.0, 20.0], [270.0, 270.0])
    we, wn, dwe, _ = wind_at(500.0, alts, e, n, 0.0, 1.0)
    assert (we, wn) == pytest.approx((15.0, 0.0))
    assert dwe == pytest.approx(0.01)
    # Turning "from west" by +90 deg gives "from north": blowing south, scaled by 1.5.
    we, wn, _, _ = wind_at(500.0, alts, e, n, np.radians(90.0), 1.5)
    assert (we, wn) == pytest.approx((0.0, -22.5), abs=1e-9)
    # Held constant outside the table.
    assert wind_at(5000.0, alts, e, n, 0.0, 1.0)[0] == pytest.approx(20.0)


def test_interpolating_components_has_no_jump_through_north() -> None:
    alts = np.array([0.0, 1000.0])
    e, n = wind_components_mps([10.0, 10.0], [350.0, 10.0])
    we, wn, _, _ = wind_at(500.0, alts, e, n, 0.0, 1.0)
    assert we == pytest.approx(0.0, abs=1e-9) and wn < -9.0  # from the north, not from the south


def test_local_frame_round_trip_and_scale() -> None:
    east = np.array([0.0, 10_000.0, -25_000.0])
    north = np.array([0.0, -5_000.0, 30_000.0])
    lon, lat = enu_to_lonlat_deg(east, north, 42.07, 111.53)
    e2, n2 = lonlat_to_enu_m(lon, lat, 42.07, 111.53)
    np.testing.assert_allclose(e2, east, atol=1e-6)
    np.testing.assert_allclose(n2, north, atol=1e-6)
    # One degree of latitude near 42 N is about 111.1 km.
    _, lat1 = enu_to_lonlat_deg(0.0, 111_100.0, 42.0, 111.0)
    assert float(lat1) == pytest.approx(43.0, abs=0.01)


def test_rings_come_out_closed_and_counter_clockwise() -> None:
    ring = ring_coordinates([0.0, 0.0, 1.0, 1.0], [0.0, 1.0, 1.0, 0.0])  # clockwise input
    assert ring[0] == ring[-1]
    xs, ys = np.array(ring).T
    assert 0.5 * np.sum(xs[:-1] * ys[1:] - xs[1:] * ys[:-1]) > 0
