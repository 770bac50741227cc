"""`job.zones` is checked when the spec is read: every bad zone is named at its place."""

from __future__ import annotations

import copy
from typing import Any

import pytest

from app.engine import load_case
from app.spec import CaseError, Spec

SQUARE = [[111.60, 42.00], [111.62, 42.00], [111.62, 42.02], [111.60, 42.02], [111.60, 42.00]]
BOWTIE = [[111.60, 42.00], [111.62, 42.02], [111.62, 42.00], [111.60, 42.02], [111.60, 42.00]]


def zone(name: Any, ring: list[list[float]], *holes: list[list[float]]) -> dict[str, Any]:
    return {
        "type": "Feature",
        "id": 7,  # GeoJSON foreign members are allowed
        "properties": {"name": name, "population": 300},
        "geometry": {"type": "Polygon", "coordinates": [ring, *holes]},
    }


def spec_with(features: list[dict[str, Any]]) -> dict[str, Any]:
    d = copy.deepcopy(load_case("ce5").to_dict())
    d["job"] = {"zones": {"type": "FeatureCollection", "features": features}}
    return d


def problem_fields(d: dict[str, Any]) -> list[str]:
    with pytest.raises(CaseError) as err:
        Spec.from_dict(d)
    return [p.field for p in err.value.problems]


def test_valid_zones_are_read_with_their_holes() -> None:
    hole = [[111.605, 42.005], [111.605, 42.01], [111.61, 42.01], [111.61, 42.005], [111.605, 42.005]]
    spec = Spec.from_dict(spec_with([zone("village", SQUARE), zone("lake", SQUARE, hole)]))
    assert spec.job is not None and spec.job.zones is not None
    assert [f.properties.name for f in spec.job.zones.features] == ["village", "lake"]
    assert len(spec.job.zones.features[1].geometry.coordinates) == 2


@pytest.mark.parametrize(
    ("features", "field"),
    [
        ([zone("a", SQUARE), zone("b", SQUARE), zone("c", SQUARE), zone("bowtie", BOWTIE)],
         "job.zones.features[3].geometry"),
        ([zone("open", SQUARE[:-1])], "job.zones.features[0].geometry.coordinates[0]"),
        ([zone("short", SQUARE[:3])], "job.zones.features[0].geometry.coordinates[0]"),
        ([zone("", SQUARE)], "job.zones.features[0].properties.name"),
        ([zone(3, SQUARE)], "job.zones.features[0].properties.name"),
        ([zone("twice", SQUARE), zone("twice", SQUARE)], "job.zones.features[1].properties.name"),
        ([zone("far", [[200.0, 42.0], *SQUARE[1:-1], [200.0, 42.0]])],
         "job.zones.features[0].geometry.coordinates[0][0]"),
        ([{**zone("line", SQUARE), "geometry": {"type": "LineString", "coordinates": SQUARE}}],
         "job.zones.features[0].geometry.type"),
        ([zone("a", SQUARE)] * 1001, "job.zones.features"),
    ],
)  # fmt: skip
def test_bad_zones_are_named(features: list[dict[str, Any]], field: str) -> None:
    assert field in problem_fields(spec_with(features))


def test_a_zone_hole_outside_its_exterior_is_not_a_polygon() -> None:
    far_hole = [[111.70, 42.10], [111.70, 42.11], [111.71, 42.11], [111.71, 42.10], [111.70, 42.10]]
    assert "job.zones.features[0].geometry" in problem_fields(spec_with([zone("x", SQUARE, far_hole)]))
