"""Local east/north/up metres <-> WGS84 longitude/latitude, and GeoJSON building (KML: app.export.kml).

The local frame's origin is the ground projection of the deployment point (DESIGN.md). Horizontal
positions map to WGS84 through the ellipsoid's meridian and prime-vertical radii of curvature at
the origin (a local equirectangular projection): the error against an exact geodesic is below
1 m within 30 km of the origin, far less than any reachable-set feature. GeoJSON follows RFC 7946:
[longitude, latitude] order, closed polygon rings, counter-clockwise exteriors.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from app.engine.case import Case

WGS84_A_M = 6_378_137.0
WGS84_F = 1.0 / 298.257223563
_E2 = WGS84_F * (2.0 - WGS84_F)

FloatArray = npt.NDArray[np.float64]


def radii_of_curvature_m(latitude_deg: float) -> tuple[float, float]:
    """Meridian radius M and prime-vertical radius N (m) of WGS84 at a latitude (deg)."""
    s = math.sin(math.radians(latitude_deg))
    w = math.sqrt(1.0 - _E2 * s * s)
    return WGS84_A_M * (1.0 - _E2) / w**3, WGS84_A_M / w


def enu_to_lonlat_deg(
    east_m: npt.ArrayLike, north_m: npt.ArrayLike, origin_lat_deg: float, origin_lon_deg: float
) -> tuple[FloatArray, FloatArray]:
    """Longitude and latitude (deg) of local east/north offsets (m) from an origin."""
    m, n = radii_of_curvature_m(origin_lat_deg)
    lat = origin_lat_deg + np.degrees(np.asarray(north_m, dtype=np.float64) / m)
    lon = origin_lon_deg + np.degrees(
        np.asarray(east_m, dtype=np.float64) / (n * math.cos(math.radians(origin_lat_deg)))
    )
    return lon, lat


def lonlat_to_enu_m(
    lon_deg: npt.ArrayLike, lat_deg: npt.ArrayLike, origin_lat_deg: float, origin_lon_deg: float
) -> tuple[FloatArray, FloatArray]:
    """Inverse of `enu_to_lonlat_deg`: east and north offsets (m) of longitudes and latitudes (deg)."""
    m, n = radii_of_curvature_m(origin_lat_deg)
    north = np.radians(np.asarray(lat_deg, dtype=np.float64) - origin_lat_deg) * m
    east = (
        np.radians(np.asarray(lon_deg, dtype=np.float64) - origin_lon_deg) * n * math.cos(math.radians(origin_lat_deg))
    )
    return east, north


def enu_to_lonlat(case: Case, east_m: npt.ArrayLike, north_m: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Longitude and latitude (deg) of positions in a case's local frame."""
    return enu_to_lonlat_deg(east_m, north_m, case.deployment.latitude_deg, case.deployment.longitude_deg)


# ---------------------------------------------------------------- GeoJSON


def _round(x: float) -> float:
    # 1e-7 deg is about 1 cm: enough for any footprint, and keeps the JSON small.
    return round(float(x), 7)


def ring_coordinates(lon_deg: npt.ArrayLike, lat_deg: npt.ArrayLike) -> list[list[float]]:
    """A closed, counter-clockwise linear ring [[lon, lat], ...] from vertex arrays (open or closed)."""
    lon = np.asarray(lon_deg, dtype=np.float64)
    lat = np.asarray(lat_deg, dtype=np.float64)
    if lon.size >= 2 and lon[0] == lon[-1] and lat[0] == lat[-1]:
        lon, lat = lon[:-1], lat[:-1]
    if lon.size < 3:
        raise ValueError("a polygon ring needs at least 3 distinct vertices")
    signed = 0.5 * float(np.sum(lon * np.roll(lat, -1) - np.roll(lon, -1) * lat))
    if signed < 0:
        lon, lat = lon[::-1], lat[::-1]
    coords = [[_round(a), _round(b)] for a, b in zip(lon, lat, strict=True)]
    coords.append(coords[0])
    return coords


def polygon_feature(lon_deg: npt.ArrayLike, lat_deg: npt.ArrayLike, properties: dict[str, Any]) -> dict[str, Any]:
    """GeoJSON Polygon Feature (one exterior ring)."""
    return {
        "type": "Feature",
        "geometry": {"type": "Polygon", "coordinates": [ring_coordinates(lon_deg, lat_deg)]},
        "properties": properties,
    }


def linestring_feature(
    lon_deg: npt.ArrayLike, lat_deg: npt.ArrayLike, properties: dict[str, Any], altitude_m: npt.ArrayLike | None = None
) -> dict[str, Any]:
    """GeoJSON LineString Feature; with altitudes, positions are [lon, lat, altitude_m]."""
    lon = np.asarray(lon_deg, dtype=np.float64)
    lat = np.asarray(lat_deg, dtype=np.float64)
    if altitude_m is None:
        coords = [[_round(a), _round(b)] for a, b in zip(lon, lat, strict=True)]
    else:
        alt = np.asarray(altitude_m, dtype=np.float64)
        coords = [[_round(a), _round(b), round(float(c), 2)] for a, b, c in zip(lon, lat, alt, strict=True)]
    return {"type": "Feature", "geometry": {"type": "LineString", "coordinates": coords}, "properties": properties}


def multipoint_feature(lon_deg: npt.ArrayLike, lat_deg: npt.ArrayLike, properties: dict[str, Any]) -> dict[str, Any]:
    """GeoJSON MultiPoint Feature."""
    lon = np.asarray(lon_deg, dtype=np.float64)
    lat = np.asarray(lat_deg, dtype=np.float64)
    coords = [[_round(a), _round(b)] for a, b in zip(lon, lat, strict=True)]
    return {"type": "Feature", "geometry": {"type": "MultiPoint", "coordinates": coords}, "properties": properties}


def point_feature(lon_deg: float, lat_deg: float, properties: dict[str, Any]) -> dict[str, Any]:
    """GeoJSON Point Feature."""
    return {
        "type": "Feature",
        "geometry": {"type": "Point", "coordinates": [_round(lon_deg), _round(lat_deg)]},
        "properties": properties,
    }


def feature_collection(features: list[dict[str, Any]], properties: dict[str, Any] | None = None) -> dict[str, Any]:
    """GeoJSON FeatureCollection; `properties` is an RFC 7946 foreign member describing the whole result."""
    fc: dict[str, Any] = {"type": "FeatureCollection", "features": features}
    if properties:
        fc["properties"] = properties
    return fc
