"""A synthetic tube result in the agreed GeoJSON shape, for when the real engine is not available.

The rings are ellipses about a drifting nominal point, sampled on one common angular grid (same vertex
count, same angles), counter-clockwise and closed, exactly the contract the engine promises. The
numbers are made up; only the shape of the data matters to the map.
"""

from __future__ import annotations

import math
import random
from typing import Any

ORIGIN_LON, ORIGIN_LAT = 111.40, 42.05  # near the CE-5 landing zone (Siziwang Banner)
M_PER_DEG_LAT = 111_320.0


def _lonlat(east_m: float, north_m: float) -> list[float]:
    lon = ORIGIN_LON + east_m / (M_PER_DEG_LAT * math.cos(math.radians(ORIGIN_LAT)))
    lat = ORIGIN_LAT + north_m / M_PER_DEG_LAT
    return [round(lon, 7), round(lat, 7)]


def synthetic_tube(
    altitudes_m: tuple[float, ...] = (10_000.0, 7_000.0, 4_000.0, 1_500.0),
    n_vertices: int = 48,
    n_mc: int = 150,
    seed: int = 0,
) -> dict[str, Any]:
    """FeatureCollection: one ring per altitude, nominal LineString, MC MultiPoints, landing Point."""
    rng = random.Random(seed)
    top = max(altitudes_m)
    features: list[dict[str, Any]] = []

    def nominal_en(alt: float) -> tuple[float, float]:
        drop = top + 500.0 - alt  # drift grows as the capsule descends
        return 0.9 * drop, 0.35 * drop

    for alt in altitudes_m:
        ce, cn = nominal_en(alt)
        a = 600.0 + 0.45 * (top + 500.0 - alt)  # ring grows with the time under canopy
        b = 0.6 * a
        ring = []
        for k in range(n_vertices):
            th = 2 * math.pi * k / n_vertices
            r_wobble = 1.0 + 0.08 * math.sin(3 * th)
            ring.append(_lonlat(ce + a * r_wobble * math.cos(th), cn + b * r_wobble * math.sin(th)))
        ring.append(ring[0])
        cloud = []
        for _ in range(n_mc):
            th, r = rng.uniform(0, 2 * math.pi), math.sqrt(rng.random()) * 0.93
            cloud.append(_lonlat(ce + a * r * math.cos(th), cn + b * r * math.sin(th)))
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "Polygon", "coordinates": [ring]},
                "properties": {
                    "kind": "ring",
                    "altitude_m": alt,
                    "ring_area_m2": round(math.pi * a * b, 1),
                    "mc_inside_share": 0.987,
                    "area_over_mc_hull": 1.12,
                    "nominal_lonlat": _lonlat(ce, cn),
                },
            }
        )
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "MultiPoint", "coordinates": cloud},
                "properties": {"kind": "montecarlo", "altitude_m": alt},
            }
        )
    ground = 1_000.0
    track = [_lonlat(*nominal_en(alt)) for alt in range(int(top + 500), int(ground) - 1, -250)]
    features.append(
        {
            "type": "Feature",
            "geometry": {"type": "LineString", "coordinates": track},
            "properties": {"kind": "nominal"},
        }
    )
    features.append(
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": track[-1]},
            "properties": {"kind": "landing"},
        }
    )
    return {"type": "FeatureCollection", "features": features}
