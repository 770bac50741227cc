"""Highest-density regions (HDR) of a Monte Carlo cloud at one altitude.

The 100 alpha % HDR of a density f is the smallest region holding probability alpha: {x : f(x) >= c}
with c chosen so that P(f(X) >= c) = alpha (Hyndman 1996, "Computing and graphing highest density
regions", The American Statistician 50(2)). It follows the cloud's shape (a banana, two lobes, a
hole), where an ellipse assumes one Gaussian blob.

Estimate, step by step (docs/live.md):

1. f is a Gaussian kernel density estimate of the cloud (full covariance, Scott's bandwidth
   factor n^(-1/6), as scipy's ``gaussian_kde``): an elongated cloud gets an elongated kernel. It
   is evaluated on a regular grid in local metres by linear binning and an FFT convolution
   (:func:`_binned_kde`), and at the samples by reading the grid back.
2. c is the (1 - alpha) sample quantile of the density at the samples themselves (Hyndman's
   estimator: P(f(X) >= c) = alpha is read off the cloud, so the kernel's blurring of f does not
   bias the region's probability). The density at a sample leaves that sample out: its own kernel
   would add K(0) / n, more than f itself near the 99.7 % boundary of a 2,000-point cloud.
3. The region {f >= c} is traced on the grid (contourpy's filled contours, outer rings with their
   holes) and returned as a shapely Polygon or MultiPolygon in metres; pieces holding fewer than
   ``MIN_PART_SAMPLES`` samples (a kernel bump around a lone outlier) are dropped.

Samples needed: the (1 - alpha) quantile rests on the (1 - alpha) n samples beyond it; with fewer
than 10 of them (n < 10 / (1 - alpha): 20 for 50 %, 200 for 95 %, about 3,300 for 99.7 %) the level
is noise and the region is flagged ``reliable = False``. Clouds above ``MAX_KDE_SAMPLES`` are
thinned to a fixed random subset of that many samples (a random subset of a sample, pseudo-random
or Sobol', is a sample of the same law; evenly spaced rows of a Sobol' sample would not be).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Probability levels of the reported regions: 50 %, 95 % and the "3 sigma" 99.7 %.
HDR_LEVELS: tuple[float, ...] = (0.5, 0.95, 0.997)
#: Fewer crossings than this give no region: a KDE of a handful of points is its own kernels.
MIN_SAMPLES = 30
#: Samples the KDE is fitted to at most (evenly spaced rows of a larger cloud): 20,000 keeps 60
#: samples beyond the 99.7 % level; the binned KDE costs little more per sample.
MAX_KDE_SAMPLES = 20_000
#: Seed of the subset a larger cloud is thinned to (fixed: the same cloud gives the same regions).
THINNING_SEED = 0x4844
#: Grid nodes per axis: a Gaussian cloud's kernel is about 7 grid steps wide at 2,000 samples.
GRID_POINTS = 256
#: A piece of a region holding fewer samples than this is dropped: a bump of the KDE around one or
#: two outliers in the tail, not a place the capsule is likely to be (it holds < 0.1 % of them).
MIN_PART_SAMPLES = 5
#: The grid reaches this many kernel standard deviations beyond the outermost sample, so every
#: contour above the lowest level closes inside it.
GRID_MARGIN_SD = 4.0
#: Samples beyond a level below which the level is flagged unreliable.
MIN_TAIL_SAMPLES = 10

__all__ = ["HDR_LEVELS", "MAX_KDE_SAMPLES", "MIN_SAMPLES", "ProbabilityRegion", "highest_density_regions"]


@dataclass(frozen=True)
class ProbabilityRegion:
    """The ``level`` highest-density region of the cloud at one altitude.

    Attributes
    ----------
    altitude_m : float
        Altitude of the cloud, m above sea level.
    level : float
        Probability the region holds (0.5, 0.95, 0.997).
    geometry_m : shapely Polygon or MultiPolygon
        The region in local east/north metres; exteriors counter-clockwise, holes clockwise.
    density_level_per_m2 : float
        The density c bounding the region, 1/m^2.
    n_samples : int
        Crossings in the cloud.
    n_fit : int
        Crossings the KDE was fitted to (all, or ``MAX_KDE_SAMPLES`` of them).
    bandwidth_m : tuple of float
        Kernel standard deviations east and north, m.
    reliable : bool
        At least ``MIN_TAIL_SAMPLES`` fitted samples lie beyond the level.
    """

    altitude_m: float
    level: float
    geometry_m: Any
    density_level_per_m2: float
    n_samples: int
    n_fit: int
    bandwidth_m: tuple[float, float]
    reliable: bool

    @property
    def area_m2(self) -> float:
        """Area of the region, m^2."""
        return float(self.geometry_m.area)

    @property
    def n_parts(self) -> int:
        """Separate pieces of the region (1 for a Polygon)."""
        return len(getattr(self.geometry_m, "geoms", [self.geometry_m]))

    def properties(self) -> dict[str, Any]:
        """GeoJSON properties of the region (without ``kind``)."""
        return {
            "level": self.level,
            "altitude_m": self.altitude_m,
            "area_m2": round(self.area_m2, 1),
            "n_parts": self.n_parts,
            "n_samples": self.n_samples,
            "n_fit": self.n_fit,
            "bandwidth_m": [round(b, 2) for b in self.bandwidth_m],
            "density_level_per_m2": self.density_level_per_m2,
            "reliable": self.reliable,
            "method": "highest-density region of a Gaussian KDE (Scott); level = sample quantile of the "
            "leave-one-out density at the crossings (Hyndman 1996)",
        }


def _fit_points(points_m: FloatArray, max_samples: int) -> FloatArray:
    n = len(points_m)
    if n <= max_samples:
        return points_m
    # A fixed random subset, not evenly spaced rows: every second point of a Sobol' sample (a faces
    # tube's) shares the first binary digit of one coordinate, so a stride would keep half the
    # box's range of that parameter. A random subset of any sample is a sample of the same law.
    keep = np.random.default_rng(THINNING_SEED).choice(n, size=max_samples, replace=False)
    return points_m[np.sort(keep)]


def _binned_kde(fit: FloatArray, kcov: FloatArray, gx: FloatArray, gy: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Gaussian KDE (kernel covariance ``kcov``) on the grid, and at the samples, by linear binning.

    Each sample's unit mass is split over the four nodes around it (bilinear weights), the node
    masses are convolved with the kernel sampled on the grid's offsets (FFT), and the density at a
    sample is read back bilinearly. With the kernel several grid steps wide the binning error is
    of order (step / bandwidth)^2 / 12, under 1 %. The sample's own contribution, spread and read
    back the same way, is returned separately (leave-one-out: Hyndman's level must not count it).

    Returns (Z (ny, nx) density on the grid in 1/m^2, leave-one-out density at each sample).
    """
    from scipy.signal import fftconvolve

    m = len(fit)
    dx, dy = gx[1] - gx[0], gy[1] - gy[0]
    fx = (fit[:, 0] - gx[0]) / dx
    fy = (fit[:, 1] - gy[0]) / dy
    ix = np.clip(np.floor(fx).astype(np.int64), 0, len(gx) - 2)
    iy = np.clip(np.floor(fy).astype(np.int64), 0, len(gy) - 2)
    tx, ty = fx - ix, fy - iy
    wx = np.column_stack([1.0 - tx, tx])
    wy = np.column_stack([1.0 - ty, ty])
    counts = np.zeros((len(gy), len(gx)))
    for a in (0, 1):
        for b in (0, 1):
            np.add.at(counts, (iy + b, ix + a), wx[:, a] * wy[:, b])
    # The kernel on the grid's offsets, out to 4 standard deviations each way.
    sd = np.sqrt(np.diag(kcov))
    kx = int(np.ceil(4.0 * sd[0] / dx))
    ky = int(np.ceil(4.0 * sd[1] / dy))
    ox, oy = np.meshgrid(np.arange(-kx, kx + 1) * dx, np.arange(-ky, ky + 1) * dy)
    inv = np.linalg.inv(kcov)
    q = inv[0, 0] * ox**2 + 2.0 * inv[0, 1] * ox * oy + inv[1, 1] * oy**2
    kernel = np.exp(-0.5 * q) / (2.0 * math.pi * math.sqrt(float(np.linalg.det(kcov))))
    Z = np.maximum(fftconvolve(counts, kernel, mode="same"), 0.0) / m
    at = np.zeros(m)
    own = np.zeros(m)
    for a in (0, 1):
        for b in (0, 1):
            w = wx[:, a] * wy[:, b]
            at += w * Z[iy + b, ix + a]
            for c in (0, 1):
                for d in (0, 1):
                    # Own mass at node (c, d), read back at node (a, b): the kernel at their offset.
                    own += w * wx[:, c] * wy[:, d] * kernel[ky + b - d, kx + a - c]
    loo = (m * at - own) / (m - 1)
    return Z, np.maximum(loo, 0.0)


def _superlevel_set(x: FloatArray, y: FloatArray, z: FloatArray, level: float) -> Any:
    """{z >= level} on the grid as a valid, oriented shapely (Multi)Polygon in the grid's units."""
    import contourpy
    import shapely
    from shapely.geometry import MultiPolygon, Polygon
    from shapely.geometry.polygon import orient

    gen = contourpy.contour_generator(x, y, z, fill_type=contourpy.FillType.OuterOffset)
    top = float(np.max(z))
    polys: list[Any] = []
    if top > level:
        # OuterOffset: (points, offsets) per outer boundary, its holes after it.
        filled: Any = gen.filled(level, top + abs(top) + 1.0)
        for pts, offs in zip(filled[0], filled[1], strict=True):
            rings = [pts[offs[i] : offs[i + 1]] for i in range(len(offs) - 1)]
            rings = [r for r in rings if len(r) >= 4]
            if rings:
                polys.append(Polygon(rings[0], rings[1:]))
    if not polys:
        return Polygon()
    geom = shapely.make_valid(shapely.union_all(polys))
    parts = [g for g in getattr(geom, "geoms", [geom]) if isinstance(g, Polygon) and not g.is_empty]
    parts = [orient(p, sign=1.0) for p in parts]
    return parts[0] if len(parts) == 1 else MultiPolygon(parts)


def highest_density_regions(
    east_m: FloatArray,
    north_m: FloatArray,
    altitude_m: float = math.nan,
    levels: Sequence[float] = HDR_LEVELS,
    *,
    grid_points: int = GRID_POINTS,
    max_samples: int = MAX_KDE_SAMPLES,
) -> tuple[ProbabilityRegion, ...]:
    """The highest-density regions of a cloud of crossings (see the module docstring).

    Parameters
    ----------
    east_m, north_m : (n,) arrays
        Crossing positions in local metres; non-finite entries (failed runs) are dropped.
    altitude_m : float
        Altitude of the cloud, m (carried into the result).
    levels : sequence of float
        Probabilities in (0, 1).
    grid_points : int
        Grid nodes per axis of the density grid.
    max_samples : int
        Most samples the KDE is fitted to.

    Returns
    -------
    One region per level, in the order of ``levels``; empty when the cloud has fewer than
    ``MIN_SAMPLES`` points or no spread in some direction (a cloud on a line has no density).
    """
    import shapely
    from shapely.geometry import MultiPolygon

    e = np.asarray(east_m, dtype=np.float64).ravel()
    n_ = np.asarray(north_m, dtype=np.float64).ravel()
    ok = np.isfinite(e) & np.isfinite(n_)
    pts = np.column_stack([e[ok], n_[ok]])
    if len(pts) < MIN_SAMPLES:
        return ()
    for lv in levels:
        if not 0.0 < lv < 1.0:
            raise ValueError(f"levels must lie in (0, 1), got {lv}")
    fit = _fit_points(pts, max_samples)
    # Centre first: kilometres of offset would cost digits in the squared distances.
    centre = fit.mean(axis=0)
    fit_c = fit - centre
    m = len(fit_c)
    cov = np.cov(fit_c.T)
    if not np.all(np.isfinite(cov)) or np.linalg.det(cov) <= 1e-9 * float(np.trace(cov)) ** 2:
        return ()
    # Scott's rule, as scipy.stats.gaussian_kde: the data covariance times n^(-2/(d+4)), d = 2.
    kcov = cov * m ** (-1.0 / 3.0)
    sd = np.sqrt(np.diag(kcov))
    lo = fit_c.min(axis=0) - GRID_MARGIN_SD * sd
    hi = fit_c.max(axis=0) + GRID_MARGIN_SD * sd
    gx = np.linspace(lo[0], hi[0], grid_points)
    gy = np.linspace(lo[1], hi[1], grid_points)
    Z, loo = _binned_kde(fit_c, kcov, gx, gy)
    out = []
    for lv in levels:
        c = float(np.quantile(loo, 1.0 - lv))
        geom = _superlevel_set(gx, gy, Z, c)
        parts = [p for p in getattr(geom, "geoms", [geom]) if not p.is_empty]
        held = [int(np.count_nonzero(shapely.contains_xy(p, fit_c[:, 0], fit_c[:, 1]))) for p in parts]
        kept = [p for p, k in zip(parts, held, strict=True) if k >= MIN_PART_SAMPLES] or parts[:1]
        geom = kept[0] if len(kept) == 1 else MultiPolygon(kept)
        geom = shapely.affinity.translate(geom, xoff=float(centre[0]), yoff=float(centre[1]))
        out.append(
            ProbabilityRegion(
                altitude_m=float(altitude_m),
                level=float(lv),
                geometry_m=geom,
                density_level_per_m2=c,
                n_samples=len(pts),
                n_fit=m,
                bandwidth_m=(float(sd[0]), float(sd[1])),
                reliable=bool(np.count_nonzero(loo < c) >= MIN_TAIL_SAMPLES),
            )
        )
    return tuple(out)
