"""Monte Carlo target shooting (the baseline of paper section 5).

N parameter vectors u are drawn from the case's uncertainty (truncated Gaussian / uniform, seeded),
simulated in a few large ``simulate_batch`` calls (the engine parallelises over rows), and the
horizontal positions where each descent crosses the requested altitudes and lands are collected.
Each altitude's cloud is summarised by :func:`app.engine.footprint.cloud_stats`.

Failed simulations are excluded from every cloud and counted; a run that did not cross an altitude
(e.g. deployed below it) is excluded from that altitude only and counted there. Nothing is ever
replaced by zeros.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.engine.descent_model import DescentModel, FloatArray, Progress
from app.engine.footprint import CONCAVE_RATIO, CloudStats, cloud_stats, json_safe, ring_to_polygon
from app.engine.sampling import (
    Design,
    SamplingError,
    SeedLike,
    as_specs,
    check_count,
    sample_deviations,
    select_parameters,
)
from app.spec import DEFAULT_MONTECARLO_N, CaseError
from app.spec import resolve_altitudes as spec_altitudes

LonLat = Callable[[NDArray[np.float64], NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]]

#: Decimal places of longitude/latitude in GeoJSON: 1e-7 deg is about 1 cm.
LONLAT_DECIMALS = 7

__all__ = [
    "AltitudeCloud",
    "MonteCarloResult",
    "build_geojson",
    "resolve_altitudes",
    "run_montecarlo",
]


def resolve_altitudes(
    case: DescentModel, altitudes_m: Sequence[float] | None, parameters: Sequence[str] | None = None
) -> tuple[float, ...]:
    """Altitudes to record, highest first, ending with the ground altitude (the landing).

    Parameters
    ----------
    case : Case or any descent model
        Gives ``ground_altitude_m``, ``deployment.altitude_m`` and the uncertainty box.
    altitudes_m : sequence of float or None
        Altitudes above sea level in metres (repeats are dropped). None takes the paper's 9, 7, 5,
        3 and 1 km that every descent crosses.
    parameters : sequence of str, optional
        The parameters varied (default all): a varied deployment altitude lowers the highest usable
        altitude to the lowest deployment (the rule of ``app.spec.altitudes``).

    Raises
    ------
    SamplingError
        ``altitudes_m[i]`` outside ``ground <= h < lowest deployment``, or not a number.
    """
    varied = [p.name for p in case.uncertainty] if parameters is None else list(parameters)
    given = None if altitudes_m is None else list(dict.fromkeys(altitudes_m))
    try:
        picked = spec_altitudes(case, given, varied)
    except CaseError as exc:
        raise SamplingError(exc.field, exc.message, exc.problems) from None
    ground = float(case.ground_altitude_m)
    # The ground is the landing and always comes last, so column -1 is the landing point.
    above = sorted({h for h in picked if h > ground}, reverse=True)
    return (*above, ground)


@dataclass(frozen=True)
class AltitudeCloud:
    """The Monte Carlo cloud at one altitude, in the case's local east/north frame (metres).

    Attributes
    ----------
    altitude_m : float
        Altitude above sea level; the ground altitude is the landing.
    east_m, north_m : (M,) arrays
        Crossing positions of the runs that did cross (failed runs excluded).
    nominal_east_m, nominal_north_m : float
        Crossing position of the nominal descent (u = 0).
    n_not_crossed : int
        Successful runs that never crossed this altitude.
    stats : CloudStats
        Hulls, ellipses, mean, covariance, CEP.
    nominal_time_s : float
        Seconds after deployment at which the nominal descent crosses (NaN if unknown).
    time_earliest_s, time_latest_s : float
        First and last crossing of the cloud's runs, seconds after deployment (NaN without points).
    """

    altitude_m: float
    east_m: NDArray[np.float64]
    north_m: NDArray[np.float64]
    nominal_east_m: float
    nominal_north_m: float
    n_not_crossed: int
    stats: CloudStats
    nominal_time_s: float = math.nan
    time_earliest_s: float = math.nan
    time_latest_s: float = math.nan

    @property
    def points_m(self) -> NDArray[np.float64]:
        """(M, 2) east/north points in metres."""
        return np.column_stack([self.east_m, self.north_m])


def _lookup(clouds: Sequence[AltitudeCloud], altitude_m: float) -> AltitudeCloud:
    for c in clouds:
        if abs(c.altitude_m - float(altitude_m)) <= 0.5:
            return c
    have = ", ".join(f"{c.altitude_m:g}" for c in clouds)
    raise KeyError(f"no Monte Carlo cloud at {altitude_m:g} m (have {have})")


@dataclass(frozen=True)
class MonteCarloResult:
    """Outcome of :func:`run_montecarlo`.

    Attributes
    ----------
    parameter_names : tuple of str
        Names of the columns of ``u`` (case order).
    varied : tuple of str
        Parameters that were sampled (the others stayed nominal).
    u : (N, k) array
        Sampled deviations, in the parameters' units.
    altitudes_m : tuple of float
        Recorded altitudes, highest first, the ground (landing) last.
    east_m, north_m, time_s : (N, A) arrays
        Raw crossings from ``simulate_batch``: NaN where not crossed or failed.
    failed : (N,) bool array
        Runs whose simulation failed.
    nominal_east_m, nominal_north_m : (A,) arrays
        Nominal (u = 0) crossing positions.
    clouds : tuple of AltitudeCloud
        One per altitude, same order as ``altitudes_m``.
    seed : int or None
        Seed given (None when a Generator was passed).
    design : {"random", "sobol"}
    """

    parameter_names: tuple[str, ...]
    varied: tuple[str, ...]
    u: NDArray[np.float64]
    altitudes_m: tuple[float, ...]
    east_m: NDArray[np.float64]
    north_m: NDArray[np.float64]
    time_s: NDArray[np.float64]
    failed: NDArray[np.bool_]
    nominal_east_m: NDArray[np.float64]
    nominal_north_m: NDArray[np.float64]
    clouds: tuple[AltitudeCloud, ...]
    seed: int | None
    design: str

    @property
    def n(self) -> int:
        """Number of sampled runs."""
        return int(self.u.shape[0])

    @property
    def n_failed(self) -> int:
        """Runs whose simulation failed (excluded from every cloud)."""
        return int(np.count_nonzero(self.failed))

    @property
    def landing(self) -> AltitudeCloud:
        """The cloud at the ground altitude."""
        return self.clouds[-1]

    def cloud(self, altitude_m: float) -> AltitudeCloud:
        """The cloud at an altitude (matched within 0.5 m); KeyError if it was not recorded."""
        return _lookup(self.clouds, altitude_m)

    def points(self, altitude_m: float) -> NDArray[np.float64]:
        """(M, 2) east/north points in metres at an altitude (failed / not-crossed runs excluded)."""
        return self.cloud(altitude_m).points_m

    def convex_hull_m(self, altitude_m: float) -> NDArray[np.float64]:
        """Convex hull at an altitude: closed CCW (M, 2) ring in metres, (0, 2) if degenerate."""
        return self.cloud(altitude_m).stats.convex_hull_m

    def convex_hull_polygon(self, altitude_m: float) -> Any:
        """Convex hull at an altitude as a shapely Polygon in metres (empty if degenerate)."""
        return ring_to_polygon(self.convex_hull_m(altitude_m))

    def convex_hull_area_m2(self, altitude_m: float) -> float:
        """Area of the convex hull at an altitude, square metres."""
        return float(self.convex_hull_polygon(altitude_m).area)

    def to_json(self, include_points: bool = True) -> dict[str, Any]:
        """JSON-able summary; with ``include_points`` the per-altitude east/north lists (0.01 m)."""
        alts = []
        for c in self.clouds:
            entry: dict[str, Any] = {
                "altitude_m": c.altitude_m,
                "nominal_east_m": c.nominal_east_m,
                "nominal_north_m": c.nominal_north_m,
                "n_not_crossed": c.n_not_crossed,
                **_times(c),
                **c.stats.to_json(),
            }
            if include_points:
                entry["east_m"] = np.round(c.east_m, 2).tolist()
                entry["north_m"] = np.round(c.north_m, 2).tolist()
            alts.append(entry)
        return json_safe(
            {
                "method": "montecarlo target shooting",
                "n": self.n,
                "n_simulations": self.n + 1,
                "n_failed": self.n_failed,
                "failed_u": self.u[self.failed].tolist(),
                "seed": self.seed,
                "design": self.design,
                "parameter_names": list(self.parameter_names),
                "varied": list(self.varied),
                "altitudes_m": list(self.altitudes_m),
                "concave_ratio": CONCAVE_RATIO,
                "altitudes": alts,
            }
        )

    def to_geojson(self, case: DescentModel) -> dict[str, Any]:
        """RFC 7946 FeatureCollection in WGS84 [lon, lat]; see :func:`build_geojson`."""

        def to_lonlat(east_m: FloatArray, north_m: FloatArray) -> tuple[FloatArray, FloatArray]:
            lon, lat = case.enu_to_lonlat(east_m, north_m)
            return np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)

        from app.engine.day import with_day

        return with_day(case, build_geojson(self, to_lonlat))


def _times(c: AltitudeCloud) -> dict[str, float]:
    """The crossing times of a cloud (seconds after deployment; NaN, later null, when unknown)."""
    return {"time_earliest_s": c.time_earliest_s, "time_latest_s": c.time_latest_s}


def _coords(to_lonlat: LonLat, ring_m: NDArray[np.float64]) -> list[list[float]]:
    lon, lat = to_lonlat(ring_m[:, 0], ring_m[:, 1])
    return np.round(np.column_stack([lon, lat]), LONLAT_DECIMALS).tolist()


def _polygon(to_lonlat: LonLat, ring_m: NDArray[np.float64]) -> dict[str, Any] | None:
    if len(ring_m) < 4:
        return None
    ring = _coords(to_lonlat, ring_m)
    ring[-1] = ring[0]
    # Re-check the winding after projection and rounding: RFC 7946 wants CCW exteriors.
    xy = np.asarray(ring)
    signed = 0.5 * float(np.sum(xy[:-1, 0] * xy[1:, 1] - xy[1:, 0] * xy[:-1, 1]))
    if signed < 0.0:
        ring = ring[::-1]
    return {"type": "Polygon", "coordinates": [ring]}


def _feature(geometry: dict[str, Any], properties: dict[str, Any]) -> dict[str, Any]:
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def build_geojson(result: MonteCarloResult, to_lonlat: LonLat) -> dict[str, Any]:
    """GeoJSON FeatureCollection of a Monte Carlo result.

    Per altitude (``properties.altitude_m``), features with ``properties.kind``:
    ``montecarlo_cloud`` (MultiPoint), ``nominal`` (Point), ``mean`` (Point, with CEP and covariance),
    ``convex_hull`` and ``concave_hull`` (Polygon, ``area_m2``), ``ellipse`` (Polygon, one per
    ``probability`` 0.5 / 0.95 / 0.9973). Coordinates are [lon, lat] degrees, polygon exteriors
    closed and counter-clockwise (RFC 7946).

    Parameters
    ----------
    result : MonteCarloResult
    to_lonlat : callable
        ``(east_m, north_m) -> (lon_deg, lat_deg)`` for arrays (``app.engine.geo.enu_to_lonlat``).
    """
    features: list[dict[str, Any]] = []
    for c in result.clouds:
        base = {"altitude_m": c.altitude_m, "landing": c is result.clouds[-1]}
        s = c.stats
        pts = c.points_m
        features.append(
            _feature(
                {"type": "MultiPoint", "coordinates": _coords(to_lonlat, pts) if len(pts) else []},
                {
                    **base,
                    "kind": "montecarlo_cloud",
                    "n_points": s.n_points,
                    "n_failed": result.n_failed,
                    "n_not_crossed": c.n_not_crossed,
                    **_times(c),
                },
            )
        )
        nominal = np.array([[c.nominal_east_m, c.nominal_north_m]])
        if np.all(np.isfinite(nominal)):
            features.append(
                _feature(
                    {"type": "Point", "coordinates": _coords(to_lonlat, nominal)[0]},
                    {
                        **base,
                        "kind": "nominal",
                        "east_m": c.nominal_east_m,
                        "north_m": c.nominal_north_m,
                        "time_s": c.nominal_time_s,
                    },
                )
            )
        if s.n_points >= 2:
            stats = s.to_json()
            features.append(
                _feature(
                    {"type": "Point", "coordinates": _coords(to_lonlat, s.mean_m.reshape(1, 2))[0]},
                    {
                        **base,
                        "kind": "mean",
                        **{k: stats[k] for k in ("mean_east_m", "mean_north_m", "cov_m2", "cep_m")},
                        "cep_nominal_m": stats["cep_nominal_m"],
                    },
                )
            )
        for kind, ring, extra in (
            ("convex_hull", s.convex_hull_m, {}),
            ("concave_hull", s.concave_hull_m, {"ratio": CONCAVE_RATIO}),
        ):
            geom = _polygon(to_lonlat, ring)
            if geom is not None:
                area = float(ring_to_polygon(ring).area)
                features.append(_feature(geom, {**base, "kind": kind, "area_m2": area, **extra}))
        for e in s.ellipses:
            geom = _polygon(to_lonlat, e.ring_m)
            if geom is not None:
                features.append(_feature(geom, {**base, "kind": "ellipse", **e.to_json()}))
    return {"type": "FeatureCollection", "features": json_safe(features)}


def _chunk_size(n: int) -> int:
    # About 20 progress updates, yet rows enough per call to keep the numba threads busy.
    return max(256, math.ceil(n / 20))


def run_montecarlo(
    case: DescentModel,
    n: int = DEFAULT_MONTECARLO_N,
    altitudes_m: Sequence[float] | None = None,
    seed: SeedLike = 0,
    progress: Progress | None = None,
    *,
    design: Design = "random",
    parameters: Sequence[str] | None = None,
    budget: int | None = None,
    chunk: int | None = None,
) -> MonteCarloResult:
    """Monte Carlo target shooting of a case.

    Parameters
    ----------
    case : Case or any descent model
        Simulated through its ``simulate_batch``.
    n : int
        Number of sampled runs (default 2,000); the nominal run is added.
    altitudes_m : sequence of float, optional
        Altitudes above sea level (m) at which to record the crossing; the ground (landing) is always
        added. Default: the paper's 9/7/5/3/1 km that lie between ground and deployment.
    seed : int or numpy.random.Generator
        Same seed, identical result.
    progress : callable, optional
        ``progress(fraction, stage)`` after each batch.
    design : {"random", "sobol"}
        Pseudo-random or scrambled Sobol' points mapped to the marginals.
    parameters : sequence of str, optional
        Sample only these parameters; the others stay at u = 0.
    budget : int, optional
        Maximum sampled runs; ``n`` above it raises.
    chunk : int, optional
        Rows per ``simulate_batch`` call (default about n / 20, at least 256).

    Raises
    ------
    SamplingError
        Field ``n`` (not a positive integer or over budget), ``parameters[i]``,
        ``uncertainty[i].half_width``, ``altitudes_m[i]``, or ``case`` if the nominal run fails.
    """
    n = check_count(n, "n", minimum=1, budget=budget)
    specs = as_specs(case.uncertainty)
    cols = select_parameters(specs, parameters)
    alts = resolve_altitudes(case, altitudes_m, [specs[c].name for c in cols])
    U = sample_deviations(case.uncertainty, n, seed, design, parameters)
    # The nominal rides along as row 0 of the first batch: one call fewer, same engine path.
    U_all = np.vstack([np.zeros((1, len(specs))), U])
    step = chunk if chunk is not None else _chunk_size(n)
    E, N, T, F = [], [], [], []
    for start in range(0, len(U_all), step):
        res = case.simulate_batch(U_all[start : start + step], list(alts))
        E.append(np.asarray(res.east_m, dtype=np.float64))
        N.append(np.asarray(res.north_m, dtype=np.float64))
        T.append(np.asarray(res.time_s, dtype=np.float64))
        F.append(np.asarray(res.failed, dtype=bool))
        if progress is not None:
            progress(0.95 * min(1.0, (start + step) / len(U_all)), "montecarlo: simulate")
    east, north, time_s, failed = (np.concatenate(a) for a in (E, N, T, F))
    if failed[0] or not np.isfinite(east[0, -1]):
        raise SamplingError("case", "the nominal simulation (u = 0) failed or did not land")
    nom_e, nom_n, nom_t = east[0], north[0], time_s[0]
    east, north, time_s, failed = east[1:], north[1:], time_s[1:], failed[1:]
    # Failed rows may carry partial crossings; they are excluded, never treated as data.
    east = np.where(failed[:, None], np.nan, east)
    north = np.where(failed[:, None], np.nan, north)
    time_s = np.where(failed[:, None], np.nan, time_s)

    clouds = []
    for j, h in enumerate(alts):
        ok = np.isfinite(east[:, j]) & np.isfinite(north[:, j])
        nominal = np.array([nom_e[j], nom_n[j]])
        pts = np.column_stack([east[ok, j], north[ok, j]])
        clouds.append(
            AltitudeCloud(
                altitude_m=h,
                east_m=east[ok, j].copy(),
                north_m=north[ok, j].copy(),
                nominal_east_m=float(nom_e[j]),
                nominal_north_m=float(nom_n[j]),
                n_not_crossed=int(np.count_nonzero(~ok & ~failed)),
                stats=cloud_stats(pts, nominal if np.all(np.isfinite(nominal)) else None),
                nominal_time_s=float(nom_t[j]),
                time_earliest_s=float(np.min(time_s[ok, j])) if ok.any() else math.nan,
                time_latest_s=float(np.max(time_s[ok, j])) if ok.any() else math.nan,
            )
        )
    if progress is not None:
        progress(1.0, "montecarlo: statistics")
    return MonteCarloResult(
        parameter_names=tuple(s.name for s in specs),
        varied=tuple(specs[c].name for c in cols),
        u=U,
        altitudes_m=alts,
        east_m=east,
        north_m=north,
        time_s=time_s,
        failed=failed,
        nominal_east_m=nom_e,
        nominal_north_m=nom_n,
        clouds=tuple(clouds),
        seed=seed if isinstance(seed, int) else None,
        design=design,
    )
