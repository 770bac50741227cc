"""Hazard zones of a job (``job.zones``): a GeoJSON FeatureCollection of named Polygons (RFC 7946).

Checked when the spec is read, each problem at its place (``job.zones.features[3].geometry``): at
most ``MAX_ZONES`` zones, each a Polygon with a non-empty ``properties.name`` (unique), every ring
closed with at least four positions, longitudes and latitudes in range, and the polygon valid
(shapely's ``is_valid``: no self-intersection, holes inside the exterior). GeoJSON's foreign members
(``id``, ``bbox``, other properties) are allowed and ignored.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, Self

from pydantic import Field, Strict, model_validator

from app.spec.base import SpecModel, described, raise_problems
from app.spec.errors import Problem
from app.spec.limits import MAX_ZONE_VERTICES, MAX_ZONES

_GEOJSON = SpecModel.model_config | {"extra": "ignore"}
Position = Annotated[tuple[float, ...], Strict(False)]
Ring = Annotated[tuple[Position, ...], Strict(False)]


class ZoneGeometry(SpecModel):
    """A GeoJSON Polygon: an exterior ring and optional holes, positions [longitude, latitude] in degrees."""

    model_config = _GEOJSON

    type: Literal["Polygon"] = described("GeoJSON geometry type: only Polygon.")
    coordinates: Annotated[tuple[Ring, ...], Strict(False)] = described(
        "Rings [exterior, hole, ...], each a closed list of [longitude_deg, latitude_deg] positions (WGS84).",
        min_length=1,
        max_length=100,
    )

    @model_validator(mode="after")
    def _a_valid_polygon(self) -> Self:
        problems: list[Problem] = []
        total = 0
        for i, ring in enumerate(self.coordinates):
            total += len(ring)
            where = ("coordinates", i)
            if len(ring) < 4:
                problems.append(Problem(where, f"a ring needs at least 4 positions (closed), got {len(ring)}"))
                continue
            bad = next((j for j, p in enumerate(ring) if not 2 <= len(p) <= 3), None)
            if bad is not None:
                problems.append(Problem((*where, bad), "a position is [longitude_deg, latitude_deg]"))
                continue
            off = next((j for j, p in enumerate(ring) if not (-180 <= p[0] <= 180 and -90 <= p[1] <= 90)), None)
            if off is not None:
                problems.append(Problem((*where, off), f"{list(ring[off])} is not a [longitude, latitude] in degrees"))
                continue
            if tuple(ring[0][:2]) != tuple(ring[-1][:2]):
                problems.append(Problem(where, "the ring is not closed: its last position must repeat the first"))
        if total > MAX_ZONE_VERTICES:
            problems.append(Problem(("coordinates",), f"{total} positions, at most {MAX_ZONE_VERTICES} per zone"))
        raise_problems("ZoneGeometry", problems)
        return self

    def polygon(self) -> Any:
        """The shapely Polygon in degrees (for the validity check)."""
        from shapely.geometry import Polygon

        rings = [[p[:2] for p in ring] for ring in self.coordinates]
        return Polygon(rings[0], rings[1:])


class ZoneProperties(SpecModel):
    """A zone's properties; ``name`` is required, any other property is ignored."""

    model_config = _GEOJSON

    name: Annotated[str, Field(min_length=1, max_length=200)] = described("Name of the zone (unique within the job).")


class Zone(SpecModel):
    """One hazard zone: a GeoJSON Feature with a Polygon geometry and a name."""

    model_config = _GEOJSON

    type: Literal["Feature"] = described("GeoJSON object type: Feature.")
    properties: ZoneProperties = described("The zone's properties (its name).")
    geometry: ZoneGeometry = described("The zone's area.")

    @model_validator(mode="after")
    def _not_self_intersecting(self) -> Self:
        import shapely

        poly = self.geometry.polygon()
        if not poly.is_valid:
            reason = shapely.is_valid_reason(poly)
            raise_problems("Zone", [Problem(("geometry",), f"not a valid polygon: {reason}")])
        if not poly.area > 0 or not math.isfinite(poly.area):
            raise_problems("Zone", [Problem(("geometry",), "the polygon has no area")])
        return self


class ZoneCollection(SpecModel):
    """``job.zones``: a GeoJSON FeatureCollection of named Polygons."""

    model_config = _GEOJSON

    type: Literal["FeatureCollection"] = described("GeoJSON object type: FeatureCollection.")
    features: Annotated[tuple[Zone, ...], Strict(False)] = described(
        f"The zones, at most {MAX_ZONES}.", max_length=MAX_ZONES
    )

    @model_validator(mode="after")
    def _unique_names(self) -> Self:
        seen: set[str] = set()
        problems = []
        for i, f in enumerate(self.features):
            if f.properties.name in seen:
                message = f"{f.properties.name!r} names another zone too: names must be unique"
                problems.append(Problem(("features", i, "properties", "name"), message))
            seen.add(f.properties.name)
        raise_problems("ZoneCollection", problems)
        return self
