"""Hazard zones against the tube and the Monte Carlo landings.

For each named zone (a polygon: a village, a road's corridor, a lake):

* ``reachable``: the ground ring (the boundary of every landing point the uncertainty box allows)
  intersects the zone;
* ``altitudes_m``: the ring altitudes whose ring intersects the zone, and ``altitude_ranges_m``, the
  altitude intervals over which the tube (interpolated between its rings every ``PASS_STEP_M``)
  passes over it;
* ``probability``: the share of Monte Carlo landings inside the zone, with its exact 95 %
  Clopper-Pearson interval (Clopper & Pearson 1934: the binomial tails inverted through the beta
  quantiles, so its coverage is at least 95 % for every true p, also at the p ~ 1e-4 of a zone at the
  cloud's edge, where Wilson's lower bound at k = 1 already lies above p) and the sample count (runs
  that landed; failed runs are not samples);
* ``closest_m``: when not reachable, the distance from the ground ring to the zone, metres.

Everything in local east/north metres; zones given in WGS84 are brought to the frame by
:func:`zone_polygons_m`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
LonLat = Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray]]

#: Confidence level of the zones' probability interval.
CONFIDENCE = 0.95
#: Altitude step at which the interpolated tube is tested against each zone, m.
PASS_STEP_M = 50.0

__all__ = [
    "CONFIDENCE",
    "PASS_STEP_M",
    "ZoneReport",
    "clopper_pearson_interval",
    "lonlat_to_local",
    "zone_polygons_m",
    "zone_reports",
]


def clopper_pearson_interval(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Exact (Clopper-Pearson) two-sided interval of a binomial proportion k / n.

    The lower bound is the p at which P(X >= k) = (1 - confidence) / 2, the upper the p at which
    P(X <= k) = (1 - confidence) / 2, read off the beta quantiles: lower = Beta(k, n - k + 1) at
    alpha / 2, upper = Beta(k + 1, n - k) at 1 - alpha / 2. At k = 0 the lower bound is 0, at k = n the
    upper is 1 (exactly). Its coverage is at least ``confidence`` for every true p (conservative,
    most so near 0 and 1). (nan, nan) for n = 0.

    Raises
    ------
    ValueError
        k outside 0..n, or confidence not in (0, 1).
    """
    if n <= 0:
        return (math.nan, math.nan)
    if not 0 <= k <= n:
        raise ValueError(f"k = {k} is not within 0..n = {n}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence = {confidence} is not within (0, 1)")
    from scipy.stats import beta

    tail = 0.5 * (1.0 - confidence)
    lo = 0.0 if k == 0 else float(beta.ppf(tail, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1.0 - tail, k + 1, n - k))
    return (lo, hi)


@dataclass(frozen=True)
class ZoneReport:
    """What the tube and the Monte Carlo cloud say about one zone (see the module docstring)."""

    name: str
    reachable: bool | None
    altitudes_m: tuple[float, ...]
    altitude_ranges_m: tuple[tuple[float, float], ...]
    probability: float | None
    probability_ci: tuple[float, float] | None
    n_samples: int
    n_inside: int
    closest_m: float | None

    def properties(self) -> dict[str, Any]:
        """GeoJSON properties of the zone (without ``kind``)."""
        return {
            "name": self.name,
            "reachable": self.reachable,
            "altitudes_m": list(self.altitudes_m),
            "altitude_ranges_m": [list(r) for r in self.altitude_ranges_m],
            "probability": self.probability,
            "probability_ci": None if self.probability_ci is None else list(self.probability_ci),
            "probability_method": "Monte Carlo landings inside the zone; exact 95 % Clopper-Pearson interval",
            "n_samples": self.n_samples,
            "n_inside": self.n_inside,
            "closest_m": None if self.closest_m is None else round(self.closest_m, 1),
        }


def lonlat_to_local(to_lonlat: LonLat) -> Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray]]:
    """The inverse of a model's ``enu_to_lonlat``, which is affine (a local equirectangular map):
    read off at the origin and 1 km east and north, then inverted exactly."""
    lon, lat = (
        np.asarray(v, dtype=np.float64) for v in to_lonlat(np.array([0.0, 1000.0, 0.0]), np.array([0.0, 0.0, 1000.0]))
    )
    a = np.array([[lon[1] - lon[0], lon[2] - lon[0]], [lat[1] - lat[0], lat[2] - lat[0]]]) / 1000.0
    inv = np.linalg.inv(a)

    def local(lon_deg: FloatArray, lat_deg: FloatArray) -> tuple[FloatArray, FloatArray]:
        d = np.vstack([np.asarray(lon_deg, dtype=np.float64) - lon[0], np.asarray(lat_deg, dtype=np.float64) - lat[0]])
        en = inv @ d
        return en[0], en[1]

    return local


def zone_polygons_m(rings_lonlat: Sequence[Sequence[Sequence[Sequence[float]]]], to_lonlat: LonLat) -> list[Any]:
    """Shapely polygons in local metres from GeoJSON Polygon coordinates ([exterior, *holes] of [lon, lat])."""
    from shapely.geometry import Polygon

    local = lonlat_to_local(to_lonlat)
    out = []
    for rings in rings_lonlat:
        parts = []
        for ring in rings:
            xy = np.asarray([p[:2] for p in ring], dtype=np.float64)
            e, n = local(xy[:, 0], xy[:, 1])
            parts.append(np.column_stack([e, n]))
        out.append(Polygon(parts[0], parts[1:]))
    return out


def _ranges(altitudes_m: FloatArray, hit: NDArray[np.bool_]) -> tuple[tuple[float, float], ...]:
    """Altitude intervals [low, high] of consecutive hits (altitudes increasing)."""
    out: list[tuple[float, float]] = []
    start: float | None = None
    for i, h in enumerate(altitudes_m):
        if hit[i] and start is None:
            start = float(h)
        if start is not None and (not hit[i] or i == len(altitudes_m) - 1):
            end = float(h) if hit[i] else float(altitudes_m[i - 1])
            out.append((start, end))
            start = None
    return tuple(out)


def zone_reports(
    names: Sequence[str],
    zones_m: Sequence[Any],
    ring_altitudes_m: Sequence[float],
    ring_polygons_m: Sequence[Any],
    ground_altitude_m: float,
    landing_east_m: FloatArray | None,
    landing_north_m: FloatArray | None,
    pass_altitudes_m: Sequence[float] = (),
    pass_polygons_m: Sequence[Any] = (),
) -> list[ZoneReport]:
    """One report per zone.

    Parameters
    ----------
    names, zones_m : the zones' names and shapely polygons in local metres.
    ring_altitudes_m, ring_polygons_m : the tube's rings (any order) as polygons in metres.
    ground_altitude_m : float
        The ring at this altitude is the ground ring; without one, ``reachable`` and ``closest_m``
        are None (the tube was not asked for the ground).
    landing_east_m, landing_north_m : arrays or None
        Monte Carlo landing points (non-finite entries dropped); None for no Monte Carlo check.
    pass_altitudes_m, pass_polygons_m : the tube interpolated at finer altitudes (increasing),
        for ``altitude_ranges_m``; empty to skip.
    """
    import shapely

    zones = np.asarray(list(zones_m), dtype=object)
    alts = [float(h) for h in ring_altitudes_m]
    rings = np.asarray(list(ring_polygons_m), dtype=object)
    ground = next((rings[i] for i, h in enumerate(alts) if abs(h - ground_altitude_m) <= 0.5), None)
    over = shapely.intersects(rings[:, None], zones[None, :]) if len(rings) and len(zones) else None
    passes = None
    pass_alts = np.asarray(pass_altitudes_m, dtype=np.float64)
    if len(pass_polygons_m) and len(zones):
        passes = shapely.intersects(np.asarray(list(pass_polygons_m), dtype=object)[:, None], zones[None, :])
    e = n = None
    if landing_east_m is not None and landing_north_m is not None:
        le = np.asarray(landing_east_m, dtype=np.float64)
        ln = np.asarray(landing_north_m, dtype=np.float64)
        ok = np.isfinite(le) & np.isfinite(ln)
        e, n = le[ok], ln[ok]
    reports = []
    for j, (name, zone) in enumerate(zip(names, zones, strict=True)):
        hit_alts = tuple(sorted((alts[i] for i in range(len(alts)) if over is not None and over[i, j]), reverse=True))
        reachable: bool | None = None
        closest: float | None = None
        if ground is not None:
            reachable = bool(ground.intersects(zone))
            closest = None if reachable else float(ground.distance(zone))
        ranges = _ranges(pass_alts, passes[:, j]) if passes is not None else ()
        if e is not None and n is not None:
            k = int(np.count_nonzero(shapely.contains_xy(zone, e, n)))
            total = int(e.size)
            prob: float | None = k / total if total else None
            ci = clopper_pearson_interval(k, total) if total else None
        else:
            k, total, prob, ci = 0, 0, None, None
        reports.append(
            ZoneReport(
                name=str(name),
                reachable=reachable,
                altitudes_m=hit_alts,
                altitude_ranges_m=ranges,
                probability=prob,
                probability_ci=ci,
                n_samples=total,
                n_inside=k,
                closest_m=closest,
            )
        )
    return reports
