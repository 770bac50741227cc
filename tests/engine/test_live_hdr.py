"""Highest-density regions of a cloud: the Gaussian's is the chi-square ellipse, a bimodal cloud's has
two parts, and each region holds its probability on a fresh sample of the same law."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from app.engine.footprint import chi2_2_quantile
from app.engine.live.hdr import HDR_LEVELS, MIN_SAMPLES, highest_density_regions

# A tilted, elongated Gaussian of a few hundred metres, far from the origin (as a drifted cloud is).
MEAN = np.array([12_000.0, -4_000.0])
ANGLE = math.radians(30.0)
ROT = np.array([[math.cos(ANGLE), -math.sin(ANGLE)], [math.sin(ANGLE), math.cos(ANGLE)]])
COV = ROT @ np.diag([400.0**2, 120.0**2]) @ ROT.T


def gaussian(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).multivariate_normal(MEAN, COV, size=n)


def bimodal(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    side = rng.integers(0, 2, size=n)
    centres = np.array([[-1500.0, 0.0], [1500.0, 300.0]])
    return centres[side] + rng.normal(0.0, 250.0, size=(n, 2))


def coverage(geom: object, pts: np.ndarray) -> float:
    return float(np.mean(shapely.contains_xy(geom, pts[:, 0], pts[:, 1])))


@pytest.fixture(scope="module")
def gaussian_regions():  # type: ignore[no-untyped-def]
    return highest_density_regions(*gaussian(4000, 1).T, altitude_m=3000.0)


def test_the_gaussian_hdr_is_the_chi_square_ellipse(gaussian_regions) -> None:  # type: ignore[no-untyped-def]
    assert [r.level for r in gaussian_regions] == list(HDR_LEVELS)
    inv = np.linalg.inv(COV)
    for r in gaussian_regions:
        assert r.geometry_m.geom_type == "Polygon" and r.geometry_m.is_valid
        radius2 = chi2_2_quantile(r.level)
        exact_area = math.pi * radius2 * math.sqrt(np.linalg.det(COV))
        tol = 0.08 if r.level < 0.99 else 0.2
        assert r.area_m2 == pytest.approx(exact_area, rel=tol), r.level
        # Every boundary vertex lies near the ellipse d^2 = chi2_2(level) (Mahalanobis radius).
        xy = np.asarray(r.geometry_m.exterior.coords) - MEAN
        d = np.sqrt(np.einsum("ij,jk,ik->i", xy, inv, xy))
        assert np.median(np.abs(d / math.sqrt(radius2) - 1.0)) < (0.05 if r.level < 0.99 else 0.12)
        assert r.altitude_m == 3000.0 and r.n_samples == 4000


def test_the_gaussian_hdr_holds_its_probability_on_a_fresh_sample(gaussian_regions) -> None:  # type: ignore[no-untyped-def]
    fresh = gaussian(40_000, 99)
    for r in gaussian_regions:
        # The binomial error of a 4000-point level plus the fresh sample's: 0.5 +- 0.025, 0.95 +- 0.012.
        tol = {0.5: 0.025, 0.95: 0.012, 0.997: 0.003}[r.level]
        assert coverage(r.geometry_m, fresh) == pytest.approx(r.level, abs=tol), r.level
    assert all(r.reliable for r in gaussian_regions)


def test_a_bimodal_cloud_gets_two_regions_not_one_blob() -> None:
    regions = highest_density_regions(*bimodal(4000, 2).T)
    fresh = bimodal(40_000, 98)
    for r in regions[:2]:  # 50 % and 95 %: two lobes 3 km apart, 250 m wide each
        assert r.n_parts == 2, r.level
        assert not shapely.contains_xy(r.geometry_m, 0.0, 150.0)  # the empty middle is not likely
        assert coverage(r.geometry_m, fresh) == pytest.approx(r.level, abs=0.025 if r.level == 0.5 else 0.012)
    # A single Gaussian ellipse at 95 % of the same cloud would cover the empty middle and be far larger.
    pts = bimodal(4000, 2)
    cov = np.cov(pts.T)
    ellipse_area = math.pi * chi2_2_quantile(0.95) * math.sqrt(np.linalg.det(cov))
    assert regions[1].area_m2 < 0.5 * ellipse_area


def test_a_region_with_a_hole_keeps_it() -> None:
    # A ring-shaped cloud (a fold that is not star-shaped): the 95 % region is an annulus (at 50 %
    # the level cuts through the noise of a flat crest and the annulus may break into arcs).
    rng = np.random.default_rng(3)
    theta = rng.uniform(0, 2 * math.pi, 4000)
    radius = rng.normal(1000.0, 60.0, 4000)
    pts = np.column_stack([radius * np.cos(theta), radius * np.sin(theta)])
    region = highest_density_regions(*pts.T, levels=(0.95,))[0]
    assert region.geometry_m.geom_type == "Polygon"
    assert len(region.geometry_m.interiors) == 1
    assert not shapely.contains_xy(region.geometry_m, 0.0, 0.0)
    # RFC 7946 winding after shapely's orient: exterior counter-clockwise, hole clockwise.
    assert region.geometry_m.exterior.is_ccw and not region.geometry_m.interiors[0].is_ccw


def test_too_few_or_degenerate_clouds_give_no_region() -> None:
    pts = gaussian(MIN_SAMPLES - 1, 4)
    assert highest_density_regions(*pts.T) == ()
    line = np.column_stack([np.linspace(0, 100, 500), np.zeros(500)])
    assert highest_density_regions(*line.T) == ()
    with_nan = gaussian(200, 5)
    with_nan[:150] = np.nan  # failed runs: dropped, and 50 points are too few to trust 99.7 %
    regions = highest_density_regions(*with_nan.T)
    assert regions and all(r.n_samples == 50 for r in regions)
    assert not regions[-1].reliable


def test_a_large_sobol_cloud_is_thinned_to_a_sample_of_the_same_law() -> None:
    # Every second point of a (scrambled) Sobol' sequence has the same first binary digit in one
    # of its coordinates (scipy's: the second): a stride of 2 would keep half of that parameter's
    # range. The kept subset must cover the unit square as the whole sample does.
    from app.engine.live.hdr import _fit_points
    from app.engine.sampling import unit_samples

    pts = unit_samples(40_000, 2, seed=3, design="sobol")
    # The trap a stride falls into:
    assert any(np.all(pts[::2, j] < 0.5) or np.all(pts[::2, j] >= 0.5) for j in range(2))
    kept = _fit_points(pts, 20_000)
    assert len(kept) == 20_000 and len(np.unique(kept, axis=0)) == 20_000
    for j in range(2):
        assert abs(float(np.mean(kept[:, j] < 0.5)) - 0.5) < 0.02
    assert np.array_equal(kept, _fit_points(pts, 20_000))  # fixed: the same cloud, the same regions
