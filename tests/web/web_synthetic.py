"""A synthetic tube result in the agreed GeoJSON shape, for when the real engine is not available.

The rings are ellipses about a drifting nominal point, sampled on one common angular grid (same vertex
count, same angles), counter-clockwise and closed, exactly the contract the engine promises. The
numbers are made up; only the shape of the data matters to the map.
"""

from __future__ import annotations

import itertools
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


def _scaled_ring(ring: list[list[float]], centre: list[float], factor: float) -> list[list[float]]:
    return [
        [round(centre[0] + factor * (p[0] - centre[0]), 7), round(centre[1] + factor * (p[1] - centre[1]), 7)]
        for p in ring
    ]


def _square(lon: float, lat: float, half_deg: float) -> list[list[float]]:
    ring = [[lon - half_deg, lat - half_deg], [lon + half_deg, lat - half_deg], [lon + half_deg, lat + half_deg]]
    ring.append([lon - half_deg, lat + half_deg])
    return [*ring, ring[0]]


DESCENT_MPS = 10.0  # a made-up constant descent rate for the made-up times below


def with_future_features(tube: dict[str, Any], top_m: float = 11_000.0) -> dict[str, Any]:
    """The tube plus what issue 14 will add, in its agreed property names (values made up).

    - rings carry ``time_earliest_s`` / ``time_nominal_s`` / ``time_latest_s``;
    - the nominal track carries ``times_s`` per vertex;
    - ``probability`` regions (50/95/99.7 %) per altitude, shrunk copies of the rings;
    - two ``zone`` features: one on the ground ring (reachable), one 30 km away (not);
    - an observed ``track`` LineString and a tracked ``state`` Point.
    """
    features: list[dict[str, Any]] = []
    rings = [f for f in tube["features"] if f["properties"].get("kind") == "ring"]
    ground = min(rings, key=lambda f: f["properties"]["altitude_m"])
    for f in tube["features"]:
        props = dict(f["properties"])
        if props.get("kind") in ("probability", "zone"):
            continue  # a real tube has its own now: the made-up ones below replace them, so counts are known
        if props.get("kind") == "ring":
            t = (top_m - props["altitude_m"]) / DESCENT_MPS
            props.update(
                time_earliest_s=round(0.92 * t, 1), time_nominal_s=round(t, 1), time_latest_s=round(1.08 * t, 1)
            )
            centre = props["nominal_lonlat"]
            for level, factor in ((0.5, 0.35), (0.95, 0.6), (0.997, 0.8)):
                features.append(
                    {
                        "type": "Feature",
                        "geometry": {
                            "type": "Polygon",
                            "coordinates": [_scaled_ring(f["geometry"]["coordinates"][0], centre, factor)],
                        },
                        "properties": {"kind": "probability", "level": level, "altitude_m": props["altitude_m"]},
                    }
                )
        if props.get("kind") == "nominal" and isinstance(props.get("altitudes_m"), list):
            props["times_s"] = [round((top_m - h) / DESCENT_MPS, 2) for h in props["altitudes_m"]]
        features.append({**f, "properties": props})
    g_lon, g_lat = ground["properties"]["nominal_lonlat"]
    features.append(
        {
            "type": "Feature",
            "geometry": {"type": "Polygon", "coordinates": [_square(g_lon, g_lat, 0.004)]},
            "properties": {
                "kind": "zone",
                "name": "Village",
                "reachable": True,
                "probability": 0.12,
                "probability_ci": [0.09, 0.15],
                "n_samples": 2000,
                "closest_m": 0.0,
                "altitudes_over_m": [1000.0],
            },
        }
    )
    features.append(
        {
            "type": "Feature",
            "geometry": {"type": "Polygon", "coordinates": [_square(g_lon + 0.4, g_lat, 0.01)]},
            "properties": {
                "kind": "zone",
                "name": "Lake",
                "reachable": False,
                "probability": 0.0,
                "probability_ci": [0.0, 0.0018],
                "n_samples": 2000,
                "closest_m": 28_500.0,
                "altitudes_over_m": [],
            },
        }
    )
    track = [
        p for f in tube["features"] if f["properties"].get("kind") == "nominal" for p in f["geometry"]["coordinates"]
    ]
    observed = [[p[0] + 0.002, p[1] + 0.001] for p in track[: len(track) // 2 : 10]]
    features.append(
        {
            "type": "Feature",
            "geometry": {"type": "LineString", "coordinates": observed},
            "properties": {"kind": "track"},
        }
    )
    features.append(
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": observed[-1]},
            "properties": {"kind": "state", "altitude_m": 5000.0, "time_s": 300.0},
        }
    )
    return {"type": "FeatureCollection", "features": features}


def _circle_en(ce: float, cn: float, r: float, n: int, clockwise: bool = False) -> list[tuple[float, float]]:
    """A closed circle of n vertices in metres east/north; counter-clockwise unless `clockwise`."""
    sign = -1.0 if clockwise else 1.0
    angles = [sign * 2 * math.pi * k / n for k in range(n)]
    pts = [(ce + r * math.cos(a), cn + r * math.sin(a)) for a in angles]
    return [*pts, pts[0]]


def _area_en(ring: list[tuple[float, float]]) -> float:
    """Shoelace area of a closed ring in metres (signed: positive counter-clockwise)."""
    return 0.5 * sum(a[0] * b[1] - b[0] * a[1] for a, b in itertools.pairwise(ring))


def faces_shape(alt: float, n: int = 64) -> tuple[list[list[list[tuple[float, float]]]], float]:
    """The made-up faces region at `alt`: polygons of closed rings in metres, and its area (m²).

    Its topology changes with altitude as a faces tube's may: one disc at 7 km and above, an
    annulus (one hole) from 6.5 to 4 km, two parts the first with a hole from 3.5 to 2.5 km, two
    plain parts from 2 km down. The centre drifts east 2.5 m per metre of descent, so the job
    altitudes' rings (9, 5, 1 km) do not overlap on the map.
    """
    ce, grow = 2.5 * (9000.0 - alt), 1.0 + (9000.0 - alt) / 16_000.0
    if alt >= 7000:
        polys = [[_circle_en(ce, 0.0, 1500.0 * grow, n)]]
    elif alt >= 4000:
        polys = [[_circle_en(ce, 0.0, 3500.0 * grow, n), _circle_en(ce, 0.0, 1500.0 * grow, n, clockwise=True)]]
    else:
        r = 2000.0 * grow
        first = [_circle_en(ce, 1.75 * r, r, n)]
        if alt >= 2500:
            first.append(_circle_en(ce, 1.75 * r, 0.4 * r, n, clockwise=True))
        polys = [first, [_circle_en(ce, -1.75 * r, r, n)]]
    area = sum(_area_en(ring) for poly in polys for ring in poly)
    return polys, area


def faces_tube(
    altitudes_m: tuple[float, ...] = (9000.0, 5000.0, 1000.0),
    n_vertices: int = 64,
    level_step_m: float = 500.0,
    n_mc: int = 0,
    seed: int = 0,
) -> dict[str, Any]:
    """A faces-method result (docs/tube.md "The faces method") in the engine's GeoJSON shape, made up.

    A ``ring`` per job altitude (9 km: a disc, Polygon; 5 km: an annulus, Polygon with a hole;
    1 km: two parts, MultiPolygon) with ``ring_area_m2``, ``n_parts``, ``n_holes`` and crossing
    times, and ``ring_level`` features every `level_step_m` from the lowest to the highest job
    altitude whose topology changes across the levels (see :func:`faces_shape`); `n_mc` Monte Carlo
    points per job altitude (in each ring's first exterior's disc); a nominal track and the landing.
    Areas are those of the polygons as sampled (shoelace in metres).
    """
    rng = random.Random(seed)

    def geometry(polys: list[list[list[tuple[float, float]]]]) -> dict[str, Any]:
        coords = [[[_lonlat(e, nn) for e, nn in ring] for ring in poly] for poly in polys]
        if len(coords) == 1:
            return {"type": "Polygon", "coordinates": coords[0]}
        return {"type": "MultiPolygon", "coordinates": coords}

    def shape_props(polys: list[list[list[tuple[float, float]]]]) -> dict[str, int]:
        return {"n_parts": len(polys), "n_holes": sum(len(poly) - 1 for poly in polys)}

    top = max(altitudes_m)
    features: list[dict[str, Any]] = []
    for alt in altitudes_m:
        polys, area = faces_shape(alt, n_vertices)
        t = (top + 500.0 - alt) / DESCENT_MPS
        features.append(
            {
                "type": "Feature",
                "geometry": geometry(polys),
                "properties": {
                    "kind": "ring",
                    "altitude_m": alt,
                    "ring_area_m2": area,
                    "mc_inside_share": 1.0,
                    "area_over_mc_hull": 1.5,
                    "nominal_lonlat": _lonlat(2.5 * (9000.0 - alt), 0.0),
                    "n_vertices": sum(len(ring) - 1 for poly in polys for ring in poly),
                    **shape_props(polys),
                    "time_earliest_s": round(0.9 * t, 1),
                    "time_nominal_s": round(t, 1),
                    "time_latest_s": round(1.1 * t, 1),
                },
            }
        )
        if n_mc:
            ring = polys[0][0]
            ce = sum(q[0] for q in ring[:-1]) / (len(ring) - 1)
            cn = sum(q[1] for q in ring[:-1]) / (len(ring) - 1)
            r = math.hypot(ring[0][0] - ce, ring[0][1] - cn)
            cloud = []
            for _ in range(n_mc):
                th, rr = rng.uniform(0, 2 * math.pi), math.sqrt(rng.random()) * 0.93 * r
                cloud.append(_lonlat(ce + rr * math.cos(th), cn + rr * math.sin(th)))
            features.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "MultiPoint", "coordinates": cloud},
                    "properties": {"kind": "montecarlo", "altitude_m": alt},
                }
            )
    low = min(altitudes_m)
    n_levels = round((top - low) / level_step_m) + 1
    for k in range(n_levels):
        alt = top - k * level_step_m
        polys, area = faces_shape(alt, n_vertices)
        features.append(
            {
                "type": "Feature",
                "geometry": geometry(polys),
                "properties": {
                    "kind": "ring_level",
                    "altitude_m": alt,
                    "area_m2": round(area, 1),
                    **shape_props(polys),
                    "computed": alt in altitudes_m,
                },
            }
        )
    track = [_lonlat(2.5 * (9000.0 - alt), 0.0) for alt in range(int(top + 500), int(low) - 1, -250)]
    features.append(
        {"type": "Feature", "geometry": {"type": "LineString", "coordinates": track}, "properties": {"kind": "nominal"}}
    )
    features.append(
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": track[-1]},
            "properties": {"kind": "landing", "altitude_m": low - 5.0},
        }
    )
    return {"type": "FeatureCollection", "properties": {"kind": "tube", "method": "faces"}, "features": features}
