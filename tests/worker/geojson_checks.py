"""RFC 7946 checks of a result FeatureCollection: closed rings, counter-clockwise exteriors, lon/lat order."""

from __future__ import annotations

import itertools
from typing import Any

from shapely.geometry import shape


def _signed_area(ring: list[list[float]]) -> float:
    return 0.5 * sum(a[0] * b[1] - b[0] * a[1] for a, b in itertools.pairwise(ring))


def _positions(geometry: dict[str, Any]) -> list[list[float]]:
    kind, coords = geometry["type"], geometry["coordinates"]
    if kind == "Point":
        return [coords]
    if kind in ("LineString", "MultiPoint"):
        return list(coords)
    if kind == "Polygon":
        return [p for ring in coords for p in ring]
    if kind == "MultiPolygon":
        return [p for poly in coords for ring in poly for p in ring]
    raise AssertionError(f"unexpected geometry type {kind}")


def check_feature_collection(
    fc: dict[str, Any], lon0: float, lat0: float, max_offset_deg: float = 1.5
) -> dict[str, int]:
    """Assert the collection is valid GeoJSON near (lon0, lat0); returns a count of geometry types."""
    assert fc["type"] == "FeatureCollection"
    assert fc["features"], "empty result"
    counts: dict[str, int] = {}
    for feature in fc["features"]:
        assert feature["type"] == "Feature"
        assert isinstance(feature.get("properties"), dict)
        geometry = feature["geometry"]
        if geometry is None:
            counts["null"] = counts.get("null", 0) + 1
            continue
        kind = geometry["type"]
        counts[kind] = counts.get(kind, 0) + 1
        for pos in _positions(geometry):
            assert 2 <= len(pos) <= 3, pos
            lon, lat = pos[0], pos[1]
            # The case origin is at 111.5 E, 42.1 N: swapped coordinates would land 70 degrees away.
            assert abs(lon - lon0) < max_offset_deg and abs(lat - lat0) < max_offset_deg, (pos, lon0, lat0)
        if kind == "Polygon":
            for i, ring in enumerate(geometry["coordinates"]):
                assert len(ring) >= 4, "a linear ring needs at least 4 positions"
                assert ring[0] == ring[-1], "ring not closed"
                area = _signed_area(ring)
                assert (area > 0) if i == 0 else (area < 0), "exterior must be counter-clockwise, holes clockwise"
        if kind == "LineString":
            assert len(geometry["coordinates"]) >= 2
        shp = shape(geometry)
        assert shp.is_valid, f"invalid {kind}"
    return counts
