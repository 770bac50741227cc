"""The MOEA/D reachable tube: accuracy on maps with a known image, bookkeeping, validation, CE-5.

Truths are analytic (the zonotope image of a linear map, the annular sector of a polar map); the
tolerances are requirements stated here, not values read off a run.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
import shapely

from app.engine import MapParameter as UncertainParameter
from app.engine.errors import CaseError
from app.engine.reach import (
    LinearMap,
    Subproblem,
    SubproblemResult,
    TubeSettings,
    assemble_tube,
    compute_tube,
    plan_tube,
    solve_subproblem,
    solve_subproblems,
)
from app.engine.tube import polygon_area_m2, radial_profile

SIX = (("a", 15.0), ("b", 5.0), ("c", 30.0), ("d", 500.0), ("e", 4.0), ("f", 300.0))
# Metres per unit of each parameter: generators of very different lengths and directions.
MATRIX = ((40.0, 30.0, -10.0, 1.0, 50.0, 1.0), (80.0, -20.0, 15.0, 0.5, -30.0, 0.0))


def linear_map(**kw: Any) -> LinearMap:
    return LinearMap(MATRIX, tuple(UncertainParameter(n, "u", hw) for n, hw in SIX), **kw)


def _polygon(ring: Any) -> shapely.Polygon:
    return shapely.Polygon(np.column_stack([ring.east_m, ring.north_m]))


def _true_radius(vertices: np.ndarray, ring: Any) -> np.ndarray:
    d = vertices - [ring.origin_east_m, ring.origin_north_m]
    th = np.arctan2(d[:, 1], d[:, 0])
    order = np.argsort(th)
    return radial_profile(th[order], np.hypot(d[order, 0], d[order, 1]), ring.angles_rad)


def test_zonotope_ring_matches_the_exact_image() -> None:
    """Random start, population 40, 40 generations (1/12 of the paper's effort per altitude).

    Tolerance: ring area within 2 % of the zonotope's, symmetric difference under 2 % of it, no
    vertex outside it (every ring vertex lies on a chord between reachable points of a convex set),
    mean radial error under 1 % of the largest radius. The tips of the zonotope's sharpest corners
    are images of single corners of the 6-D box, the last points a random start reaches: there the
    radial error may reach 10 %.
    """
    m = linear_map()
    s = TubeSettings.from_job(m, {"altitudes_m": [1000], "parameters": list("abcdef"), "population": 40,
                                  "generations": 40, "n": 0})  # fmt: skip
    ring = compute_tube(m, s, workers=1).tube.rings[0]
    z = m.zonotope_m(1000.0)
    true, poly = shapely.Polygon(z), _polygon(ring)
    assert 0.98 <= poly.area / true.area <= 1.0 + 1e-9
    assert poly.symmetric_difference(true).area / true.area < 0.02
    assert true.buffer(1e-6 * math.sqrt(true.area)).contains(poly)
    err = np.abs(ring.radius_m - _true_radius(z, ring))
    assert err.mean() < 0.01 * ring.radius_m.max()
    assert err.max() < 0.10 * ring.radius_m.max()


def test_seeded_start_beats_random_start_at_a_small_budget() -> None:
    """A zonotope's vertices are images of box corners and its edges images of box edges. At
    population 29 and 15 generations (the per-subproblem share of a 20,000-simulation CE-5 job), the
    corner seeds must reach 95 % of the exact area and corners + edge midpoints 98 %, each more than the
    random start (which needs generations just to get near the boundary)."""
    m = linear_map()
    areas = {}
    for initial in ("random", "corners", "edges"):
        s = TubeSettings.from_job(m, {"altitudes_m": [1000], "population": 29, "generations": 15, "n": 0,
                                      "initial": initial})  # fmt: skip
        areas[initial] = _polygon(compute_tube(m, s, workers=1).tube.rings[0]).area
    true = shapely.Polygon(m.zonotope_m(1000.0)).area
    assert 0.95 * true <= areas["corners"] <= true * (1 + 1e-9)
    assert 0.98 * true <= areas["edges"] <= true * (1 + 1e-9)
    assert areas["random"] < areas["corners"] < areas["edges"]


@dataclass(frozen=True)
class PolarMap:
    """u = (dr, dtheta) -> (R + dr)(cos dtheta, sin dtheta): an annular sector, concave inner arc."""

    radius_m: float = 1000.0
    uncertainty: tuple[Any, ...] = (UncertainParameter("dr", "m", 300.0), UncertainParameter("dt", "rad", 0.5))
    ground_altitude_m: float = 0.0
    deployment: Any = field(default_factory=lambda: SimpleNamespace(altitude_m=10_000.0))

    def simulate_batch(self, U: np.ndarray, altitudes_m: list[float]) -> Any:
        r, t = self.radius_m + U[:, 0], U[:, 1]
        ones = np.ones(len(altitudes_m))
        e, n = (r * np.cos(t))[:, None] * ones, (r * np.sin(t))[:, None] * ones
        return SimpleNamespace(east_m=e, north_m=n, time_s=0 * e, failed=np.zeros(len(U), dtype=bool))

    def nominal_track(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.array([self.radius_m]), np.array([0.0]), np.array([0.0])

    def enu_to_lonlat(self, e: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return e, n


def test_concave_inner_arc_of_a_sector_is_recovered() -> None:
    """The eight fronts reach into the concave inner arc: area within 1 % of the sector's, and the
    ring does not bridge the concavity (area outside the sector under 0.5 % of it)."""
    pm = PolarMap()
    s = TubeSettings.from_job(pm, {"altitudes_m": [500], "population": 20, "generations": 20, "n": 0,
                                   "parameters": ["dr", "dt"]})  # fmt: skip
    ring = compute_tube(pm, s, workers=1).tube.rings[0]
    t = np.linspace(-0.5, 0.5, 2000)
    outer = np.column_stack([1300 * np.cos(t), 1300 * np.sin(t)])
    inner = np.column_stack([700 * np.cos(t[::-1]), 700 * np.sin(t[::-1])])
    true, poly = shapely.Polygon(np.r_[outer, inner]), _polygon(ring)
    assert abs(poly.area / true.area - 1) < 0.01
    assert poly.difference(true).area / true.area < 0.005


@dataclass
class CountingMap:
    """A LinearMap that records every simulate_batch call (single process only)."""

    inner: LinearMap
    calls: list[tuple[np.ndarray, tuple[float, ...]]] = field(default_factory=list)

    @property
    def uncertainty(self) -> tuple[Any, ...]:
        return self.inner.uncertainty

    @property
    def ground_altitude_m(self) -> float:
        return self.inner.ground_altitude_m

    @property
    def deployment(self) -> Any:
        return self.inner.deployment

    def simulate_batch(self, U: np.ndarray, altitudes_m: list[float]) -> Any:
        self.calls.append((np.array(U), tuple(altitudes_m)))
        return self.inner.simulate_batch(U, altitudes_m)

    def nominal_track(self) -> Any:
        self.calls.append((np.zeros((1, len(self.uncertainty))), ()))
        return self.inner.nominal_track()

    def enu_to_lonlat(self, e: np.ndarray, n: np.ndarray) -> Any:
        return self.inner.enu_to_lonlat(e, n)


def test_simulations_are_counted_honestly_and_never_repeated() -> None:
    cm = CountingMap(linear_map())
    alts = [9000.0, 5000.0, 1000.0]
    s = TubeSettings.from_job(cm, {"altitudes_m": alts, "population": 12, "generations": 4, "n": 50})
    res = compute_tube(cm, s, workers=1)
    rows = sum(len(U) for U, _ in cm.calls)
    assert res.simulations["total"] == rows
    assert res.metrics()["simulations"] == rows
    assert res.evaluations == s.n_subproblems * 12 * 5
    # One simulation serves all altitudes: every optimiser call records all of them.
    opt_calls = [(U, a) for U, a in cm.calls if a and len(U) != 51]
    assert all(sorted(a, reverse=True)[:3] == alts for _, a in opt_calls)
    # Cache by vector: no optimiser vector is simulated twice (the MC and the plan's nominal aside).
    opt_U = np.vstack([U for U, a in cm.calls[1:] if a and len(U) != 51])
    assert len(np.unique(opt_U, axis=0)) == len(opt_U) == res.simulations["subproblems"]


def test_seeded_budget_run_stays_within_budget_and_counts_every_simulation() -> None:
    cm = CountingMap(linear_map())
    s = TubeSettings.from_job(cm, {"altitudes_m": [9000, 1000], "budget": 12_000, "n": 100, "method": "moead"})
    assert s.initial == "edges" and s.n_seeds == 256
    res = compute_tube(cm, s, workers=1)
    rows = sum(len(U) for U, _ in cm.calls)
    assert res.simulations["total"] == rows <= s.max_simulations <= 12_000
    assert res.simulations["seeds"] == 256


def test_seed_designs() -> None:
    from app.engine.reach import seed_count, seed_design

    for d in (1, 2, 3, 6):
        corners, edges = seed_design("corners", d), seed_design("edges", d)
        assert corners.shape == (2**d, d) == (seed_count("corners", d), d)
        assert edges.shape == (2**d + d * 2 ** (d - 1), d) == (seed_count("edges", d), d)
        assert len(np.unique(edges, axis=0)) == len(edges)
        assert np.all(np.abs(corners) == 1)
        # Beyond the corners: one coordinate at 0 (the edge midpoint), the rest at the bounds.
        zeros = (edges[2**d :] == 0).sum(axis=1)
        assert np.all(zeros == 1) and np.all(np.abs(edges[2**d :]).sum(axis=1) == d - 1)
    assert seed_design("random", 6).shape == (0, 6)


def test_same_seed_same_ring_any_worker_count_other_seed_differs() -> None:
    m = linear_map()
    job = {"altitudes_m": [8000, 2000], "population": 10, "generations": 3, "n": 0, "seed": 7}
    s = TubeSettings.from_job(m, job)
    a = compute_tube(m, s, workers=1)
    b = compute_tube(m, s, workers=1)
    c = compute_tube(m, s, workers=2)  # two spawned processes, each its own cache
    for ra, rb, rc in zip(a.tube.rings, b.tube.rings, c.tube.rings, strict=True):
        np.testing.assert_array_equal(ra.radius_m, rb.radius_m)
        np.testing.assert_array_equal(ra.radius_m, rc.radius_m)
    d = compute_tube(m, TubeSettings.from_job(m, {**job, "seed": 8}), workers=1)
    assert any(not np.array_equal(ra.radius_m, rd.radius_m) for ra, rd in zip(a.tube.rings, d.tube.rings, strict=True))


def test_plan_has_eight_distinct_subproblems_per_altitude() -> None:
    m = linear_map()
    s = TubeSettings.from_job(m, {"altitudes_m": [9000, 3000], "population": 10, "generations": 1, "n": 0})
    subs = plan_tube(m, s)
    assert len(subs) == 16 == s.n_subproblems
    for ai in range(2):
        mine = [(x.frame_deg, x.quadrant) for x in subs if x.altitude_index == ai]
        assert sorted(mine) == sorted((f, q) for f in (0.0, 45.0) for q in (1, 2, 3, 4))
    assert len({x.seed for x in subs}) == 16
    nominal = m.simulate_batch(np.zeros((1, 6)), [9000.0, 3000.0])
    assert subs[0].origins_east_m == pytest.approx(tuple(nominal.east_m[0]))
    assert subs[0].lower == tuple(-hw for _, hw in SIX)


def test_steps_round_trip_through_json() -> None:
    m = linear_map()
    s = TubeSettings.from_job(m, {"altitudes_m": [9000, 3000], "population": 10, "generations": 1, "n": 20,
                                  "initial": "corners"})  # fmt: skip
    assert TubeSettings.from_dict(json.loads(json.dumps(s.to_dict()))) == s
    subs = plan_tube(m, s)
    back = [Subproblem.from_dict(json.loads(json.dumps(x.to_dict(), allow_nan=False))) for x in subs]
    assert back == subs
    results = solve_subproblems(m, back)
    again = [SubproblemResult.from_dict(json.loads(json.dumps(r.to_dict(), allow_nan=False))) for r in results]
    for r, q in zip(results, again, strict=True):
        np.testing.assert_array_equal(r.candidates_east_m, q.candidates_east_m)
        np.testing.assert_array_equal(r.candidates_u, q.candidates_u)
    # The fanned-out path (one subproblem at a time, as a Celery task would) gives the same tube.
    single = [solve_subproblem(m, x) for x in back]
    t1 = assemble_tube(m, s, again)
    t2 = assemble_tube(m, s, single)
    for r1, r2 in zip(t1.tube.rings, t2.tube.rings, strict=True):
        np.testing.assert_array_equal(r1.radius_m, r2.radius_m)


def test_failed_runs_are_scored_as_nominal_and_kept_out_of_rings() -> None:
    fail_r = 400.0
    m = linear_map(fail_radius_m=fail_r)
    s = TubeSettings.from_job(m, {"altitudes_m": [0], "population": 20, "generations": 5, "n": 0})
    res = compute_tube(m, s, workers=1)
    assert res.n_failed > 0
    ring = res.tube.rings[0]
    # Only runs within fail_r of the nominal (scale 1 at the ground) are data.
    assert ring.radius_m.max() <= fail_r + 1e-6


def test_interpolated_ring_matches_the_exact_image_between_altitudes() -> None:
    """The linear map's image at H is the ground image scaled by (top - H) / (top - ground) about the
    origin, and so is O^H; the ring at 5000 m interpolated between 8000 and 2000 m must therefore be
    the exact image's similar copy: same area ratio to the exact image as the computed rings."""
    m = linear_map()
    s = TubeSettings.from_job(m, {"altitudes_m": [8000, 2000], "population": 12, "generations": 3, "n": 0})
    res = compute_tube(m, s, workers=1)
    ratios = [_polygon(res.ring(h)).area / shapely.Polygon(m.zonotope_m(h)).area for h in (8000.0, 5000.0, 2000.0)]
    assert ratios[0] == pytest.approx(ratios[2], rel=1e-9)
    assert ratios[1] == pytest.approx(ratios[0], rel=1e-9)
    mid = res.ring(5000.0)
    assert (mid.origin_east_m, mid.origin_north_m) == pytest.approx((1000.0, 250.0))
    assert mid.angles_rad.shape == (360,)


def test_geojson_contract() -> None:
    m = linear_map()
    alts = [9000.0, 5000.0, 1000.0]
    s = TubeSettings.from_job(m, {"altitudes_m": alts, "population": 10, "generations": 1, "n": 100})
    fc = compute_tube(m, s, workers=1).to_geojson(m)
    json.dumps(fc, allow_nan=False)
    kinds = [f["properties"]["kind"] for f in fc["features"]]
    assert kinds.count("ring") == 3 and kinds.count("nominal") == 1 and kinds.count("landing") == 1
    assert kinds.count("montecarlo") == 3
    rings = [f for f in fc["features"] if f["properties"]["kind"] == "ring"]
    assert [f["properties"]["altitude_m"] for f in rings] == alts
    for f in rings:
        assert f["geometry"]["type"] == "Polygon"
        ring = np.array(f["geometry"]["coordinates"][0])
        assert ring.shape == (361, 2)
        assert np.array_equal(ring[0], ring[-1])
        assert polygon_area_m2(ring[:-1, 0], ring[:-1, 1]) > 0  # counter-clockwise in lon/lat
        p = f["properties"]
        for key in ("ring_area_m2", "mc_inside_share", "area_over_mc_hull", "nominal_lonlat"):
            assert key in p
        assert 0.0 <= p["mc_inside_share"] <= 1.0
    mc = [f for f in fc["features"] if f["properties"]["kind"] == "montecarlo"]
    assert all(f["geometry"]["type"] == "MultiPoint" and "altitude_m" in f["properties"] for f in mc)


# --------------------------------------------------------------------------------------------------
# Validation (CE-5 case: the real parameter names, ground and deployment)
# --------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ce5() -> Any:
    from app.engine import load_case

    return load_case("ce5")


@pytest.mark.parametrize(
    ("job", "field_name"),
    [
        ({"altitudes_m": [9000, 12000]}, "job.altitudes_m[1]"),
        ({"altitudes_m": [500]}, "job.altitudes_m[0]"),
        # Deployment is at 11 km +- 500 m: a descent deployed at 10.5 km never crosses 10.7 km.
        ({"altitudes_m": [10700]}, "job.altitudes_m[0]"),
        ({"altitudes_m": []}, "job.altitudes_m"),
        ({"altitudes_m": [5000, 5000]}, "job.altitudes_m[1]"),
        ({"parameters": []}, "job.parameters"),
        ({"parameters": ["wind_speed_pct", "gravity"]}, "job.parameters[1]"),
        ({"population": 5}, "job.population"),
        ({"population": 5000}, "job.population"),
        ({"generations": 0}, "job.generations"),
        ({"generations": 1.5}, "job.generations"),
        ({"budget": 500}, "job.budget"),
        ({"n": -1}, "job.n"),
        ({"initial": "sobol"}, "job.initial"),
        ([["population", 50]], "job"),  # not an object (dict() would have accepted the pairs)
        ("population=50", "job"),
    ],
)
def test_bad_jobs_name_the_field(ce5: Any, job: Any, field_name: str) -> None:
    with pytest.raises(CaseError) as err:
        TubeSettings.from_job(ce5, job)
    assert err.value.field == field_name


def test_the_paper_settings_when_named(ce5: Any) -> None:
    s = TubeSettings.from_job(ce5, {"population": 200, "generations": 100})
    assert s.method == "moead"
    assert s.altitudes_m == (9000.0, 7000.0, 5000.0, 3000.0, 1000.0)
    assert s.parameters == ("wind_direction_deg", "wind_speed_pct", "density_pct", "deployment_altitude_m",
                            "drag_area_m2", "east_offset_m")  # fmt: skip
    assert (s.population, s.generations, s.initial, s.n_subproblems) == (200, 100, "random", 40)
    assert s.planned_evaluations == 40 * 200 * 101
    assert s.budget is None and s.budget_note == ""


def test_the_default_job_is_the_default_budget(ce5: Any) -> None:
    """No settings: the faces method at its default budget. moead named with no budget, population or
    generations: its reduced run of DEFAULT_TUBE_BUDGET, not the paper's."""
    from app.spec import DEFAULT_FACES_BUDGET, DEFAULT_TUBE_BUDGET, JobSettings

    faces = TubeSettings.from_job(ce5, {})
    assert faces.method == "faces" and faces.budget == faces.max_simulations == DEFAULT_FACES_BUDGET
    assert faces.budget_note.startswith("default budget")
    s = TubeSettings.from_job(ce5, {"method": "moead"})
    assert s.method == "moead" and s.budget == DEFAULT_TUBE_BUDGET
    assert s == TubeSettings.from_job(ce5, {"budget": DEFAULT_TUBE_BUDGET, "method": "moead"}).model_copy(
        update={"budget_note": s.budget_note}
    )
    assert s.budget_note.startswith("default budget") and s.max_simulations <= DEFAULT_TUBE_BUDGET
    # A population or generations alone is a run the job chose: no default budget then.
    assert TubeSettings.from_job(ce5, {"population": 20}).budget is None
    assert TubeSettings.resolve(ce5, JobSettings(method="moead"), default_budget=None).population == 200


@pytest.mark.parametrize("budget", [5_000, 20_000, 100_000])
def test_budget_bounds_every_simulation(ce5: Any, budget: int) -> None:
    s = TubeSettings.from_job(ce5, {"budget": budget, "method": "moead"})
    assert s.max_simulations <= budget
    assert s.population >= 10 and s.generations >= 1
    assert s.budget_note and s.initial != "random"
    assert 0 < s.n_seeds <= 0.05 * budget


def test_budget_with_given_population_stops_early(ce5: Any) -> None:
    s = TubeSettings.from_job(ce5, {"budget": 20_000, "population": 20})
    assert s.population == 20
    assert s.max_simulations <= 20_000
    assert "early stop" in s.budget_note


def test_ce5_small_budget_ring_contains_the_monte_carlo_cloud(ce5: Any) -> None:
    """CE-5, 6 parameters, 64 corners + 720 optimiser evaluations: >= 99 % of 600 Monte Carlo points
    (all ten parameters varied, independent seed) inside the ring at every altitude."""
    s = TubeSettings.from_job(ce5, {"population": 10, "generations": 2, "initial": "corners", "n": 600,
                                    "altitudes_m": [9000, 5000, 1000]})  # fmt: skip
    res = compute_tube(ce5, s)
    for m in res.altitude_metrics:
        assert m.mc_points >= 594
        assert m.mc_inside_share >= 0.99, m
        assert m.area_over_mc_hull >= 1.0


@pytest.mark.slow
def test_paper_settings_on_the_zonotope() -> None:
    """Population 200, 100 generations, random start: ring area within 0.1 % of the exact image."""
    m = linear_map()
    s = TubeSettings.from_job(m, {"altitudes_m": [1000], "parameters": list("abcdef"), "n": 0, "population": 200,
                                  "generations": 100})  # fmt: skip
    ring = compute_tube(m, s).tube.rings[0]
    true = shapely.Polygon(m.zonotope_m(1000.0))
    assert 0.999 <= _polygon(ring).area / true.area <= 1.0 + 1e-9
