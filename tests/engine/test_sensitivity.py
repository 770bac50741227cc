"""Sobol' wrapper: analytic test functions, NaN handling, screening, bad input, the case wiring."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest

from app.engine.sampling import SamplingError, UncertainSpec
from app.engine.sensitivity import (
    LANDING_OUTPUT,
    check_power_of_two,
    run_sobol,
    screen,
    sobol_analysis,
)

ISHIGAMI_A, ISHIGAMI_B = 7.0, 0.1


def ishigami(X: np.ndarray) -> np.ndarray:
    return np.sin(X[:, 0]) + ISHIGAMI_A * np.sin(X[:, 1]) ** 2 + ISHIGAMI_B * X[:, 2] ** 4 * np.sin(X[:, 0])


def ishigami_indices() -> tuple[np.ndarray, np.ndarray]:
    """Analytic S1 and ST of the Ishigami function on [-pi, pi]^3 (Ishigami & Homma 1990)."""
    a, b, pi = ISHIGAMI_A, ISHIGAMI_B, math.pi
    var = a**2 / 8 + b * pi**4 / 5 + b**2 * pi**8 / 18 + 0.5
    v1 = 0.5 * (1 + b * pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = 8 * b**2 * pi**8 / 225
    return np.array([v1, v2, 0.0]) / var, np.array([v1 + v13, v2, v13]) / var


ISHIGAMI_SPECS = tuple(UncertainSpec(f"x{i}", math.pi, "uniform", 1.0) for i in range(3))


def test_ishigami_indices_within_002_at_n2048() -> None:
    s1, st = ishigami_indices()
    res = sobol_analysis(ishigami, ISHIGAMI_SPECS, 2048, seed=0)["y0"]
    np.testing.assert_allclose(res.S1, s1, atol=0.02)
    np.testing.assert_allclose(res.ST, st, atol=0.02)
    assert res.n_base == 2048 and res.n_dropped == 0
    assert np.all(res.S1_conf > 0.0) and np.all(res.ST_conf > 0.0)
    # x2 acts only through its interaction with x0: S1 ~ 0 but ST clearly not.
    assert res.ST[2] > 0.2


def test_ishigami_second_order_finds_the_x0_x2_interaction() -> None:
    s1, st = ishigami_indices()
    res = sobol_analysis(ishigami, ISHIGAMI_SPECS, 2048, seed=0, second_order=True)["y0"]
    assert res.S2 is not None
    # The only interaction is x0 * x2^4: S13 = ST1 - S1 = V13 / V, S12 = S23 = 0.
    assert res.S2[0, 2] == pytest.approx(st[0] - s1[0], abs=0.02)
    assert abs(res.S2[0, 1]) < 0.02 and abs(res.S2[1, 2]) < 0.02
    np.testing.assert_allclose(res.ST, st, atol=0.02)
    assert len(res.to_json()["S2"]) == 3


def test_same_seed_same_indices() -> None:
    a = sobol_analysis(ishigami, ISHIGAMI_SPECS, 256, seed=3)["y0"]
    b = sobol_analysis(ishigami, ISHIGAMI_SPECS, 256, seed=3)["y0"]
    c = sobol_analysis(ishigami, ISHIGAMI_SPECS, 256, seed=4)["y0"]
    for key in ("S1", "S1_conf", "ST", "ST_conf"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    assert not np.array_equal(a.ST, c.ST)


LINEAR_SPECS = (
    UncertainSpec("g", 15.0, "gaussian", 5.0),  # truncated at 3 sigma
    UncertainSpec("wide", 30.0, "gaussian", 30.0),  # truncated at 1 sigma: far from Gaussian
    UncertainSpec("u", 5.0, "uniform", 5.0 / 3.0),
    UncertainSpec("inert", 6.5, "gaussian", 6.5 / 3.0),
)
LINEAR_COEF = np.array([1.0, 0.5, 3.0, 0.0])


def linear(X: np.ndarray) -> np.ndarray:
    return X @ LINEAR_COEF


def test_linear_model_indices_follow_the_marginal_variances() -> None:
    # S_i = a_i^2 Var(u_i) / sum_j a_j^2 Var(u_j), exact for an additive model; the variances are
    # those of the truncated laws, so a wrong inverse-CDF mapping would shift them.
    var = np.array([s.variance() for s in LINEAR_SPECS]) * LINEAR_COEF**2
    expected = var / var.sum()
    res = sobol_analysis(linear, LINEAR_SPECS, 2048, seed=1)["y0"]
    np.testing.assert_allclose(res.S1, expected, atol=0.02)
    np.testing.assert_allclose(res.ST, expected, atol=0.02)


def test_zero_effect_parameter_has_tiny_total_index_and_is_screened_out() -> None:
    res = sobol_analysis(linear, LINEAR_SPECS, 1024, seed=2)["y0"]
    assert abs(res.ST[3]) < 0.01
    assert "inert" not in res.selected
    assert "u" in res.selected


def test_nan_rows_drop_their_whole_group_and_are_counted() -> None:
    def flaky(X: np.ndarray) -> np.ndarray:
        y = linear(X)
        # About 3 % of runs "fail", independently of the physics.
        y[(np.abs(X[:, 3]) * 1e6) % 1.0 < 0.03] = np.nan
        return y

    n = 1024
    res = sobol_analysis(flaky, LINEAR_SPECS, n, seed=1)["y0"]
    assert res.n_dropped > 0 and res.n_base + res.n_dropped == n
    var = np.array([s.variance() for s in LINEAR_SPECS]) * LINEAR_COEF**2
    np.testing.assert_allclose(res.ST, var / var.sum(), atol=0.03)
    assert np.all(np.isfinite(res.S1))


def test_multi_output_model_and_constant_output() -> None:
    def two(X: np.ndarray) -> np.ndarray:
        return np.column_stack([X[:, 0], np.full(len(X), 4.0)])

    res = sobol_analysis(two, LINEAR_SPECS, 256, seed=0, output_names=["first", "const"])
    assert res["first"].ST[0] > 0.95
    np.testing.assert_array_equal(res["const"].ST, np.zeros(4))
    assert res["const"].selected == ()


def test_chunked_evaluation_reports_progress_and_matches_one_call() -> None:
    seen: list[float] = []
    a = sobol_analysis(ishigami, ISHIGAMI_SPECS, 128, seed=5, chunk=100, progress=lambda f, s: seen.append(f))
    b = sobol_analysis(ishigami, ISHIGAMI_SPECS, 128, seed=5, chunk=10**6)
    np.testing.assert_array_equal(a["y0"].ST, b["y0"].ST)
    assert seen == sorted(seen) and seen[-1] == 1.0 and len(seen) > 5


@pytest.mark.parametrize("bad", [1000, 0, 1, -4, 3.0, "64"])
def test_n_must_be_a_power_of_two(bad: object) -> None:
    with pytest.raises(SamplingError) as err:
        check_power_of_two(bad)
    assert err.value.field == "n"


def test_budget_is_checked_on_the_total_runs() -> None:
    assert check_power_of_two(64, budget=64 * 12, per_base=12) == 64
    with pytest.raises(SamplingError) as err:
        check_power_of_two(128, budget=1000, per_base=12)
    assert err.value.field == "n" and "budget" in str(err.value)


def test_screening_rule() -> None:
    names = ["a", "b", "c", "d", "e"]
    # Only a passes 0.05, but b and c are needed to explain 95 % of the summed ST.
    assert screen(names, np.array([0.9, 0.04, 0.03, 0.02, 0.01]), threshold=0.05) == ("a", "b", "c")
    # a alone explains 96.6 % of the sum, but b passes the 0.05 threshold.
    assert screen(names, np.array([2.0, 0.06, 0.01, 0.0, 0.0]), threshold=0.05) == ("a", "b")
    # The default threshold (0.01) keeps small but non-negligible effects.
    assert screen(names, np.array([2.0, 0.06, 0.01, 0.005, 0.0])) == ("a", "b", "c")
    st = np.array([0.6, 0.3, 0.06, 0.03, 0.01])
    assert screen(names, st, threshold=0.5, cumulative_share=0.5) == ("a",)
    # Negative noise counts as zero; nothing to explain selects nothing.
    assert screen(names, np.array([0.9, -0.01, 0.0, 0.005, 0.1])) == ("a", "e")
    assert screen(names, np.zeros(5)) == ()


# --- the case wiring, on a fake engine (the real capsule is exercised in test_sobol_ce5) ---------


@dataclass
class Batch:
    east_m: np.ndarray
    north_m: np.ndarray
    time_s: np.ndarray
    failed: np.ndarray


def fake_case() -> SimpleNamespace:
    def p(name: str, hw: float) -> SimpleNamespace:
        return SimpleNamespace(name=name, half_width=hw, distribution="gaussian", sigma=hw / 3.0)

    model = SimpleNamespace(
        uncertainty=(p("wind_direction_deg", 15.0), p("density_pct", 30.0), p("mass_kg", 6.5)),
        ground_altitude_m=1000.0,
        deployment=SimpleNamespace(altitude_m=10000.0),
    )
    model.simulate_batch = lambda U, altitudes_m: fake_simulate(model, U, altitudes_m)
    return model


def fake_simulate(case: SimpleNamespace, U: np.ndarray, altitudes_m: list[float]) -> Batch:
    """Drift grows linearly with the height fallen; direction and length set by u; mass inert."""
    h = np.asarray(altitudes_m)
    frac = (10000.0 - h) / 9000.0
    ang = np.radians(90.0 + U[:, 0])
    drift = 5000.0 * (1.0 + U[:, 1] / 100.0)
    east = (drift * np.sin(ang))[:, None] * frac
    north = (drift * np.cos(ang))[:, None] * frac
    failed = U[:, 1] > 25.0
    return Batch(east, north, np.broadcast_to(frac * 600.0, east.shape).copy(), failed)


def test_run_sobol_on_a_fake_engine() -> None:
    res = run_sobol(fake_case(), 256, altitudes_m=[5000.0], seed=0)
    assert res.altitudes_m == (5000.0, 1000.0)
    assert set(res.indices) == {LANDING_OUTPUT, "east_m@5000", "north_m@5000", "east_m@1000", "north_m@1000"}
    land = res.indices[LANDING_OUTPUT]
    assert land.ST[2] < 0.01 and "mass_kg" not in res.selected
    assert set(res.selected) == {"wind_direction_deg", "density_pct"}
    # Wind eastward: east displacement is set by the density (drift length), north by the direction.
    assert res.indices["east_m@1000"].ST[1] > 0.9
    assert res.indices["north_m@1000"].ST[0] > 0.9
    # Failures (density > +25 %, the far Gaussian tail) are counted, and their groups dropped.
    assert res.n_failed == int(res.n_failed) and res.n_simulations == 256 * 5 + 1
    assert land.n_dropped > 0 or res.n_failed == 0
    doc = res.to_json()
    assert doc["selected"] == list(res.selected)
    for out in doc["outputs"].values():
        assert set(out) >= {"names", "S1", "S1_conf", "ST", "ST_conf", "selected"}
        assert out["names"] == ["wind_direction_deg", "density_pct", "mass_kg"]


def test_run_sobol_bad_input_names_fields() -> None:
    case = fake_case()
    with pytest.raises(SamplingError) as err:
        run_sobol(case, 100)
    assert err.value.field == "n"
    with pytest.raises(SamplingError) as err:
        run_sobol(case, 64, budget=64)
    assert err.value.field == "n"
    with pytest.raises(SamplingError) as err:
        run_sobol(case, 64, parameters=["density_pct", "gremlins"])
    assert err.value.field == "parameters[1]"
    with pytest.raises(SamplingError) as err:
        run_sobol(case, 64, altitudes_m=[12000.0])
    assert err.value.field == "altitudes_m[0]"


def test_sobol_on_ce5_ranks_the_physics() -> None:
    from app.engine import load_case

    case = load_case("ce5")
    res = run_sobol(case, 64, altitudes_m=[5000.0], seed=0)
    assert res.n_failed == 0 and res.n_simulations == 64 * 12 + 1
    land = res.indices[LANDING_OUTPUT]
    names = list(land.names)
    # A +-15 deg wind direction error swings a drift of about 14 km sideways (sigma ~ 1.2 km):
    # nothing else in Table 1 moves the landing point that much.
    assert names[int(np.argmax(land.ST))] == "wind_direction_deg"
    # The wind blows towards the east-south-east, so the cross-wind (north) error is the direction's.
    north = res.indices["north_m@1000"]
    assert north.ST[names.index("wind_direction_deg")] > 0.5
    # A 2 deg heading error only rotates the deployment velocity, which the drogue kills at once.
    assert land.ST[names.index("heading_deg")] < 0.01
    assert "wind_direction_deg" in res.selected and "heading_deg" not in res.selected


def test_all_nan_output_gives_strict_json() -> None:
    def broken(X: np.ndarray) -> np.ndarray:
        return np.full(len(X), np.nan)

    res = sobol_analysis(broken, LINEAR_SPECS, 64, seed=0)["y0"]
    assert res.n_base == 0 and res.n_dropped == 64 and res.selected == ()
    doc = res.to_json()
    json.dumps(doc, allow_nan=False)
    assert doc["ST"] == [None] * 4
