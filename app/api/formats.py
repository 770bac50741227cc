"""Result formats besides GeoJSON: KML (Google Earth), CZML (Cesium) and CSV (one row per position)."""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Iterator
from typing import Any

CSV_COLUMNS = ("feature", "kind", "altitude_m", "geometry", "part", "vertex", "lon_deg", "lat_deg", "height_m")


def _features(collection: dict[str, Any]) -> list[dict[str, Any]]:
    features = collection.get("features") if collection.get("type") == "FeatureCollection" else None
    return [f for f in features or [] if isinstance(f, dict)]


def _positions(geometry: dict[str, Any]) -> Iterator[tuple[int, int, list[float]]]:
    """(part, vertex, position) for every position of a geometry; rings and points are parts."""
    kind, coords = geometry.get("type"), geometry.get("coordinates") or []
    if kind == "Point":
        yield 0, 0, coords
    elif kind in ("LineString", "MultiPoint"):
        for v, pos in enumerate(coords):
            yield (v, 0, pos) if kind == "MultiPoint" else (0, v, pos)
    elif kind in ("Polygon", "MultiLineString"):
        for p, ring in enumerate(coords):
            for v, pos in enumerate(ring):
                yield p, v, pos
    elif kind == "MultiPolygon":
        part = 0
        for polygon in coords:
            for ring in polygon:
                for v, pos in enumerate(ring):
                    yield part, v, pos
                part += 1


def to_csv(collection: dict[str, Any]) -> str:
    """Every position of every Feature as a row; a result without geometry (Sobol indices) as a table."""
    features = _features(collection)
    if features and all(f.get("geometry") is None for f in features):
        return _indices_csv(features)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for i, feature in enumerate(features):
        geometry = feature.get("geometry")
        if not isinstance(geometry, dict):
            continue
        props = feature.get("properties") or {}
        altitude = props.get("altitude_m", "")
        for part, vertex, pos in _positions(geometry):
            height = pos[2] if len(pos) > 2 else ""
            writer.writerow(
                (i, props.get("kind", ""), altitude, geometry.get("type"), part, vertex, pos[0], pos[1], height)
            )
    return out.getvalue()


def _indices_csv(features: list[dict[str, Any]]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(("output", "parameter", "S1", "S1_conf", "ST", "ST_conf"))
    for feature in features:
        outputs = (feature.get("properties") or {}).get("outputs") or {}
        for output, idx in outputs.items():
            for j, name in enumerate(idx.get("names", [])):
                writer.writerow(
                    (output, name, *(idx.get(key, [None] * (j + 1))[j] for key in ("S1", "S1_conf", "ST", "ST_conf")))
                )
    return out.getvalue()


def to_kml(collection: dict[str, Any], name: str) -> str:
    """KML 2.2 of the collection (app.export.kml; features it cannot draw are skipped)."""
    from app.export.kml import to_kml as build_kml

    return build_kml({"type": "FeatureCollection", "features": _features(collection)}, name=name)


def to_czml(collection: dict[str, Any], name: str) -> str:
    """CZML (a JSON list of packets) of the collection: rings and trajectory, time-tagged (app.export.czml)."""
    from app.export.czml import to_czml as build_czml

    return json.dumps(build_czml(collection, name=name), separators=(",", ":"))


def render(collection: dict[str, Any], fmt: str, name: str) -> str:
    """The result as text in one of the download formats: kml, czml or csv."""
    if fmt == "kml":
        return to_kml(collection, name)
    if fmt == "czml":
        return to_czml(collection, name)
    return to_csv(collection)
