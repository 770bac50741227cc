"""Statistics of a horizontal point cloud: hulls, Gaussian probability ellipses, CEP.

All coordinates are local east/north in metres (the case's ENU frame). Rings are returned as closed
(M, 2) arrays, counter-clockwise seen from above (east to the right, north up), which stays
counter-clockwise after the monotone east->longitude, north->latitude map of RFC 7946.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import MultiPoint, Polygon
from shapely.geometry.polygon import orient

#: Probabilities of the reported ellipses: 50 %, 95 % and the "3 sigma" 99.73 %.
ELLIPSE_PROBABILITIES = (0.5, 0.95, 0.9973)

#: shapely.concave_hull ratio (0 = tightest, 1 = convex hull). 0.3 follows a curved (banana-shaped)
#: cloud, yet on a 2,000-point Gaussian cloud it keeps about 85-92 % of the convex hull's area
#: (smaller ratios carve deep notches between the sparse outer points).
CONCAVE_RATIO = 0.3

__all__ = [
    "CONCAVE_RATIO",
    "ELLIPSE_PROBABILITIES",
    "CloudStats",
    "Ellipse",
    "cep_m",
    "chi2_2_quantile",
    "cloud_stats",
    "concave_hull",
    "convex_hull",
    "ellipse_from_cov",
    "inside_ellipse",
    "json_safe",
    "ring_area_m2",
    "ring_to_polygon",
]


def json_safe(value: Any) -> Any:
    """Copy of a JSON-like tree with NaN/inf floats replaced by None (strict JSON has no NaN)."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def chi2_2_quantile(probability: float) -> float:
    """Quantile of the chi-square law with 2 degrees of freedom: z'z = chi2_2(p) = -2 ln(1 - p).

    The closed form avoids scipy and is exact: the chi-square with 2 dof is an exponential law.
    """
    if not 0.0 < probability < 1.0:
        raise ValueError(f"probability must be in (0, 1), got {probability}")
    return -2.0 * math.log1p(-probability)


def _as_points(points_m: NDArray[np.float64]) -> NDArray[np.float64]:
    pts = np.asarray(points_m, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points must have shape (n, 2), got {pts.shape}")
    return pts[np.all(np.isfinite(pts), axis=1)]


def _ring(poly: Polygon) -> NDArray[np.float64]:
    ccw = orient(poly, sign=1.0)
    return np.asarray(ccw.exterior.coords, dtype=np.float64)


def ring_to_polygon(ring_m: NDArray[np.float64]) -> Polygon:
    """Shapely polygon of a closed (M, 2) ring (empty polygon for an empty ring)."""
    ring = np.asarray(ring_m, dtype=np.float64)
    return Polygon(ring) if len(ring) >= 4 else Polygon()


def ring_area_m2(ring_m: NDArray[np.float64]) -> float:
    """Area enclosed by a ring in square metres (0 for a degenerate ring)."""
    return float(ring_to_polygon(ring_m).area)


def convex_hull(points_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """Convex hull of a cloud as a closed counter-clockwise (M, 2) ring in metres.

    Returns an empty (0, 2) array when the hull has no area (fewer than three distinct points, or
    all on a line), so callers never mistake a segment for a region.
    """
    pts = _as_points(points_m)
    if len(pts) < 3:
        return np.empty((0, 2))
    hull = MultiPoint(pts).convex_hull
    if not isinstance(hull, Polygon) or hull.area <= 0.0:
        return np.empty((0, 2))
    return _ring(hull)


def concave_hull(points_m: NDArray[np.float64], ratio: float = CONCAVE_RATIO) -> NDArray[np.float64]:
    """Concave hull (shapely.concave_hull, no holes) of a cloud as a closed CCW ring in metres.

    Parameters
    ----------
    points_m : (n, 2) array
        East/north points in metres; rows with NaN are ignored.
    ratio : float
        0 gives the tightest hull, 1 the convex hull.
    """
    pts = _as_points(points_m)
    if len(pts) < 3:
        return np.empty((0, 2))
    hull = shapely.concave_hull(MultiPoint(pts), ratio=ratio, allow_holes=False)
    if not isinstance(hull, Polygon) or hull.area <= 0.0:
        return np.empty((0, 2))
    return _ring(hull)


@dataclass(frozen=True)
class Ellipse:
    """Gaussian probability ellipse {x : (x - mean)' cov^-1 (x - mean) <= chi2_2(p)}.

    Attributes
    ----------
    probability : float
        Probability mass inside, under the fitted bivariate Gaussian.
    semi_major_m, semi_minor_m : float
        Semi-axes in metres.
    azimuth_deg : float
        Direction of the major axis, clockwise from north, in [0, 180).
    ring_m : (M, 2) array
        Closed CCW polygon approximating the ellipse (vertices on it), in metres.
    """

    probability: float
    semi_major_m: float
    semi_minor_m: float
    azimuth_deg: float
    ring_m: NDArray[np.float64]

    def to_json(self) -> dict[str, float]:
        """Scalars of the ellipse (the ring goes to GeoJSON)."""
        return {
            "probability": self.probability,
            "semi_major_m": self.semi_major_m,
            "semi_minor_m": self.semi_minor_m,
            "azimuth_deg": self.azimuth_deg,
            "area_m2": math.pi * self.semi_major_m * self.semi_minor_m,
        }


def ellipse_from_cov(
    mean_m: NDArray[np.float64], cov_m2: NDArray[np.float64], probability: float, n_vertices: int = 256
) -> Ellipse:
    """Probability ellipse of a bivariate Gaussian with the given mean (m) and covariance (m^2)."""
    mean = np.asarray(mean_m, dtype=np.float64).reshape(2)
    cov = np.asarray(cov_m2, dtype=np.float64).reshape(2, 2)
    radius = math.sqrt(chi2_2_quantile(probability))
    eigval, eigvec = np.linalg.eigh(0.5 * (cov + cov.T))
    eigval = np.clip(eigval, 0.0, None)
    if np.linalg.det(eigvec) < 0.0:
        # A right-handed axis pair makes the parametrised ring run counter-clockwise.
        eigvec[:, 0] = -eigvec[:, 0]
    major = eigvec[:, 1]
    t = np.linspace(0.0, 2.0 * np.pi, n_vertices + 1)
    circle = np.column_stack([np.cos(t), np.sin(t)]) * radius
    ring = mean + (circle * np.sqrt(eigval)) @ eigvec.T
    ring[-1] = ring[0]
    azimuth = math.degrees(math.atan2(major[0], major[1])) % 180.0
    semi = radius * np.sqrt(np.sort(eigval))
    if semi[0] > 0.0:
        ring = _ring(Polygon(ring))
    return Ellipse(
        probability=probability,
        semi_major_m=float(semi[1]),
        semi_minor_m=float(semi[0]),
        azimuth_deg=azimuth,
        ring_m=ring,
    )


def inside_ellipse(
    points_m: NDArray[np.float64],
    mean_m: NDArray[np.float64],
    cov_m2: NDArray[np.float64],
    probability: float,
) -> NDArray[np.bool_]:
    """Whether each point lies in the exact ellipse z'z <= chi2_2(p) (Mahalanobis test)."""
    pts = np.asarray(points_m, dtype=np.float64)
    d = pts - np.asarray(mean_m, dtype=np.float64).reshape(1, 2)
    sol = np.linalg.solve(np.asarray(cov_m2, dtype=np.float64), d.T).T
    return np.asarray(np.einsum("ij,ij->i", d, sol) <= chi2_2_quantile(probability))


def cep_m(points_m: NDArray[np.float64], center_m: NDArray[np.float64] | None = None) -> float:
    """Circular error probable: radius in metres of the circle about ``center_m`` holding half the points.

    Empirical (the median radial distance), so it needs no Gaussian assumption. The centre defaults
    to the cloud's mean.
    """
    pts = _as_points(points_m)
    if len(pts) == 0:
        return math.nan
    center = pts.mean(axis=0) if center_m is None else np.asarray(center_m, dtype=np.float64).reshape(2)
    return float(np.median(np.hypot(*(pts - center).T)))


@dataclass(frozen=True)
class CloudStats:
    """Summary of one altitude's cloud of east/north points (metres).

    Attributes
    ----------
    n_points : int
        Finite points used.
    mean_m : (2,) array
        Mean east/north.
    cov_m2 : (2, 2) array
        Sample covariance (ddof = 1).
    cep_m : float
        Radius about the mean holding 50 % of the points.
    cep_nominal_m : float
        Radius about the nominal point holding 50 % of the points (nan without a nominal).
    convex_hull_m, concave_hull_m : (M, 2) arrays
        Closed CCW rings; empty (0, 2) if the cloud spans no area.
    ellipses : tuple of Ellipse
        One per probability in :data:`ELLIPSE_PROBABILITIES`.
    """

    n_points: int
    mean_m: NDArray[np.float64]
    cov_m2: NDArray[np.float64]
    cep_m: float
    cep_nominal_m: float
    convex_hull_m: NDArray[np.float64]
    concave_hull_m: NDArray[np.float64]
    ellipses: tuple[Ellipse, ...]

    def to_json(self) -> dict[str, object]:
        """JSON-able scalars (rings go to GeoJSON)."""
        return {
            "n_points": self.n_points,
            "mean_east_m": float(self.mean_m[0]),
            "mean_north_m": float(self.mean_m[1]),
            "cov_m2": self.cov_m2.tolist(),
            "std_east_m": math.sqrt(max(self.cov_m2[0, 0], 0.0)),
            "std_north_m": math.sqrt(max(self.cov_m2[1, 1], 0.0)),
            "cep_m": self.cep_m,
            "cep_nominal_m": self.cep_nominal_m,
            "convex_hull_area_m2": ring_area_m2(self.convex_hull_m),
            "concave_hull_area_m2": ring_area_m2(self.concave_hull_m),
            "ellipses": [e.to_json() for e in self.ellipses],
        }


def cloud_stats(
    points_m: NDArray[np.float64],
    nominal_m: NDArray[np.float64] | None = None,
    probabilities: Sequence[float] = ELLIPSE_PROBABILITIES,
    concave_ratio: float = CONCAVE_RATIO,
) -> CloudStats:
    """Statistics of a cloud of east/north points in metres; rows with NaN are ignored."""
    pts = _as_points(points_m)
    n = len(pts)
    if n < 2:
        nan2 = np.full(2, np.nan)
        return CloudStats(
            n_points=n,
            mean_m=pts.mean(axis=0) if n else nan2,
            cov_m2=np.full((2, 2), np.nan),
            cep_m=cep_m(pts),
            cep_nominal_m=math.nan if nominal_m is None or n == 0 else cep_m(pts, nominal_m),
            convex_hull_m=np.empty((0, 2)),
            concave_hull_m=np.empty((0, 2)),
            ellipses=(),
        )
    mean = pts.mean(axis=0)
    cov = np.cov(pts, rowvar=False, ddof=1)
    return CloudStats(
        n_points=n,
        mean_m=mean,
        cov_m2=cov,
        cep_m=cep_m(pts, mean),
        cep_nominal_m=math.nan if nominal_m is None else cep_m(pts, nominal_m),
        convex_hull_m=convex_hull(pts),
        concave_hull_m=concave_hull(pts, concave_ratio),
        ellipses=tuple(ellipse_from_cov(mean, cov, p) for p in probabilities),
    )
