"""Hazard zones: reachability, altitudes passed over, landing probability with its exact
(Clopper-Pearson) interval, and closest approach, on geometry whose answer is known."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import shapely
from shapely.geometry import Point, Polygon, box

from app.engine import MapParameter
from app.engine.live.zones import clopper_pearson_interval, lonlat_to_local, zone_reports
from app.engine.reach import LinearMap, TubeSettings, compute_tube
from app.spec.zones import ZoneCollection


def test_clopper_pearson_known_values_and_edges() -> None:
    # k = 0: the upper bound solves (1 - p)^n = 0.025; k = n: the lower bound solves p^n = 0.025.
    lo, hi = clopper_pearson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 10), rel=1e-9)  # 0.30850
    lo, hi = clopper_pearson_interval(10, 10)
    assert hi == 1.0 and lo == pytest.approx(0.025 ** (1 / 10), rel=1e-9)  # 0.69150
    # k = 1: the lower bound solves 1 - (1 - p)^n = 0.025 (the far zone's case: n = 2,000).
    lo, hi = clopper_pearson_interval(1, 2000)
    assert lo == pytest.approx(1 - 0.975 ** (1 / 2000), rel=1e-9)  # 1.266e-5
    assert lo < 8e-5 < hi  # the p Wilson's k = 1 lower bound lay above
    # Published: 5 of 10 gives (0.1871, 0.8129) (e.g. Clopper & Pearson 1934 tables; R binom.test).
    lo, hi = clopper_pearson_interval(5, 10)
    assert (lo, hi) == (pytest.approx(0.187086, abs=1e-6), pytest.approx(0.812914, abs=1e-6))
    assert all(math.isnan(v) for v in clopper_pearson_interval(0, 0))
    assert clopper_pearson_interval(0, 300)[0] == 0.0 and clopper_pearson_interval(300, 300)[1] == 1.0  # exact
    with pytest.raises(ValueError):
        clopper_pearson_interval(11, 10)
    with pytest.raises(ValueError):
        clopper_pearson_interval(-1, 10)


def test_clopper_pearson_is_monotone_and_holds_its_estimate() -> None:
    for n in (1, 7, 50, 2000):
        bounds = np.array([clopper_pearson_interval(k, n) for k in range(n + 1)])
        lo, hi = bounds[:, 0], bounds[:, 1]
        assert np.all(np.diff(lo) > 0) and np.all(np.diff(hi) > 0)  # strictly increasing in k
        assert np.all(lo <= np.arange(n + 1) / n) and np.all(np.arange(n + 1) / n <= hi)
        assert np.all((lo >= 0) & (hi <= 1) & (lo < hi))
        # Symmetric: k and n - k give mirrored intervals.
        assert np.allclose(lo, 1 - hi[::-1], rtol=0, atol=1e-12)
    # A higher confidence widens the interval on both sides.
    for k, n in ((0, 10), (3, 40), (1, 2000), (1000, 2000)):
        lo90, hi90 = clopper_pearson_interval(k, n, 0.90)
        lo95, hi95 = clopper_pearson_interval(k, n)
        lo99, hi99 = clopper_pearson_interval(k, n, 0.99)
        assert lo99 <= lo95 <= lo90 and hi90 < hi95 < hi99
        assert (lo99 < lo95 < lo90) or k == 0


@pytest.mark.parametrize(("p", "n"), [(1e-4, 2000), (8e-5, 2000), (0.02, 500), (0.5, 2000), (0.9995, 2000), (0.3, 7)])
def test_clopper_pearson_coverage_on_simulated_binomials(p: float, n: int) -> None:
    # Binomial draws at a known p: the share of intervals holding p is at least 95 %, give or take
    # the draws' own Monte Carlo error (20,000 draws: standard error 0.15 points; allow 4 of them).
    draws = 20_000
    ks = np.random.default_rng(14).binomial(n, p, size=draws)
    uniq, counts = np.unique(ks, return_counts=True)
    covered = sum(c for k, c in zip(uniq, counts, strict=True) if _holds(int(k), n, p))
    tolerance = 4 * math.sqrt(0.95 * 0.05 / draws)
    assert covered / draws >= 0.95 - tolerance


def _holds(k: int, n: int, p: float) -> bool:
    lo, hi = clopper_pearson_interval(k, n)
    return lo <= p <= hi


def test_clopper_pearson_exact_coverage_over_p() -> None:
    # The exact coverage sum_k Binom(k; n, p) [p in CI(k)] is at least 95 % at every p (this is
    # where the Wilson interval failed: about 85 % at p = 8e-5, n = 2,000).
    from scipy.stats import binom

    for n in (20, 2000):
        bounds = np.array([clopper_pearson_interval(k, n) for k in range(n + 1)])
        ks = np.arange(n + 1)
        for p in np.r_[np.geomspace(1e-5, 0.5, 60), 1 - np.geomspace(1e-5, 0.5, 30)]:
            inside = (bounds[:, 0] <= p) & (p <= bounds[:, 1])
            assert float(binom.pmf(ks[inside], n, p).sum()) >= 0.95 - 1e-9, (n, p)


def test_zone_reports_on_circles_and_squares() -> None:
    ground = Point(0.0, 0.0).buffer(1000.0, 64)  # vertices at 0, 90, 180, 270 degrees exactly
    high = Point(0.0, 2000.0).buffer(500.0, 64)
    zones = {
        "inside": box(-100, -100, 100, 100),
        "east": box(1500, -100, 1700, 100),  # 500 m east of the ground ring
        "under the 5 km ring": box(-50, 1950, 50, 2050),  # 950 m north of the ground ring
        "straddling": box(900, -50, 1100, 50),
    }
    # Landings on a 10 m grid over the ground disc: the count inside each zone is known.
    g = np.arange(-995.0, 1000.0, 10.0)
    ge, gn = (a.ravel() for a in np.meshgrid(g, g))
    keep = np.hypot(ge, gn) < 1000.0
    ge, gn = ge[keep], gn[keep]
    reports = zone_reports(
        list(zones),
        list(zones.values()),
        [5000.0, 1000.0],
        [high, ground],
        1000.0,
        np.r_[ge, np.nan],
        np.r_[gn, np.nan],
    )
    by = {r.name: r for r in reports}
    assert by["inside"].reachable and by["inside"].closest_m is None
    assert by["inside"].altitudes_m == (1000.0,)
    assert by["inside"].n_samples == ge.size  # the NaN (a failed run) is not a sample
    assert by["inside"].n_inside == 400  # 20 x 20 grid points in the 200 m square
    lo, hi = by["inside"].probability_ci  # type: ignore[misc]
    assert lo < by["inside"].probability == 400 / ge.size < hi  # type: ignore[operator]
    assert by["east"].reachable is False and by["east"].closest_m == pytest.approx(500.0, abs=1e-6)
    assert by["east"].probability == 0.0 and by["east"].probability_ci[0] == 0.0  # type: ignore[index]
    assert by["east"].altitudes_m == ()
    under = by["under the 5 km ring"]
    assert under.reachable is False and under.altitudes_m == (5000.0,)
    assert under.closest_m == pytest.approx(950.0, abs=1e-6)
    assert by["straddling"].reachable and 0 < by["straddling"].n_inside < 200


def test_zone_reports_without_a_ground_ring_or_monte_carlo() -> None:
    ring = Point(0.0, 0.0).buffer(1000.0)
    (r,) = zone_reports(["z"], [box(0, 0, 10, 10)], [5000.0], [ring], 1000.0, None, None)
    assert r.reachable is None and r.closest_m is None and r.altitudes_m == (5000.0,)
    assert r.probability is None and r.probability_ci is None and r.n_samples == 0


def test_local_frame_inverse_is_exact() -> None:
    m = linear_map()
    e = np.array([0.0, 1234.5, -20_000.0])
    n = np.array([0.0, -777.0, 15_000.0])
    back = lonlat_to_local(m.enu_to_lonlat)(*m.enu_to_lonlat(e, n))
    np.testing.assert_allclose(back, [e, n], atol=1e-6)


SIX = (("a", 15.0), ("b", 5.0), ("c", 30.0), ("d", 500.0), ("e", 4.0), ("f", 300.0))
MATRIX = ((40.0, 30.0, -10.0, 1.0, 50.0, 1.0), (80.0, -20.0, 15.0, 0.5, -30.0, 0.0))


def linear_map() -> LinearMap:
    return LinearMap(MATRIX, tuple(MapParameter(n, "u", hw) for n, hw in SIX))


def zone_feature(m: LinearMap, name: str, poly: Polygon) -> dict[str, Any]:
    xy = np.asarray(poly.exterior.coords)
    lon, lat = m.enu_to_lonlat(xy[:, 0], xy[:, 1])
    ring = np.column_stack([lon, lat]).tolist()
    ring[-1] = ring[0]
    return {"type": "Feature", "properties": {"name": name}, "geometry": {"type": "Polygon", "coordinates": [ring]}}


def test_a_tube_reports_zones_whose_answer_the_exact_image_gives() -> None:
    m = linear_map()
    exact = shapely.Polygon(m.zonotope_m(0.0))  # the true reachable landing set
    nominal = Point(m.drift_m)
    far = box(exact.bounds[2] + 2000.0, 0.0, exact.bounds[2] + 2500.0, 500.0)
    zones = ZoneCollection.model_validate(
        {
            "type": "FeatureCollection",
            "features": [zone_feature(m, "nominal", nominal.buffer(300.0)), zone_feature(m, "far", far)],
        }
    )
    s = TubeSettings.from_job(
        m,
        {
            "altitudes_m": [5000, 0],
            "parameters": list("abcdef"),
            "population": 30,
            "generations": 20,
            "n": 2000,
            "seed": 4,
        },
    )
    s = s.model_copy(update={"zones": zones})
    fc = compute_tube(m, s, workers=1).to_geojson(m)
    zf = {f["properties"]["name"]: f["properties"] for f in fc["features"] if f["properties"]["kind"] == "zone"}
    assert zf["nominal"]["reachable"] is True and zf["nominal"]["closest_m"] is None
    assert 0.0 in zf["nominal"]["altitudes_m"] and zf["far"]["altitudes_m"] == []
    assert 0.0 < zf["nominal"]["probability"] < 1.0 and zf["nominal"]["n_samples"] == 2000
    lo, hi = zf["nominal"]["probability_ci"]
    assert lo < zf["nominal"]["probability"] < hi
    assert zf["far"]["reachable"] is False and zf["far"]["probability"] == 0.0
    # The ring lies inside the exact image and covers 98 % of it: its distance to the zone is the
    # exact distance, give or take the ring's shortfall at the zonotope's corner.
    true_distance = exact.distance(far)
    assert true_distance <= zf["far"]["closest_m"] <= true_distance * 1.05 + 1.0
    rings = [f for f in fc["features"] if f["properties"]["kind"] == "ring"]
    assert all("time_earliest_s" in r["properties"] for r in rings)
    levels = sorted({f["properties"]["level"] for f in fc["features"] if f["properties"]["kind"] == "probability"})
    assert levels == [0.5, 0.95, 0.997]


def test_a_faces_tube_samples_sobol_points_a_moead_tube_and_a_job_naming_one_keep_theirs() -> None:
    m = linear_map()
    base = {"altitudes_m": [5000, 0], "parameters": list("abcdef")}
    assert TubeSettings.from_job(m, base).mc_design == "sobol"
    assert TubeSettings.from_job(m, {**base, "population": 30, "generations": 5}).mc_design == "random"
    assert TubeSettings.from_job(m, {**base, "design": "random"}).mc_design == "random"
    assert TubeSettings.from_job(m, {**base, "method": "moead", "design": "sobol"}).mc_design == "sobol"


@pytest.mark.parametrize(("design", "lowest", "highest"), [("sobol", 0.0, 0.75), ("random", 0.7, 1.35)])
def test_the_spread_of_a_zone_probability_against_the_binomial_one(design: str, lowest: float, highest: float) -> None:
    # The binomial interval a zone reports is conservative for Sobol' points only if their estimate
    # spreads less than independent draws do: measured over 40 seeds on a zone across the cloud's
    # edge (p about 0.18), against the binomial standard deviation at the seeds' mean. The random
    # design checks the statistic itself (its ratio is 1 give or take the 40 seeds' luck, ~11 %;
    # measured 0.80 with these seeds, and 0.49 for Sobol').
    from app.engine.montecarlo import run_montecarlo

    m = linear_map()
    e0, n0 = m.drift_m
    n = 1000
    estimates = []
    for seed in range(40):
        land = run_montecarlo(m, n, [0.0], seed=seed, design=design).landing  # type: ignore[arg-type]
        inside = (land.east_m > e0 + 150.0) & (np.abs(land.north_m - n0) < 400.0)
        estimates.append(float(np.mean(inside)))
    p = float(np.mean(estimates))
    assert 0.1 < p < 0.9
    ratio = float(np.std(estimates, ddof=1)) / math.sqrt(p * (1 - p) / n)
    assert lowest <= ratio <= highest, ratio
