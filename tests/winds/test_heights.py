"""Geopotential -> geometric heights against the US Standard Atmosphere 1976's own layer table."""

from __future__ import annotations

import numpy as np
import pytest

from app.winds.heights import geometric_from_geopotential_m, geopotential_from_geometric_m


def test_ussa76_sphere_reproduces_the_standards_layer_bases() -> None:
    # USSA76 Table 4 lists each layer base both ways: H 11, 20, 32, 47, 51, 71 km geopotential are
    # z 11.019, 20.063, 32.162, 47.350, 51.413, 71.802 km geometric.
    h = np.array([11_000.0, 20_000.0, 32_000.0, 47_000.0, 51_000.0, 71_000.0])
    z = geometric_from_geopotential_m(h)
    assert z == pytest.approx([11_019.0, 20_063.0, 32_162.0, 47_350.0, 51_413.0, 71_802.0], abs=1.0)


@pytest.mark.parametrize("latitude_deg", [None, 0.0, 42.1, 89.0])
def test_round_trip(latitude_deg: float | None) -> None:
    z = np.linspace(-100.0, 30_000.0, 31)
    assert geometric_from_geopotential_m(geopotential_from_geometric_m(z, latitude_deg), latitude_deg) == pytest.approx(
        z, abs=1e-6
    )


def test_latitude_matters_the_way_gravity_does() -> None:
    h = 10_000.0
    ussa = float(geometric_from_geopotential_m(h))
    equator = float(geometric_from_geopotential_m(h, 0.0))
    pole = float(geometric_from_geopotential_m(h, 90.0))
    # Weaker gravity at the equator (9.780 vs 9.807 m/s2) stretches a geopotential metre by 0.27 %.
    assert 20.0 < equator - ussa < 35.0
    assert pole < ussa
    # Near 45.5 deg normal gravity equals g0: the two conversions agree within a few metres.
    assert float(geometric_from_geopotential_m(h, 45.5)) == pytest.approx(ussa, abs=5.0)
