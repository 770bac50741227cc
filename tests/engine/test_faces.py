"""The faces method against maps whose image is known: a zonotope, an annular sector, a crescent, an
annulus with a hole, and a shape whose hole closes between two rings (interpolation)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import shapely

from app.engine import MapParameter
from app.engine.errors import CaseError
from app.engine.reach import LinearMap, TubeSettings, compute_tube
from app.engine.reach.accuracy import accuracy_figures
from app.engine.reach.facemesh import FaceMesh
from app.engine.reach.faces import additivity_runs, base_nodes
from app.engine.reach.polar import PolarMap, PolarShape
from app.engine.region import Region


def _tube(model: Any, **job: Any) -> Any:
    settings = TubeSettings.from_job(model, {"n": 0, **job})
    assert settings.method == "faces"
    return compute_tube(model, settings)


def _box_sample(model: Any, altitude_m: float, n: int = 200) -> np.ndarray:
    """A dense grid over the whole (2-D) box, simulated: reachable points the method never saw."""
    hw = np.array([p.half_width for p in model.uncertainty])
    g = np.linspace(-1.0, 1.0, n)
    a, b = np.meshgrid(g, g)
    U = np.zeros((a.size, len(hw)))
    U[:, 0], U[:, 1] = a.ravel() * hw[0], b.ravel() * hw[1]
    res = model.simulate_batch(U, [altitude_m])
    return np.column_stack([res.east_m[:, 0], res.north_m[:, 0]])


def test_base_mesh_counts_the_2_skeleton() -> None:
    for d in (2, 3, 6):
        mesh = FaceMesh(d)
        assert len(mesh.faces) == math.comb(d, 2) * 2 ** (d - 2)
        # vertices, edge midpoints, face centres: each once, however many faces share it
        assert len(mesh.nodes) == base_nodes(d) == 2**d + d * 2 ** (d - 1) + math.comb(d, 2) * 2 ** (d - 2)


def test_a_halved_edge_is_on_every_face_that_shares_it() -> None:
    mesh = FaceMesh(4)
    edge_mid = (0, 4096, -4096, 4096)  # axis 0 free, the others at their bounds
    quarter = (2048, 4096, -4096, 4096)
    assert mesh.node(edge_mid) is not None
    k = mesh.add_node(quarter)
    faces_with_it = [f for f in range(len(mesh.faces)) if k in mesh.face_loop(f).tolist()]
    assert len(faces_with_it) == 3  # a box edge of a 4-box lies on d - 1 = 3 two-faces


def test_zonotope_is_traced_exactly() -> None:
    model = LinearMap(
        ((1.0, 2.0, 0.5, 0.0, 1.0), (0.0, 1.0, 2.0, 1.0, -1.0)),
        tuple(MapParameter(name, "u", 100.0) for name in "abcde"),
    )
    result = _tube(model, altitudes_m=[9000, 1000])
    assert result.method_metrics["converged"]
    assert result.simulations["total"] <= result.settings.budget
    for h in (9000.0, 1000.0):
        exact = shapely.Polygon(model.zonotope_m(h))
        region = result.tube.ring_at(h)
        assert isinstance(region, Region)
        figures = accuracy_figures(region.geometry, np.asarray(exact.exterior.coords), exact)
        assert figures["max_outside_m"] < 1e-6 and figures["missed_share"] < 1e-9
        assert figures["unreachable_share"] < 1e-9
        assert region.area_m2 == pytest.approx(exact.area, rel=1e-9)


@pytest.mark.parametrize(
    ("model", "holes"),
    [
        (PolarMap(half_span_deg=120.0), 0),  # a C: concave, not star-shaped about its nominal point
        (PolarMap(half_span_deg=150.0, top=PolarShape(taper=True), ground=PolarShape(taper=True)), 0),  # crescent
        (PolarMap(half_span_deg=180.0), 1),  # full annulus: one hole
    ],
    ids=["sector", "crescent", "annulus"],
)
def test_known_non_convex_images(model: PolarMap, holes: int) -> None:
    result = _tube(model, altitudes_m=[5000], tolerance_m=1.0)
    region = result.tube.ring_at(5000.0)
    exact = model.exact_image(5000.0)
    figures = accuracy_figures(region.geometry, _box_sample(model, 5000.0), exact)
    assert figures["outside_share"] == 0.0 and figures["max_outside_m"] < 2.0, figures
    assert figures["missed_share"] < 0.002 and figures["unreachable_share"] < 0.01, figures
    assert region.n_holes == holes and region.n_parts == 1
    # Not convex: the convex hull would claim far more than is reachable.
    assert exact.area < 0.8 * exact.convex_hull.area
    origin = shapely.Point(region.origin_east_m, region.origin_north_m)
    # Not star-shaped about O^H: the segment to some reachable point leaves the set.
    tip = model.simulate_batch(np.array([[0.0, -0.95 * model.half_span_deg]]), [5000.0])
    far = shapely.Point(tip.east_m[0, 0], tip.north_m[0, 0])
    assert not exact.buffer(1.0).contains(shapely.LineString([origin, far]))


def test_interpolation_between_rings_follows_a_hole_that_closes() -> None:
    """The band thickens and moves in as the capsule comes down: the hole closes at w = 0.8125.

    Job altitudes 9 km (hole) and the ground (none); in between the nodes move linearly, which is
    exact for this map, so the interpolated regions must be the exact images: a hole at 5 km, none
    at 1 km.
    """
    model = PolarMap(
        half_span_deg=180.0,
        top=PolarShape(radius_m=3000.0),
        ground=PolarShape(radius_m=1000.0, band_scale=4.0),
    )
    result = _tube(model, altitudes_m=[9000, 0], tolerance_m=1.0)
    assert result.tube.ring_at(9000.0).n_holes == 1 and result.tube.ring_at(0.0).n_holes == 0
    for h in (5000.0, 1000.0):
        w = model.weight(h)
        radius, half = 3000.0 - 2000.0 * w, 400.0 * (1.0 + 3.0 * w)
        outer, inner = radius + half, radius - half
        exact = shapely.Point(0, 0).buffer(outer, 4096)
        if inner > 0:
            exact = exact.difference(shapely.Point(0, 0).buffer(inner, 4096))
        region = result.tube.ring_at(h)
        assert region.n_holes == (1 if inner > 0 else 0), (h, region.n_holes)
        assert region.area_m2 == pytest.approx(exact.area, rel=0.005)
        figures = accuracy_figures(region.geometry, _box_sample(model, h, 120), exact)
        assert figures["max_outside_m"] < 3.0 and figures["missed_share"] < 0.005, (h, figures)


def test_the_budget_is_kept_and_a_short_one_names_its_minimum() -> None:
    model = PolarMap(half_span_deg=150.0, top=PolarShape(taper=True), ground=PolarShape(taper=True))
    small = TubeSettings.from_job(model, {"altitudes_m": [5000], "n": 0, "budget": 400, "tolerance_m": 0.1})
    result = compute_tube(model, small)
    assert result.simulations["total"] <= 400
    assert not result.method_metrics["converged"]  # 0.1 m is out of reach in 400 runs: said, not hidden
    with pytest.raises(CaseError) as err:
        TubeSettings.from_job(model, {"altitudes_m": [5000], "n": 0, "budget": 100})
    problem = err.value.problems[0]
    assert ".".join(map(str, problem.loc)) == "job.budget"
    assert str(2 + 256 + additivity_runs(2) + base_nodes(2)) in problem.message


@pytest.mark.parametrize(
    ("job", "field_name"),
    [
        ({"method": "faces", "population": 20}, "job.population"),
        ({"method": "moead", "tolerance_m": 1.0}, "job.tolerance_m"),
        ({"tolerance_m": 0.01}, "job.tolerance_m"),
        ({"parameters": ["radius_m"]}, "job.parameters"),
    ],
)
def test_bad_faces_jobs_name_the_field(job: dict[str, Any], field_name: str) -> None:
    with pytest.raises(CaseError) as err:
        TubeSettings.from_job(PolarMap(), {"altitudes_m": [5000], **job})
    assert field_name in [".".join(map(str, p.loc)) for p in err.value.problems], err.value.problems


def test_a_parameter_that_only_shifts_is_swept_not_meshed() -> None:
    """A C-shaped band moved east by a third parameter: swept by its segment (a Minkowski sum), and the
    region is the union of the band's translates (built here from 401 shifted copies of the exact image)."""
    from shapely import affinity

    model = PolarMap(half_span_deg=120.0, shifts_m=(500.0,))
    result = _tube(model, altitudes_m=[5000], tolerance_m=1.0)
    assert result.method_metrics["swept"] == ["shift_0"]
    assert result.method_metrics["additivity_deviation_m"]["shift_0"] < 1e-9
    assert len(result.method_metrics["mesh"]["parameters"]) == 2
    band = PolarMap(half_span_deg=120.0).exact_image(5000.0, n=4000)
    reference = shapely.union_all([affinity.translate(band, dx, 0.0) for dx in np.linspace(-500.0, 500.0, 401)])
    region = result.tube.ring_at(5000.0)
    figures = accuracy_figures(region.geometry, np.asarray(reference.exterior.coords), reference)
    assert figures["max_outside_m"] < 2.0 and figures["missed_share"] < 0.002, figures
    assert figures["unreachable_share"] < 0.01, figures


def test_failed_runs_are_left_out_of_the_region_and_counted() -> None:
    """Runs that fail (here: every point beyond 150 m of the centre, at the box's corners) are not
    landing points: their triangles are left out, the region stays inside the exact image, and the
    failures are counted in metrics.json."""
    model = LinearMap(
        ((1.0, 0.0, 0.5), (0.0, 1.0, 0.5)),
        tuple(MapParameter(name, "u", 100.0) for name in "abc"),
        fail_radius_m=150.0,
    )
    result = _tube(model, altitudes_m=[1000], budget=3000, tolerance_m=1.0)
    assert result.n_failed > 0
    region = result.tube.ring_at(1000.0)
    exact = shapely.Polygon(model.zonotope_m(1000.0))
    assert region.area_m2 > 0
    assert exact.buffer(1e-6).contains(region.geometry)  # never more than the map can reach
    s = model.scale(1000.0)
    reachable = shapely.Point(*(np.array(model.drift_m) * s)).buffer(150.0 * s, 256).intersection(exact)
    assert region.area_m2 <= reachable.area * 1.001  # and nothing from beyond the failures
