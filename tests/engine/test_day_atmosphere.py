"""The engine flies a day's atmosphere: a tabulated profile through the typed spec model.

Checked by limits that do not depend on the code's own output: the standard written as a table
flies as the standard, the density uncertainty and `density_scale` multiply the profile exactly like
a profile multiplied by hand, and (issue 13's number) the terminal descent speed under the main canopy
with a sounding's density is the drag-weight balance at that density within 1 %.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pytest

from app.engine import Case, load_case, simulate, simulate_batch
from app.engine.atmosphere import G0_MPS2, standard_atmosphere
from app.engine.uncertainty import density_table_for
from app.winds import ImportOptions, import_bytes


def ce5() -> dict[str, Any]:
    return copy.deepcopy(load_case("ce5").to_dict())


def table(z: np.ndarray, rho: np.ndarray) -> dict[str, Any]:
    return {"model": "profile", "altitudes_m": z.tolist(), "density_kg_m3": rho.tolist()}


def test_the_standard_as_a_profile_flies_as_the_standard() -> None:
    z = np.arange(0.0, 40_001.0, 100.0)
    d = ce5()
    d["atmosphere"] = table(z, standard_atmosphere(z)[2])
    profile_case = Case.from_dict(d)
    rho = density_table_for(profile_case).at([1000.0, 5000.0, 10_950.0])
    np.testing.assert_allclose(rho, standard_atmosphere([1000.0, 5000.0, 10_950.0])[2], rtol=2e-5)
    a = simulate(load_case("ce5")).landing
    b = simulate(profile_case).landing
    # 100 m rows, log-linear between them: density within 2e-5, the landing within a metre of 8 km of drift.
    assert math.hypot(a["east_m"] - b["east_m"], a["north_m"] - b["north_m"]) < 1.0
    assert b["time_s"] == pytest.approx(a["time_s"], rel=1e-4)


def test_density_uncertainty_and_scale_multiply_the_profile() -> None:
    z = np.arange(0.0, 20_001.0, 250.0)
    rho = standard_atmosphere(z)[2] * (1.0 + 0.1 * np.sin(z / 3000.0))  # not the standard's shape
    d = ce5()
    d["atmosphere"] = table(z, rho)
    case = Case.from_dict(d)
    k = case.parameter_index("density_pct")
    u = np.zeros((1, len(case.uncertainty)))
    u[0, k] = 12.0
    by_uncertainty = simulate_batch(case, u, [case.ground_altitude_m])
    d_by_hand = copy.deepcopy(d)
    d_by_hand["atmosphere"]["density_kg_m3"] = (rho * 1.12).tolist()
    by_hand = simulate_batch(Case.from_dict(d_by_hand), None, [case.ground_altitude_m])
    d_scaled = copy.deepcopy(d)
    d_scaled["atmosphere"]["density_scale"] = 1.12
    by_scale = simulate_batch(Case.from_dict(d_scaled), None, [case.ground_altitude_m])
    nominal = simulate_batch(case, None, [case.ground_altitude_m])
    for other in (by_hand, by_scale):
        assert other.east_m[0, 0] == pytest.approx(by_uncertainty.east_m[0, 0], abs=1e-3)
        assert other.north_m[0, 0] == pytest.approx(by_uncertainty.north_m[0, 0], abs=1e-3)
    # ... and it matters: 12 % denser air is a slower, longer descent.
    assert by_uncertainty.time_s[0, 0] > nominal.time_s[0, 0] * 1.04


def cold_dense_sounding_csv() -> bytes:
    """A synthetic sounding 15 % denser than USSA76 at every level: the standard's pressure, its
    temperature divided by 1.15, dry air (so rho = p / (Rd T) is exactly 1.15 times the standard's)."""
    z = np.arange(1000.0, 16_001.0, 250.0)
    t, p, _ = standard_atmosphere(z)
    rows = ["# reference: ASL geometric", "altitude_m,speed_mps,direction_deg,pressure_pa,temperature_k"]
    rows += [
        f"{h:.0f},{4.0 + h / 1000.0:.2f},{270.0 + h / 400.0:.1f},{pa:.2f},{k / 1.15:.4f}"
        for h, pa, k in zip(z, p, t, strict=False)
    ]
    return ("\n".join(rows) + "\n").encode()


def test_terminal_speed_with_a_soundings_density_is_the_drag_weight_balance() -> None:
    """Issue 13, Numbers: within 1 % of sqrt(2 m g / (rho CdA)) at the sounding's density."""
    imported = import_bytes(
        cold_dense_sounding_csv(), "cold.csv", ImportOptions(ground_m=1000.0, deployment_altitude_m=11_000.0)
    ).to_dict()
    d = ce5()
    d["wind"] = imported["wind"]
    d["atmosphere"] = imported["atmosphere"]
    case = Case.from_dict(d)
    levels = [4000.0, 3000.0, 2000.0, 1500.0]
    rho = density_table_for(case).at(levels)
    rho_std = standard_atmosphere(levels)[2]
    np.testing.assert_allclose(rho / rho_std, 1.15, rtol=2e-3)  # the day is very different from USSA76
    res = simulate_batch(case, None, levels)
    main = case.stages[-1]
    # Under the main canopy the drogue is gone; capsule and main canopy fall at one speed, and the
    # capsule's own drag area adds to the canopy's (the engine applies it in every stage).
    mass = case.capsule.mass_kg + main.canopy_mass_kg
    cda = main.drag_area_m2 + case.capsule.drag_area_m2
    balance = np.sqrt(2 * mass * G0_MPS2 / (rho * cda))
    simulated = -res.v_up_mps[0]  # the vertical speed: the horizontal one follows the wind
    np.testing.assert_allclose(simulated, balance, rtol=0.01)
    # ... and not the standard's balance: the check could fail if the engine flew USSA76.
    standard = np.sqrt(2 * mass * G0_MPS2 / (rho_std * cda))
    assert np.all(np.abs(simulated / standard - 1.0) > 0.05)
