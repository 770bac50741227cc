"""Ring geometry: dominance filter, boundary candidates, radial resampling, interpolation, metrics.

Expected values are geometry worked out by hand (squares, circles, brute force), never taken from a run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.engine.errors import CaseError
from app.engine.tube import (
    Ring,
    Tube,
    angular_grid,
    boundary_candidates,
    frame_objectives,
    hull_area_m2,
    inside_share,
    nondominated_mask,
    polygon_area_m2,
    radial_profile,
    ring_from_points,
)


def _brute_nondominated(f1: np.ndarray, f2: np.ndarray) -> np.ndarray:
    n = len(f1)
    keep = np.ones(n, dtype=bool)
    for i in range(n):
        dominated = (f1 >= f1[i]) & (f2 >= f2[i]) & ((f1 > f1[i]) | (f2 > f2[i]))
        keep[i] = not dominated.any()
    return keep


def test_nondominated_matches_brute_force() -> None:
    rng = np.random.default_rng(3)
    # Rounded values make ties on one objective common, the case a sweep gets wrong most easily.
    f1 = np.round(rng.normal(size=400), 1)
    f2 = np.round(rng.normal(size=400), 1)
    got = nondominated_mask(f1, f2)
    want = _brute_nondominated(f1, f2)
    # Exact duplicates keep a single representative; compare the distinct kept points.
    assert {(a, b) for a, b in zip(f1[got], f2[got], strict=True)} == {
        (a, b) for a, b in zip(f1[want], f2[want], strict=True)
    }
    assert got.sum() == len({(a, b) for a, b in zip(f1[want], f2[want], strict=True)})


def test_nondominated_ignores_nan() -> None:
    keep = nondominated_mask(np.array([np.nan, 1.0, 0.0]), np.array([5.0, 1.0, 0.0]))
    assert keep.tolist() == [False, True, False]


def test_frame_objectives_quadrants_and_rotation() -> None:
    de, dn = np.array([1.0]), np.array([0.0])
    assert [float(v[0]) for v in frame_objectives(de, dn, 0.0, 1)] == [1.0, 0.0]
    assert [float(v[0]) for v in frame_objectives(de, dn, 0.0, 3)] == [-1.0, -0.0]
    # Axes turned 45 degrees clockwise: due east lies at +45 deg from x' towards -y'... i.e. x' = y' * -1.
    x, y = frame_objectives(de, dn, 45.0, 1)
    assert x[0] == pytest.approx(math.sqrt(0.5))
    assert y[0] == pytest.approx(math.sqrt(0.5))
    # Due north in the rotated frame: x' = -sin 45, y' = cos 45.
    x, y = frame_objectives(np.array([0.0]), np.array([1.0]), 45.0, 1)
    assert (x[0], y[0]) == pytest.approx((-math.sqrt(0.5), math.sqrt(0.5)))


def test_candidates_keep_circle_drop_interior() -> None:
    rng = np.random.default_rng(0)
    t = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    r_in = 0.9 * np.sqrt(rng.random(2000))
    t_in = rng.random(2000) * 2 * np.pi
    e = np.r_[np.cos(t), r_in * np.cos(t_in)] + 10.0
    n = np.r_[np.sin(t), r_in * np.sin(t_in)] - 4.0
    idx = boundary_candidates(e, n, 10.0, -4.0)
    # Every circle point has its outward normal inside some quadrant cone: all kept, no interior point.
    assert set(idx.tolist()) == set(range(720))


def test_radial_profile_of_square() -> None:
    a = 2.0
    corners = np.array([[a, a], [-a, a], [-a, -a], [a, -a]])
    theta = np.arctan2(corners[:, 1], corners[:, 0])
    order = np.argsort(theta)
    grid = angular_grid(360)
    r = radial_profile(theta[order], np.hypot(corners[order, 0], corners[order, 1]), grid)
    want = a / np.maximum(np.abs(np.cos(grid)), np.abs(np.sin(grid)))
    np.testing.assert_allclose(r, want, rtol=1e-12)


def test_radial_profile_collapses_when_origin_outside() -> None:
    # Two vertices 90 deg apart leave a 270 deg gap: the origin is not enclosed.
    r = radial_profile(np.array([0.0, math.pi / 2]), np.array([1.0, 1.0]), np.array([math.pi]))
    assert r[0] == 0.0


def test_ring_of_regular_polygon_area_and_orientation() -> None:
    k = 12
    t = np.arange(k) * 2 * np.pi / k + 0.1
    e, n = 3.0 * np.cos(t) + 100.0, 3.0 * np.sin(t) + 50.0
    ring = ring_from_points(500.0, e, n, 100.0, 50.0, n_angles=720)
    want = 0.5 * k * 9.0 * math.sin(2 * math.pi / k)
    # Resampled on 720 angles, the ring keeps the polygon's 12 corners only to within the grid step.
    assert ring.area_m2 == pytest.approx(want, rel=2e-3)
    assert ring.area_m2 <= want * (1 + 1e-12)
    assert polygon_area_m2(ring.east_m, ring.north_m) > 0  # counter-clockwise
    assert ring.east_m.shape == (720,)


def test_hidden_point_does_not_notch_the_ring() -> None:
    # A square's corners plus one point just inside an edge, at nearly the angle of an edge point.
    e = np.array([1.0, -1.0, -1.0, 1.0, 1.0, 0.9])
    n = np.array([1.0, 1.0, -1.0, -1.0, 0.0, 0.001])
    ring = ring_from_points(0.0, e, n, 0.0, 0.0, n_angles=360)
    assert ring.area_m2 == pytest.approx(4.0, rel=1e-9)


def test_tube_interpolates_centre_and_radius_linearly() -> None:
    grid = angular_grid(90)
    lo = Ring(1000.0, 0.0, 0.0, grid, np.full(90, 100.0))
    hi = Ring(5000.0, 400.0, -200.0, grid, np.full(90, 300.0))
    tube = Tube.from_rings([hi, lo])
    mid = tube.ring_at(2000.0)
    assert (mid.origin_east_m, mid.origin_north_m) == pytest.approx((100.0, -50.0))
    np.testing.assert_allclose(mid.radius_m, 150.0)
    assert mid.angles_rad.shape == grid.shape
    assert tube.ring_at(5000.0).radius_m[0] == 300.0
    assert tube.ring_at(1000.0).radius_m[0] == 100.0


@pytest.mark.parametrize("h", [999.0, 5000.5, math.nan])
def test_ring_at_outside_range_names_the_field(h: float) -> None:
    grid = angular_grid(16)
    tube = Tube.from_rings([Ring(1000.0, 0, 0, grid, np.ones(16)), Ring(5000.0, 0, 0, grid, np.ones(16))])
    with pytest.raises(CaseError) as err:
        tube.ring_at(h)
    assert err.value.field == "altitude_m"


def test_tube_refuses_mixed_grids() -> None:
    with pytest.raises(ValueError):
        Tube.from_rings(
            [Ring(1.0, 0, 0, angular_grid(16), np.ones(16)), Ring(2.0, 0, 0, angular_grid(32), np.ones(32))]
        )


def test_inside_share_and_hull_area() -> None:
    grid = np.arange(4) * (np.pi / 2)  # a diamond of "radius" 1
    ring = Ring(0.0, 0.0, 0.0, grid, np.ones(4))
    e = np.array([0.0, 0.4, 0.9, 0.5, np.nan])
    n = np.array([0.0, 0.4, 0.9, 0.5, 0.0])
    # (0.5, 0.5) lies on the edge and counts as inside; NaN points are not counted at all.
    assert inside_share(ring, e, n) == pytest.approx(3 / 4)
    assert hull_area_m2(np.array([0, 2, 2, 0, 1.0]), np.array([0, 0, 3, 3, 1.0])) == pytest.approx(6.0)
    assert hull_area_m2(np.array([0.0, 1.0]), np.array([0.0, 1.0])) == 0.0


def test_angular_grid_validation() -> None:
    with pytest.raises(CaseError):
        angular_grid(3)
