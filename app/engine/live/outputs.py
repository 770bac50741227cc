"""The live outputs of a tube or Monte Carlo result: probability regions, time windows and hazard
zones computed from the clouds and the rings, and their GeoJSON features.

The result builders (``app.engine.reach.assembly``, ``app.engine.montecarlo``) call
:func:`live_outputs` once and :meth:`LiveOutputs.features` when they write GeoJSON.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.engine.footprint import json_safe
from app.engine.live.hdr import HDR_LEVELS, ProbabilityRegion, highest_density_regions
from app.engine.live.windows import TimeWindow, time_window
from app.engine.live.zones import PASS_STEP_M, ZoneReport, zone_polygons_m, zone_reports

FloatArray = NDArray[np.float64]
LonLat = Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray]]

#: Decimal places of longitude/latitude in GeoJSON: 1e-7 deg is about 1 cm.
LONLAT_DECIMALS = 7

__all__ = ["Cloud", "LiveOutputs", "geometry_to_geojson", "live_outputs"]


@dataclass(frozen=True)
class Cloud:
    """Monte Carlo crossings at one altitude: positions (m) and times (s), NaN where not crossed."""

    altitude_m: float
    east_m: FloatArray
    north_m: FloatArray
    time_s: FloatArray
    nominal_time_s: float = math.nan


def _ring_lonlat(coords_m: Any, to_lonlat: LonLat) -> list[list[float]]:
    xy = np.asarray(coords_m, dtype=np.float64)[:, :2]
    lon, lat = to_lonlat(xy[:, 0], xy[:, 1])
    ring = np.round(np.column_stack([lon, lat]), LONLAT_DECIMALS).tolist()
    if ring and ring[0] != ring[-1]:
        ring.append(ring[0])
    return ring


def _polygon_lonlat(poly: Any, to_lonlat: LonLat) -> list[list[list[float]]]:
    return [_ring_lonlat(poly.exterior.coords, to_lonlat)] + [_ring_lonlat(h.coords, to_lonlat) for h in poly.interiors]


def geometry_to_geojson(geom_m: Any, to_lonlat: LonLat) -> dict[str, Any] | None:
    """A shapely Polygon / MultiPolygon in metres as GeoJSON in [lon, lat]; None when empty.

    Orientation is kept from the metres (exteriors counter-clockwise, holes clockwise, as
    :func:`shapely.geometry.polygon.orient` leaves them): east -> longitude and north -> latitude
    are increasing maps, so the local projection does not turn a ring over.
    """
    if geom_m is None or geom_m.is_empty:
        return None
    parts = list(getattr(geom_m, "geoms", [geom_m]))
    if len(parts) == 1:
        return {"type": "Polygon", "coordinates": _polygon_lonlat(parts[0], to_lonlat)}
    return {"type": "MultiPolygon", "coordinates": [_polygon_lonlat(p, to_lonlat) for p in parts]}


def _feature(geometry: dict[str, Any] | None, properties: dict[str, Any]) -> dict[str, Any]:
    return {"type": "Feature", "geometry": geometry, "properties": properties}


@dataclass(frozen=True)
class LiveOutputs:
    """Probability regions, time windows per altitude (the ground's = the landing window), zones.

    Attributes
    ----------
    regions : tuple of ProbabilityRegion
        For every cloud altitude, one region per level.
    windows : dict of float to TimeWindow
        Crossing-time window per cloud altitude.
    landing_altitude_m : float
        The ground altitude (its window is the landing window).
    zones : tuple of ZoneReport
    zone_geometries : tuple of dict
        The zones' GeoJSON geometries, as given (wound as RFC 7946 wants).
    """

    regions: tuple[ProbabilityRegion, ...] = ()
    windows: dict[float, TimeWindow] = field(default_factory=dict)
    landing_altitude_m: float = math.nan
    zones: tuple[ZoneReport, ...] = ()
    zone_geometries: tuple[dict[str, Any], ...] = ()

    def window(self, altitude_m: float) -> TimeWindow:
        """The crossing-time window at an altitude (within 0.5 m); an empty window if none."""
        for h, w in self.windows.items():
            if abs(h - altitude_m) <= 0.5:
                return w
        return TimeWindow(math.nan, math.nan, math.nan, 0, "none")

    def window_properties(self, altitude_m: float) -> dict[str, Any]:
        """``time_earliest_s`` ... of an altitude, for a ring's or a cloud's properties."""
        return self.window(altitude_m).properties()

    @property
    def landing_window(self) -> TimeWindow:
        """The landing (ground crossing) window."""
        return self.window(self.landing_altitude_m)

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary for metrics / the job summary: windows, regions' areas, zones."""
        return json_safe(
            {
                "landing_window": self.landing_window.properties(),
                "time_windows": [{"altitude_m": h, **w.properties()} for h, w in self.windows.items()],
                "probability_regions": [
                    {k: v for k, v in r.properties().items() if k != "method"} for r in self.regions
                ],
                "zones": [z.properties() for z in self.zones],
            }
        )

    def features(self, to_lonlat: LonLat) -> list[dict[str, Any]]:
        """GeoJSON features: ``kind: "probability"`` per region, ``kind: "zone"`` per zone."""
        out = []
        for r in self.regions:
            geom = geometry_to_geojson(r.geometry_m, to_lonlat)
            if geom is not None:
                landing = abs(r.altitude_m - self.landing_altitude_m) <= 0.5
                out.append(_feature(geom, json_safe({"kind": "probability", **r.properties(), "landing": landing})))
        for z, geom in zip(self.zones, self.zone_geometries, strict=True):
            out.append(_feature(geom, json_safe({"kind": "zone", **z.properties()})))
        return out


def _ring_polygon(east_m: FloatArray, north_m: FloatArray) -> Any:
    import shapely
    from shapely.geometry import Polygon

    poly = Polygon(np.column_stack([east_m, north_m]))
    return poly if poly.is_valid else shapely.make_valid(poly)


def live_outputs(
    clouds: Sequence[Cloud],
    ground_altitude_m: float,
    to_lonlat: LonLat,
    *,
    rings_m: Sequence[tuple[float, FloatArray, FloatArray]] = (),
    ring_at: Callable[[float], tuple[FloatArray, FloatArray]] | None = None,
    geometry_at: Callable[[float], Any] | None = None,
    pass_step_m: float = PASS_STEP_M,
    zones: Any = None,
    levels: Sequence[float] = HDR_LEVELS,
) -> LiveOutputs:
    """Regions and windows of every cloud; zones against the rings and the landing cloud.

    Parameters
    ----------
    clouds : the Monte Carlo crossings per altitude (empty: no Monte Carlo check).
    ground_altitude_m : the landing altitude, m.
    to_lonlat : the model's local metres -> (lon, lat) map (zones are given in WGS84).
    rings_m : (altitude, east, north) of each ring, metres.
    ring_at : the tube interpolated at any altitude between its rings ((east, north) vertices).
    geometry_at : the tube's shapely geometry (metres) at any altitude between its rings; when given it
        is used instead of the rings' vertices (a region of any shape, with holes).
    pass_step_m : altitude step at which the tube is tested against the zones between its rings.
    zones : ``app.spec.zones.ZoneCollection`` or None.
    levels : probability levels of the regions.
    """
    regions: list[ProbabilityRegion] = []
    windows: dict[float, TimeWindow] = {}
    for c in clouds:
        regions.extend(highest_density_regions(c.east_m, c.north_m, c.altitude_m, levels))
        windows[float(c.altitude_m)] = time_window(c.time_s, c.nominal_time_s)
    reports: list[ZoneReport] = []
    geometries: list[dict[str, Any]] = []
    if zones is not None and zones.features:
        names = [f.properties.name for f in zones.features]
        coords = [f.geometry.coordinates for f in zones.features]
        polys = zone_polygons_m(coords, to_lonlat)
        alts = [h for h, _, _ in rings_m]
        ring_polys = [geometry_at(h) if geometry_at else _ring_polygon(e, n) for h, e, n in rings_m]
        pass_alts: list[float] = []
        pass_polys: list[Any] = []
        if (ring_at is not None or geometry_at is not None) and len(alts) >= 2:
            lo, hi = min(alts), max(alts)
            pass_alts = [float(h) for h in np.unique(np.r_[np.arange(lo, hi, pass_step_m), hi])]
            pass_polys = [geometry_at(h) if geometry_at else _ring_polygon(*ring_at(h)) for h in pass_alts]  # type: ignore[misc]
        landing = next((c for c in clouds if abs(c.altitude_m - ground_altitude_m) <= 0.5), None)
        reports = zone_reports(
            names,
            polys,
            alts,
            ring_polys,
            ground_altitude_m,
            None if landing is None else landing.east_m,
            None if landing is None else landing.north_m,
            pass_alts,
            pass_polys,
        )
        from shapely.geometry.polygon import orient

        # As given, but wound as RFC 7946 wants (exterior counter-clockwise, holes clockwise).
        geometries = [
            geometry_to_geojson(orient(f.geometry.polygon(), sign=1.0), lambda x, y: (x, y)) or {}
            for f in zones.features
        ]
    return LiveOutputs(
        regions=tuple(regions),
        windows=windows,
        landing_altitude_m=float(ground_altitude_m),
        zones=tuple(reports),
        zone_geometries=tuple(geometries),
    )
