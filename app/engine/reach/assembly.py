"""The assembly: rings from the union of all boundary candidates, the Monte Carlo comparison, and
:class:`TubeResult` with its outputs (metrics.json, rings.csv, GeoJSON)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from datetime import datetime
from typing import TYPE_CHECKING, Any

import numpy as np

from app.engine.case import Case
from app.engine.day import day_properties, with_crossing_utc, with_day
from app.engine.geo import feature_collection
from app.engine.live.outputs import LiveOutputs, live_outputs
from app.engine.live.zones import PASS_STEP_M
from app.engine.reach.model import DescentModel, FloatArray, Progress, _nominal_track, _to_lonlat
from app.engine.reach.settings import TubeSettings
from app.engine.reach.subproblem import SubproblemResult
from app.engine.region import Region, RegionTube
from app.engine.tube import Ring, Tube, hull_area_m2, inside_share, ring_from_points

if TYPE_CHECKING:
    from app.engine.montecarlo import MonteCarloResult

#: Altitude step at which a faces tube is tested against hazard zones between its rings, metres.
FACES_PASS_STEP_M = 250.0
#: Altitude levels of a faces tube's slider grid (``kind: "ring_level"``): 500 m apart over the
#: paper's 9 to 1 km.
LEVELS = 17


@dataclass(frozen=True)
class AltitudeMetrics:
    """The comparison of one ring with the Monte Carlo cloud at its altitude.

    Attributes
    ----------
    altitude_m : float
    ring_area_m2 : float
        Area enclosed by the ring, m^2.
    mc_inside_share : float
        Share (0..1) of the Monte Carlo crossings inside the ring; NaN without a cloud.
    area_over_mc_hull : float
        Ring area over the area of the cloud's convex hull; NaN without a cloud.
    mc_hull_area_m2 : float
    mc_points : int
        Monte Carlo crossings at this altitude.
    n_candidates : int
        Boundary candidates the ring was assembled from.
    max_radius_m : float
        Largest distance from O^H to the ring, metres.
    nominal_east_m, nominal_north_m : float
        O^H, metres.
    """

    altitude_m: float
    ring_area_m2: float
    mc_inside_share: float
    area_over_mc_hull: float
    mc_hull_area_m2: float
    mc_points: int
    n_candidates: int
    max_radius_m: float
    nominal_east_m: float
    nominal_north_m: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary; NaN (no Monte Carlo cloud) becomes null."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()}


@dataclass(frozen=True)
class TubeResult:
    """The assembled tube with its Monte Carlo comparison.

    Attributes
    ----------
    settings : TubeSettings
    tube : Tube
        Rings at the job altitudes (increasing altitude), interpolable with ``tube.ring_at``.
    altitude_metrics : tuple of AltitudeMetrics
        Same order as ``settings.altitudes_m`` (highest first).
    nominal_east_m, nominal_north_m, nominal_altitude_m : arrays
        Nominal trajectory, metres.
    mc_east_m, mc_north_m : tuple of arrays
        Monte Carlo crossings per job altitude (same order as ``settings.altitudes_m``).
    simulations : dict of str to int
        ``nominal`` (crossings + trajectory), ``seeds`` (the plan's seed design, 0 for a random
        start), ``subproblems``, ``montecarlo`` (with its nominal), ``total``.
    evaluations : int
        Objective evaluations of all subproblems (cache hits included).
    n_failed : int
        Evaluations that failed or missed their altitude.
    subproblem_summary : tuple of dict
        Per subproblem: index, altitude, frame, quadrant, evaluations, simulations, failures.
    wall_time_s : float or None
        Set by :func:`compute_tube`.
    workers : int or None
        Processes used by :func:`compute_tube`.
    day : dict
        The day's context of the case (``app.engine.day.day_properties``: provenance of the wind and
        atmosphere, the deployment's UTC); empty for a stand-in model.
    deployment_utc : datetime or None
        The deployment's UTC time, for the UTC twins of crossing times in metrics.json.
    """

    settings: TubeSettings
    tube: Tube | RegionTube
    altitude_metrics: tuple[AltitudeMetrics, ...]
    nominal_east_m: FloatArray = field(repr=False)
    nominal_north_m: FloatArray = field(repr=False)
    nominal_altitude_m: FloatArray = field(repr=False)
    mc_east_m: tuple[FloatArray, ...] = field(repr=False)
    mc_north_m: tuple[FloatArray, ...] = field(repr=False)
    simulations: dict[str, int] = field(default_factory=dict)
    evaluations: int = 0
    n_failed: int = 0
    subproblem_summary: tuple[dict[str, Any], ...] = field(default=(), repr=False)
    wall_time_s: float | None = None
    workers: int | None = None
    day: dict[str, Any] = field(default_factory=dict)
    deployment_utc: datetime | None = None
    live: LiveOutputs | None = field(default=None, repr=False)
    """Probability regions, crossing-time windows and hazard zones (app.engine.live), None without them."""
    method_metrics: dict[str, Any] = field(default_factory=dict)
    """What the boundary method reports of itself (faces: mesh, rounds, convergence, interior check)."""

    def ring(self, altitude_m: float) -> Ring | Region:
        """The ring at an altitude (a job altitude, or interpolated between them)."""
        return self.tube.ring_at(altitude_m)

    @property
    def rings(self) -> dict[float, FloatArray]:
        """Ring vertices per job altitude (see :meth:`rings_m`)."""
        return self.rings_m()

    def rings_m(self) -> dict[float, FloatArray]:
        """Ring vertices per job altitude: (n, 2) east/north arrays in metres, counter-clockwise (for a
        faces region: the exterior of its largest part)."""
        return {r.altitude_m: np.column_stack([r.east_m, r.north_m]) for r in self.tube.rings}

    def metrics(self) -> dict[str, Any]:
        """The ``metrics.json`` document."""
        s = self.settings
        if s.method == "faces":
            return self._faces_metrics()
        doc = {
            "method": s.method,
            "method_description": "MOEA/D (pymoo, Tchebycheff), 8 quadrant subproblems per altitude, rings from "
            "the union archive of all subproblems; Monte Carlo target shooting for comparison",
            "simulations": int(self.simulations.get("total", 0)),
            "simulations_breakdown": dict(self.simulations),
            "evaluations": self.evaluations,
            "cache_hits": self.evaluations - int(self.simulations.get("subproblems", 0)),
            "n_failed_evaluations": self.n_failed,
            "budget": s.budget,
            "budget_note": s.budget_note,
            "population": s.population,
            "generations": s.generations,
            "requested_population": s.requested_population,
            "requested_generations": s.requested_generations,
            "n_subproblems": s.n_subproblems,
            "parameters": list(s.parameters),
            "seed": s.seed,
            "mc_n": s.mc_n,
            "mc_seed": s.mc_seed,
            "n_angles": s.n_angles,
            "frames_deg": list(s.frames_deg),
            "initial": s.initial,
            "n_seeds": s.n_seeds,
            **self._common_metrics(),
        }
        return dict(with_crossing_utc(doc, self.deployment_utc))

    def _common_metrics(self) -> dict[str, Any]:
        """What metrics.json says of every method after its own fields: run, settings, altitudes, day."""
        return {
            "wall_time_s": self.wall_time_s,
            "workers": self.workers,
            "settings": self.settings.to_dict(),
            "altitudes": [
                {**m.to_dict(), **(self.live.window_properties(m.altitude_m) if self.live else {})}
                for m in self.altitude_metrics
            ],
            **(self.live.summary() if self.live else {}),
            **self.day,
        }

    def _faces_metrics(self) -> dict[str, Any]:
        s = self.settings
        doc = {
            "method": s.method,
            "method_description": "regions traced from the images of the decision box's 2-faces, refined near the "
            "boundary (docs/tube.md); Monte Carlo target shooting for comparison",
            "simulations": int(self.simulations.get("total", 0)),
            "simulations_breakdown": dict(self.simulations),
            "n_failed_evaluations": self.n_failed,
            "budget": s.budget,
            "budget_note": s.budget_note,
            "tolerance_m": s.tolerance_m,
            "parameters": list(s.parameters),
            "seed": s.seed,
            "mc_n": s.mc_n,
            "mc_seed": s.mc_seed,
            **self.method_metrics,
            **self._common_metrics(),
        }
        return dict(with_crossing_utc(doc, self.deployment_utc))

    def _level_features(self, ll: Any) -> list[dict[str, Any]]:
        """The region on a fine altitude grid between the job altitudes, for the map's slider.

        ``kind: "ring_level"``, one per level (``LEVELS`` of them, the job altitudes among them), each
        traced from the mesh with every node moved linearly in altitude (:meth:`RegionTube.ring_at`):
        a shape that splits or opens a hole between two rings does so on these levels too, which
        vertex-by-vertex blending of two polygons cannot do.
        """
        assert isinstance(self.tube, RegionTube)
        alts = self.tube.altitudes_m
        if len(alts) < 2:
            return []
        levels = np.unique(np.r_[np.linspace(alts[0], alts[-1], LEVELS), alts])
        out = []
        for h in levels[::-1]:
            region = self.tube.ring_at(float(h))
            if region.geometry.is_empty:
                continue
            out.append(
                {
                    "type": "Feature",
                    "geometry": _region_geometry(region, ll),
                    "properties": {
                        "kind": "ring_level",
                        "altitude_m": round(float(h), 3),
                        "area_m2": round(region.area_m2, 1),
                        "n_parts": region.n_parts,
                        "n_holes": region.n_holes,
                        "computed": bool(np.any(np.isclose(h, alts))),
                    },
                }
            )
        return out

    def _metric(self, altitude_m: float) -> AltitudeMetrics:
        for m in self.altitude_metrics:
            if m.altitude_m == altitude_m:
                return m
        raise KeyError(altitude_m)

    def rings_csv(self, case: DescentModel) -> str:
        """``rings.csv``: one row per ring vertex (altitude, angle, east, north, lon, lat, radius)."""
        if isinstance(self.tube, RegionTube):
            return _regions_csv(self.tube, case)
        lines = ["altitude_m,angle_deg,east_m,north_m,lon_deg,lat_deg,radius_m"]
        for ring in sorted(self.tube.rings, key=lambda r: -r.altitude_m):
            lon, lat = _to_lonlat(case, ring.east_m, ring.north_m)
            for k in range(ring.angles_rad.size):
                lines.append(
                    f"{ring.altitude_m:g},{math.degrees(ring.angles_rad[k]):.4f},{ring.east_m[k]:.3f},"
                    f"{ring.north_m[k]:.3f},{lon[k]:.7f},{lat[k]:.7f},{ring.radius_m[k]:.3f}"
                )
        return "\n".join(lines) + "\n"

    def to_geojson(self, case: DescentModel) -> dict[str, Any]:
        """RFC 7946 FeatureCollection: rings (Polygon), nominal (LineString), Monte Carlo (MultiPoint), landing.

        Rings are counter-clockwise, closed, [lon, lat], all with ``n_angles + 1`` positions on the
        common angular grid (vertex k at angle 360 k / n_angles degrees from east about O^H).
        """

        def ll(e: FloatArray, n: FloatArray) -> list[list[float]]:
            lon, lat = _to_lonlat(case, np.asarray(e, dtype=np.float64), np.asarray(n, dtype=np.float64))
            return [[round(float(a), 7), round(float(b), 7)] for a, b in zip(lon, lat, strict=True)]

        features: list[dict[str, Any]] = []
        for h in self.settings.altitudes_m:
            ring = self.tube.ring_at(h)
            m = self._metric(h)
            nominal = ll(np.array([ring.origin_east_m]), np.array([ring.origin_north_m]))[0]
            props = {"kind": "ring", **m.to_dict(), "nominal_lonlat": nominal}
            if isinstance(ring, Region):
                geometry = _region_geometry(ring, ll)
                props.update(n_vertices=sum(len(r) - 1 for p in ring.polygons_m() for r in p),
                             n_parts=ring.n_parts, n_holes=ring.n_holes)  # fmt: skip
            else:
                coords = ll(ring.east_m, ring.north_m)
                coords.append(coords[0])
                geometry = {"type": "Polygon", "coordinates": [coords]}
                props["n_vertices"] = ring.angles_rad.size
            if self.live is not None:
                props.update(self.live.window_properties(h))
            features.append({"type": "Feature", "geometry": geometry, "properties": props})
        if isinstance(self.tube, RegionTube):
            features.extend(self._level_features(ll))
        e, n, h_m = self.nominal_east_m, self.nominal_north_m, self.nominal_altitude_m
        step = max(1, math.ceil(len(e) / 500))
        keep = np.unique(np.r_[np.arange(0, len(e), step), len(e) - 1])
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": ll(e[keep], n[keep])},
                "properties": {"kind": "nominal", "altitudes_m": [round(float(v), 2) for v in h_m[keep]]},
            }
        )
        for h, me, mn in zip(self.settings.altitudes_m, self.mc_east_m, self.mc_north_m, strict=True):
            if len(me) == 0:
                continue
            features.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "MultiPoint", "coordinates": ll(me, mn)},
                    "properties": {"kind": "montecarlo", "altitude_m": h, "n": len(me)},
                }
            )
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": ll(e[-1:], n[-1:])[0]},
                "properties": {
                    "kind": "landing",
                    "altitude_m": round(float(h_m[-1]), 2),
                    **(self.live.landing_window.properties() if self.live else {}),
                },
            }
        )
        if self.live is not None:
            features.extend(self.live.features(lambda e, n: _to_lonlat(case, e, n)))
        return with_day(case, feature_collection(features, {"kind": "tube", "method": self.settings.method}))


def _montecarlo(case: DescentModel, settings: TubeSettings, progress: Progress | None) -> MonteCarloResult | None:
    """The Monte Carlo check at the job altitudes (independent seed); None when it is skipped."""
    if settings.mc_n <= 0:
        return None
    from app.engine.montecarlo import run_montecarlo

    return run_montecarlo(
        case, settings.mc_n, list(settings.altitudes_m), settings.mc_seed, progress, design=settings.mc_design
    )


def assemble_tube(
    case: DescentModel, settings: TubeSettings, results: Sequence[SubproblemResult], progress: Progress | None = None
) -> TubeResult:
    """Rings from the union of every subproblem's boundary candidates, and the Monte Carlo comparison.

    Parameters
    ----------
    case : app.engine.Case or a stand-in map
    settings : TubeSettings
        The settings the subproblems were planned with.
    results : sequence of SubproblemResult
        All subproblems of the plan, in any order.
    progress : callable, optional
        ``progress(fraction, stage)``.

    Raises
    ------
    ValueError
        If results are missing or come from another plan.
    """
    if len(results) != settings.n_subproblems:
        raise ValueError(f"expected {settings.n_subproblems} subproblem results, got {len(results)}")
    results = sorted(results, key=lambda r: r.subproblem.index)
    if [r.subproblem.index for r in results] != list(range(settings.n_subproblems)):
        raise ValueError("subproblem results must cover the plan exactly once")
    alts = settings.altitudes_m
    if any(r.subproblem.altitudes_m != alts for r in results):
        raise ValueError("subproblem results come from a plan with other altitudes")
    first = results[0].subproblem
    east = np.vstack([r.candidates_east_m for r in results])
    north = np.vstack([r.candidates_north_m for r in results])
    rings: list[Ring] = []
    for ai, h in enumerate(alts):
        rings.append(
            ring_from_points(
                h,
                east[:, ai],
                north[:, ai],
                first.origins_east_m[ai],
                first.origins_north_m[ai],
                n_angles=settings.n_angles,
                frames_deg=settings.frames_deg,
            )
        )
    tube = Tube.from_rings(rings)
    sub_sims = sum(r.simulations for r in results)
    seeds = settings.n_seeds
    summary = tuple(
        {
            "index": r.subproblem.index,
            "altitude_m": r.subproblem.altitude_m,
            "frame_deg": r.subproblem.frame_deg,
            "quadrant": r.subproblem.quadrant,
            "evaluations": r.evaluations,
            "simulations": r.simulations,
            "n_failed": r.n_failed,
            "n_candidates": len(r.candidates_u),
        }
        for r in results
    )
    return finish_tube(
        case,
        settings,
        tube,
        {"nominal": 2, "seeds": seeds, "subproblems": sub_sims},
        progress,
        evaluations=sum(r.evaluations for r in results),
        n_failed=sum(r.n_failed for r in results),
        subproblem_summary=summary,
    )


def finish_tube(
    case: DescentModel,
    settings: TubeSettings,
    tube: Tube | RegionTube,
    simulations: dict[str, int],
    progress: Progress | None = None,
    **fields: Any,
) -> TubeResult:
    """The Monte Carlo comparison, the live outputs and the per-altitude metrics of a traced tube.

    ``simulations``: what the boundary search ran so far, by part; the Monte Carlo check and the
    total are added. ``fields``: further :class:`TubeResult` fields of the method.
    """
    alts = settings.altitudes_m
    if progress is not None:
        progress(0.05, "rings")
    nom_e, nom_n, nom_h = _nominal_track(case)

    def mc_progress(f: float, stage: str) -> None:
        if progress is not None:
            progress(0.05 + 0.9 * f, stage)

    mc = _montecarlo(case, settings, mc_progress)
    if mc is None:
        mc_e: list[FloatArray] = [np.zeros(0) for _ in alts]
        mc_n: list[FloatArray] = [np.zeros(0) for _ in alts]
        mc_sims = 0
    else:
        mc_e = [np.asarray(mc.cloud(h).east_m) for h in alts]
        mc_n = [np.asarray(mc.cloud(h).north_m) for h in alts]
        mc_sims = mc.n + 1
    live = _live(case, settings, tube, mc)
    metrics: list[AltitudeMetrics] = []
    for ai, h in enumerate(alts):
        ring = tube.ring_at(h)
        hull = hull_area_m2(mc_e[ai], mc_n[ai])
        area = ring.area_m2
        metrics.append(
            AltitudeMetrics(
                altitude_m=h,
                ring_area_m2=area,
                mc_inside_share=inside_share(ring, mc_e[ai], mc_n[ai]),
                area_over_mc_hull=area / hull if hull > 0 else float("nan"),
                mc_hull_area_m2=hull,
                mc_points=len(mc_e[ai]),
                n_candidates=ring.n_candidates,
                max_radius_m=ring.max_radius_m,
                nominal_east_m=ring.origin_east_m,
                nominal_north_m=ring.origin_north_m,
            )
        )
    sims = {**simulations, "montecarlo": mc_sims}
    sims["total"] = sum(sims.values())
    if progress is not None:
        progress(1.0, "assembled")
    return TubeResult(
        settings=settings,
        tube=tube,
        altitude_metrics=tuple(metrics),
        nominal_east_m=nom_e,
        nominal_north_m=nom_n,
        nominal_altitude_m=nom_h,
        mc_east_m=tuple(mc_e),
        mc_north_m=tuple(mc_n),
        simulations=sims,
        live=live,
        day=day_properties(case) if isinstance(case, Case) else {},
        deployment_utc=case.deployment.utc if isinstance(case, Case) else None,
        **fields,
    )


def _region_geometry(region: Region, ll: Any) -> dict[str, Any]:
    """GeoJSON Polygon (one part) or MultiPolygon of a region, [lon, lat], RFC 7946 winding."""
    polys = [[ll(r[:, 0], r[:, 1]) for r in rings] for rings in region.polygons_m()]
    if len(polys) == 1:
        return {"type": "Polygon", "coordinates": polys[0]}
    return {"type": "MultiPolygon", "coordinates": polys}


def _regions_csv(tube: RegionTube, case: DescentModel) -> str:
    """rings.csv of a faces tube: the moead columns, then ``part`` (polygon) and ``ring`` (0 exterior, k hole k)."""
    lines = ["altitude_m,angle_deg,east_m,north_m,lon_deg,lat_deg,radius_m,part,ring"]
    for region in sorted(tube.regions, key=lambda r: -r.altitude_m):
        for p, rings in enumerate(region.polygons_m()):
            for k, r in enumerate(rings):
                e, n = r[:-1, 0], r[:-1, 1]
                lon, lat = _to_lonlat(case, e, n)
                de, dn = e - region.origin_east_m, n - region.origin_north_m
                ang = np.degrees(np.mod(np.arctan2(dn, de), 2 * math.pi))
                rad = np.hypot(de, dn)
                for v in range(len(e)):
                    lines.append(
                        f"{region.altitude_m:g},{ang[v]:.4f},{e[v]:.3f},{n[v]:.3f},{lon[v]:.7f},{lat[v]:.7f},"
                        f"{rad[v]:.3f},{p},{k}"
                    )
    return "\n".join(lines) + "\n"


def _live(
    case: DescentModel, settings: TubeSettings, tube: Tube | RegionTube, mc: MonteCarloResult | None
) -> LiveOutputs:
    """Probability regions and time windows of the Monte Carlo check, and the hazard zones."""

    def ring_at(h: float) -> tuple[FloatArray, FloatArray]:
        r = tube.ring_at(h)
        return r.east_m, r.north_m

    return live_outputs(
        [] if mc is None else mc.live_clouds(),
        float(case.ground_altitude_m),
        lambda e, n: _to_lonlat(case, e, n),
        rings_m=[(r.altitude_m, r.east_m, r.north_m) for r in tube.rings],
        ring_at=ring_at,
        geometry_at=(lambda h: tube.ring_at(h).geometry) if isinstance(tube, RegionTube) else None,
        # A faces region is traced anew at each step (tens of ms, not a vertex blend): 250 m steps.
        pass_step_m=FACES_PASS_STEP_M if isinstance(tube, RegionTube) else PASS_STEP_M,
        # UTC twins of every crossing time are added by app.engine.day (with_day) afterwards.
        zones=settings.zones,
    )
