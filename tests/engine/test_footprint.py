"""Cloud statistics: probability ellipses, hulls and CEP against analytic facts."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from scipy import stats
from shapely.geometry import Polygon

from app.engine.footprint import (
    ELLIPSE_PROBABILITIES,
    cep_m,
    chi2_2_quantile,
    cloud_stats,
    concave_hull,
    convex_hull,
    ellipse_from_cov,
    inside_ellipse,
    ring_area_m2,
)

COV_M2 = np.array([[400.0**2, 0.6 * 400.0 * 150.0], [0.6 * 400.0 * 150.0, 150.0**2]])
MEAN_M = np.array([1200.0, -3400.0])


def signed_area(ring: np.ndarray) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))


def test_chi2_quantile_matches_scipy() -> None:
    for p in ELLIPSE_PROBABILITIES:
        assert chi2_2_quantile(p) == pytest.approx(stats.chi2.ppf(p, 2), rel=1e-12)
    # The "3 sigma" 99.73 % ellipse has radius 3.44 sigma, not 3 sigma.
    assert math.sqrt(chi2_2_quantile(0.9973)) == pytest.approx(3.44, abs=0.005)


@pytest.mark.parametrize("p", ELLIPSE_PROBABILITIES)
def test_ellipse_holds_its_probability_of_gaussian_samples(p: float) -> None:
    rng = np.random.default_rng(11)
    pts = rng.multivariate_normal(MEAN_M, COV_M2, size=100_000)
    ell = ellipse_from_cov(MEAN_M, COV_M2, p)
    exact = inside_ellipse(pts, MEAN_M, COV_M2, p).mean()
    polygon = shapely.contains_xy(Polygon(ell.ring_m), pts[:, 0], pts[:, 1]).mean()
    # 95 +- 1 % as the issue asks; each tolerance is about 6 binomial standard deviations.
    tol = {0.5: 0.01, 0.95: 0.01, 0.9973: 0.001}[p]
    assert exact == pytest.approx(p, abs=tol)
    # The drawn polygon (what the map shows) holds the same share as the exact ellipse.
    assert polygon == pytest.approx(exact, abs=0.002)


def test_ellipse_axes_orientation_and_winding() -> None:
    sigma_e, sigma_n = 300.0, 100.0
    cov = np.diag([sigma_e**2, sigma_n**2])
    ell = ellipse_from_cov(np.zeros(2), cov, 0.95)
    k = math.sqrt(stats.chi2.ppf(0.95, 2))
    assert ell.semi_major_m == pytest.approx(k * sigma_e)
    assert ell.semi_minor_m == pytest.approx(k * sigma_n)
    assert ell.azimuth_deg == pytest.approx(90.0)  # major axis east-west
    np.testing.assert_array_equal(ell.ring_m[0], ell.ring_m[-1])
    assert signed_area(ell.ring_m) > 0.0
    assert ring_area_m2(ell.ring_m) == pytest.approx(math.pi * ell.semi_major_m * ell.semi_minor_m, rel=1e-3)
    # Rotate the covariance to a north-east major axis: azimuth 45 deg.
    c, s = math.cos(math.radians(45.0)), math.sin(math.radians(45.0))
    rot = np.array([[c, -s], [s, c]])
    ell45 = ellipse_from_cov(np.zeros(2), rot @ cov @ rot.T, 0.5)
    assert ell45.azimuth_deg == pytest.approx(45.0)
    assert signed_area(ell45.ring_m) > 0.0


def test_cep_of_circular_gaussian() -> None:
    rng = np.random.default_rng(2)
    sigma = 250.0
    pts = rng.normal(0.0, sigma, size=(50_000, 2)) + np.array([10.0, 20.0])
    # For a circular Gaussian, CEP = sigma * sqrt(2 ln 2).
    assert cep_m(pts) == pytest.approx(sigma * math.sqrt(2.0 * math.log(2.0)), rel=0.02)
    # About a point 1 km away the 50 % circle must be much larger.
    assert cep_m(pts, np.array([1010.0, 20.0])) > 900.0


def test_convex_hull_contains_all_points_and_is_ccw() -> None:
    rng = np.random.default_rng(4)
    pts = rng.normal(size=(500, 2)) * [100.0, 30.0]
    ring = convex_hull(pts)
    np.testing.assert_array_equal(ring[0], ring[-1])
    assert signed_area(ring) > 0.0
    poly = Polygon(ring).buffer(1e-6)
    assert shapely.contains_xy(poly, pts[:, 0], pts[:, 1]).all()


def test_concave_hull_follows_a_banana_cloud() -> None:
    rng = np.random.default_rng(5)
    theta = rng.uniform(0.0, np.pi, 3000)
    radius = 1000.0 + rng.normal(0.0, 40.0, 3000)
    pts = np.column_stack([radius * np.cos(theta), radius * np.sin(theta)])
    convex, concave = convex_hull(pts), concave_hull(pts)
    assert signed_area(concave) > 0.0
    np.testing.assert_array_equal(concave[0], concave[-1])
    # The half ring's convex hull includes the empty half disc; the concave hull must not.
    assert ring_area_m2(concave) < 0.5 * ring_area_m2(convex)
    # It still encloses the cloud, and it leaves out the empty centre of the arc.
    assert shapely.contains_xy(Polygon(concave).buffer(1e-6), pts[:, 0], pts[:, 1]).all()
    assert not Polygon(concave).contains(shapely.Point(0.0, 300.0))


def test_degenerate_clouds_give_empty_hulls_not_errors() -> None:
    line = np.column_stack([np.arange(10.0), 2.0 * np.arange(10.0)])
    assert convex_hull(line).shape == (0, 2)
    assert concave_hull(line[:2]).shape == (0, 2)
    one = cloud_stats(np.array([[1.0, 2.0]]))
    assert one.n_points == 1 and one.ellipses == ()
    empty = cloud_stats(np.empty((0, 2)))
    assert empty.n_points == 0 and math.isnan(empty.cep_m)


def test_cloud_stats_ignores_nan_rows_and_reports_everything() -> None:
    rng = np.random.default_rng(6)
    pts = rng.multivariate_normal(MEAN_M, COV_M2, size=4000)
    with_nan = np.vstack([pts, [[np.nan, np.nan], [np.nan, 1.0]]])
    s = cloud_stats(with_nan, nominal_m=np.array([0.0, 0.0]))
    assert s.n_points == 4000
    np.testing.assert_allclose(s.mean_m, MEAN_M, atol=3 * 400.0 / math.sqrt(4000) * 1.5)
    np.testing.assert_allclose(s.cov_m2, COV_M2, rtol=0.1, atol=0.1 * 400.0 * 150.0)
    assert [e.probability for e in s.ellipses] == list(ELLIPSE_PROBABILITIES)
    areas = [ring_area_m2(e.ring_m) for e in s.ellipses]
    assert areas == sorted(areas)
    assert s.cep_nominal_m > s.cep_m  # the nominal (origin) is 3.6 km off the mean
    doc = s.to_json()
    assert doc["n_points"] == 4000 and doc["convex_hull_area_m2"] > doc["concave_hull_area_m2"] > 0.0


def test_concave_hull_stays_close_to_convex_on_a_gaussian_cloud() -> None:
    pts = np.random.default_rng(0).normal(size=(2000, 2)) * [300.0, 100.0]
    assert ring_area_m2(concave_hull(pts)) > 0.8 * ring_area_m2(convex_hull(pts))
