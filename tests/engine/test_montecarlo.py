"""Monte Carlo target shooting: bookkeeping of failures, seeding, GeoJSON, bad input, CE-5."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from app.engine.footprint import inside_ellipse
from app.engine.montecarlo import MonteCarloResult, build_geojson, resolve_altitudes, run_montecarlo
from app.engine.sampling import SamplingError


@dataclass
class Batch:
    east_m: np.ndarray
    north_m: np.ndarray
    time_s: np.ndarray
    failed: np.ndarray


def fake_case(engine: Any = None) -> SimpleNamespace:
    """A stand-in descent model simulated by ``engine`` (a FakeEngine by default).

    Its third parameter moves the release height without being the case's deployment altitude (the
    altitude rule does not know it), so that some runs really do not cross a requested altitude.
    """

    def p(name: str, hw: float, dist: str = "gaussian") -> SimpleNamespace:
        return SimpleNamespace(name=name, half_width=hw, distribution=dist, sigma=hw / 3.0)

    engine = FakeEngine() if engine is None else engine
    model = SimpleNamespace(
        uncertainty=(
            p("wind_direction_deg", 15.0),
            p("density_pct", 30.0),
            p("release_height_m", 500.0),
            p("east_offset_m", 300.0, "uniform"),
        ),
        ground_altitude_m=1000.0,
        deployment=SimpleNamespace(altitude_m=9500.0),
    )
    model.simulate_batch = lambda U, altitudes_m: engine(model, U, altitudes_m)
    return model


class FakeEngine:
    """Straight-line drift to the south-west-ish; deploys at 9500 + u m; fails for density > +20 %."""

    def __init__(self) -> None:
        self.calls: list[int] = []

    def __call__(self, case: SimpleNamespace, U: np.ndarray, altitudes_m: list[float]) -> Batch:
        self.calls.append(len(U))
        h = np.asarray(altitudes_m)[None, :]
        top = 9500.0 + U[:, 2:3]
        frac = (top - h) / (top - 1000.0)
        ang = np.radians(200.0 + U[:, 0:1])
        drift = 4000.0 * (1.0 + U[:, 1:2] / 100.0)
        east = drift * np.sin(ang) * frac + U[:, 3:4]
        north = drift * np.cos(ang) * frac
        time_s = frac * 700.0
        crossed = h <= top
        east, north, time_s = (np.where(crossed, a, np.nan) for a in (east, north, time_s))
        failed = U[:, 1] > 20.0
        # A failed run may leave partial garbage: the code must not use it.
        east[failed] = 0.0
        return Batch(east, north, time_s, failed)


def test_failed_and_not_crossed_rows_are_excluded_and_counted() -> None:
    engine = FakeEngine()
    res = run_montecarlo(fake_case(engine), 3000, [9300.0, 5000.0], seed=1)
    assert res.altitudes_m == (9300.0, 5000.0, 1000.0)
    assert sum(engine.calls) == 3001  # the nominal rides along, one batch call per chunk
    expect_failed = res.u[:, 1] > 20.0
    np.testing.assert_array_equal(res.failed, expect_failed)
    assert res.n_failed == int(expect_failed.sum()) > 0
    not_crossed = (9500.0 + res.u[:, 2] < 9300.0) & ~expect_failed
    assert res.cloud(9300.0).n_not_crossed == int(not_crossed.sum()) > 0
    assert res.cloud(9300.0).stats.n_points == 3000 - res.n_failed - int(not_crossed.sum())
    assert res.landing.stats.n_points == 3000 - res.n_failed
    assert res.landing.n_not_crossed == 0
    # No zero from a failed row may leak into a cloud.
    assert not np.any(res.landing.east_m == 0.0)
    assert np.all(np.isnan(res.east_m[res.failed]))


def test_nominal_and_cloud_geometry() -> None:
    res = run_montecarlo(fake_case(FakeEngine()), 2000, None, seed=2)
    assert res.altitudes_m == (9000.0, 7000.0, 5000.0, 3000.0, 1000.0)
    ang = math.radians(200.0)
    assert res.landing.nominal_east_m == pytest.approx(4000.0 * math.sin(ang))
    assert res.landing.nominal_north_m == pytest.approx(4000.0 * math.cos(ang))
    pts = res.points(1000.0)
    hull = res.convex_hull_polygon(1000.0).buffer(1e-6)
    assert shapely.contains_xy(hull, pts[:, 0], pts[:, 1]).all()
    assert res.convex_hull_area_m2(1000.0) == pytest.approx(hull.area, rel=1e-3)
    # The cloud spreads more the further it has fallen.
    areas = [res.convex_hull_area_m2(h) for h in res.altitudes_m]
    assert areas == sorted(areas)
    s = res.landing.stats
    e95 = next(e for e in s.ellipses if e.probability == 0.95)
    share = inside_ellipse(pts, s.mean_m, s.cov_m2, 0.95).mean()
    assert 0.9 < share < 1.0 and e95.semi_major_m > e95.semi_minor_m
    with pytest.raises(KeyError):
        res.points(4000.0)


def test_same_seed_same_result() -> None:
    a = run_montecarlo(fake_case(FakeEngine()), 700, [5000.0], seed=9)
    b = run_montecarlo(fake_case(FakeEngine()), 700, [5000.0], seed=9, chunk=100)
    c = run_montecarlo(fake_case(FakeEngine()), 700, [5000.0], seed=10)
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(a.east_m, b.east_m)
    assert a.to_json() == b.to_json()
    assert not np.array_equal(a.u, c.u)


def test_progress_is_monotone_and_ends_at_one() -> None:
    seen: list[tuple[float, str]] = []
    run_montecarlo(
        fake_case(FakeEngine()), 2000, [5000.0], seed=0, progress=lambda f, s: seen.append((f, s))
    )
    fracs = [f for f, _ in seen]
    assert fracs == sorted(fracs) and fracs[-1] == 1.0 and len(fracs) >= 5
    assert all(isinstance(s, str) and s for _, s in seen)


def test_subset_of_parameters_and_sobol_design() -> None:
    res = run_montecarlo(
        fake_case(FakeEngine()),
        512,
        [5000.0],
        seed=0,
        parameters=["wind_direction_deg"],
        design="sobol",
    )
    assert res.varied == ("wind_direction_deg",)
    assert np.all(res.u[:, 1:] == 0.0)
    # Wind direction alone moves the landing on a circle of radius 4 km about the offset origin.
    np.testing.assert_allclose(np.hypot(res.landing.east_m, res.landing.north_m), 4000.0)


def fake_lonlat(east_m: np.ndarray, north_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # Distinct ranges for lon (~111.7) and lat (~42.6) catch a swapped axis order.
    lat0, lon0 = 42.6, 111.7
    lat = lat0 + np.asarray(north_m) / 111_320.0
    lon = lon0 + np.asarray(east_m) / (111_320.0 * math.cos(math.radians(lat0)))
    return lon, lat


def test_geojson_is_rfc7946() -> None:
    res = run_montecarlo(fake_case(FakeEngine()), 1000, [5000.0], seed=3)
    doc = json.loads(json.dumps(build_geojson(res, fake_lonlat)))  # must be plain JSON
    assert doc["type"] == "FeatureCollection"
    kinds: dict[float, list[str]] = {}
    for feat in doc["features"]:
        assert feat["type"] == "Feature"
        props, geom = feat["properties"], feat["geometry"]
        kinds.setdefault(props["altitude_m"], []).append(props["kind"])
        if geom["type"] == "Polygon":
            ring = np.asarray(geom["coordinates"][0])
            assert len(geom["coordinates"]) == 1
            np.testing.assert_array_equal(ring[0], ring[-1])
            assert np.all((ring[:, 0] > 111.0) & (ring[:, 0] < 112.5)), "lon first"
            assert np.all((ring[:, 1] > 42.0) & (ring[:, 1] < 43.2)), "lat second"
            x, y = ring[:, 0], ring[:, 1]
            assert np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]) > 0.0, "exterior counter-clockwise"
            assert Polygon(ring).is_valid
        elif geom["type"] == "MultiPoint":
            assert len(geom["coordinates"]) == props["n_points"]
            assert props["n_failed"] == res.n_failed
    for alt in (5000.0, 1000.0):
        got = kinds[alt]
        assert got.count("montecarlo_cloud") == 1 and got.count("ellipse") == 3
        assert {"convex_hull", "concave_hull", "nominal", "mean"} <= set(got)
    probs = sorted(f["properties"]["probability"] for f in doc["features"] if f["properties"]["kind"] == "ellipse")
    assert probs == [0.5, 0.5, 0.95, 0.95, 0.9973, 0.9973]


def test_to_json_reports_counts_and_stats() -> None:
    res = run_montecarlo(fake_case(FakeEngine()), 1500, [5000.0], seed=4)
    doc = json.loads(json.dumps(res.to_json()))
    assert doc["n"] == 1500 and doc["n_failed"] == res.n_failed and len(doc["failed_u"]) == res.n_failed
    land = doc["altitudes"][-1]
    assert land["altitude_m"] == 1000.0 and land["n_points"] == 1500 - res.n_failed
    assert len(land["east_m"]) == land["n_points"]
    assert land["cep_m"] > 0.0 and land["convex_hull_area_m2"] > land["concave_hull_area_m2"] > 0.0
    assert [e["probability"] for e in land["ellipses"]] == [0.5, 0.95, 0.9973]
    assert "east_m" not in res.to_json(include_points=False)["altitudes"][0]


def test_bad_input_names_fields() -> None:
    eng = FakeEngine()
    case = fake_case(eng)
    cases = [
        (dict(n=0), "n"),
        (dict(n=5000, budget=4000), "n"),
        (dict(n=10, altitudes_m=[500.0]), "altitudes_m[0]"),
        (dict(n=10, altitudes_m=[5000.0, 9600.0]), "altitudes_m[1]"),
        (dict(n=10, parameters=["density_pct", "sunspots"]), "parameters[1]"),
    ]
    for kwargs, field in cases:
        with pytest.raises(SamplingError) as err:
            run_montecarlo(case, **kwargs)  # type: ignore[arg-type]
        assert err.value.field == field, kwargs
    bad = fake_case(eng)
    bad.uncertainty[1].half_width = -3.0
    with pytest.raises(SamplingError) as err:
        run_montecarlo(bad, 10)
    assert err.value.field == "uncertainty[1].half_width"
    assert eng.calls == []  # nothing simulated for a bad spec


def test_resolve_altitudes_dedups_and_puts_ground_last() -> None:
    assert resolve_altitudes(fake_case(), [3000.0, 7000.0, 3000.0, 1000.0]) == (7000.0, 3000.0, 1000.0)


# --- the real capsule -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ce5_mc() -> tuple[Any, MonteCarloResult]:
    from app.engine import load_case

    case = load_case("ce5")
    return case, run_montecarlo(case, 200, [9000.0, 5000.0], seed=12)


def test_ce5_cloud_is_consistent_with_the_nominal_descent(ce5_mc: tuple[Any, MonteCarloResult]) -> None:
    from app.engine import simulate

    case, res = ce5_mc
    traj = simulate(case)
    # The nominal row of the batch is the same descent as a single nominal simulation.
    assert res.landing.nominal_east_m == pytest.approx(traj.landing_east_m, abs=1.0)
    assert res.landing.nominal_north_m == pytest.approx(traj.landing_north_m, abs=1.0)
    assert res.n_failed == 0
    # Every run that crossed 9 km also crossed 5 km and landed; the spread grows on the way down.
    n_pts = [c.stats.n_points for c in res.clouds]
    assert n_pts == sorted(n_pts) and n_pts[-1] == 200
    areas = [res.convex_hull_area_m2(h) for h in res.altitudes_m]
    assert areas == sorted(areas) and areas[0] > 0.0
    # The nominal point sits inside its own cloud's hull at every altitude.
    for c in res.clouds:
        hull = Polygon(c.stats.convex_hull_m)
        assert hull.contains(shapely.Point(c.nominal_east_m, c.nominal_north_m))


def test_ce5_geojson_lands_near_the_case_origin(ce5_mc: tuple[Any, MonteCarloResult]) -> None:
    case, res = ce5_mc
    doc = res.to_geojson(case)
    lon0, lat0 = case.deployment.longitude_deg, case.deployment.latitude_deg
    for feat in doc["features"]:
        if feat["geometry"]["type"] == "Polygon":
            ring = np.asarray(feat["geometry"]["coordinates"][0])
            # Drift of a few tens of km at most: about 0.5 deg in longitude at 42 N, less in latitude.
            assert np.all(np.abs(ring[:, 0] - lon0) < 0.5) and np.all(np.abs(ring[:, 1] - lat0) < 0.3)
            x, y = ring[:, 0], ring[:, 1]
            assert np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]) > 0.0


def test_ce5_same_seed_same_cloud(ce5_mc: tuple[Any, MonteCarloResult]) -> None:
    case, res = ce5_mc
    again = run_montecarlo(case, 200, [9000.0, 5000.0], seed=12, chunk=64)
    np.testing.assert_array_equal(again.east_m, res.east_m)
    np.testing.assert_array_equal(again.north_m, res.north_m)


def test_an_empty_cloud_still_gives_strict_json() -> None:
    engine = FakeEngine()

    def never_crosses_top(case: SimpleNamespace, U: np.ndarray, altitudes_m: list[float]) -> Batch:
        out = engine(case, U, altitudes_m)
        perturbed = np.any(U != 0.0, axis=1)
        out.east_m[perturbed, 0] = np.nan
        out.north_m[perturbed, 0] = np.nan
        return out

    res = run_montecarlo(fake_case(never_crosses_top), 50, [9000.0], seed=0)
    assert res.cloud(9000.0).stats.n_points == 0
    assert res.cloud(9000.0).n_not_crossed == 50 - res.n_failed
    json.dumps(res.to_json(), allow_nan=False)
    json.dumps(build_geojson(res, fake_lonlat), allow_nan=False)
