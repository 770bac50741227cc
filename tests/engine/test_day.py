"""The day's context of a result (app/engine/day.py): provenance of wind and atmosphere, UTC twins of crossing times."""

from __future__ import annotations

import copy
from datetime import UTC, datetime
from typing import Any

from app.engine import Case, load_case
from app.engine.day import CROSSING_TIME_KEYS, result_provenance, utc_text, with_crossing_utc, with_day

START = datetime(2020, 12, 16, 17, 30, tzinfo=UTC)


def ce5(**deployment: Any) -> Case:
    d = copy.deepcopy(load_case("ce5").to_dict())
    d["deployment"].update(deployment)
    return Case.from_dict(d)


def test_utc_text_adds_seconds_to_the_deployment_and_crosses_midnight() -> None:
    assert utc_text(START, 0.0) == "2020-12-16T17:30:00.000Z"
    assert utc_text(START, 612.3456) == "2020-12-16T17:40:12.345Z"
    assert utc_text(START, 6.5 * 3600) == "2020-12-17T00:00:00.000Z"
    assert utc_text(START, float("nan")) is None and utc_text(START, None) is None


def test_every_crossing_time_gets_its_twin_and_durations_do_not() -> None:
    doc = {
        "features": [
            {"properties": {"time_s": 60.0, "times_s": [0.0, 1.5, None], "wall_time_s": 3.0}},
            {"properties": {"time_earliest_s": 1.0, "time_latest_s": 2.0, "time_nominal_s": 1.5}},
        ],
        "landing": {"time_s": 600.0},
        "time_in_stage_s": 4.0,
        "descent_time_s": 600.0,
    }
    out = with_crossing_utc(doc, START)
    p0, p1 = out["features"][0]["properties"], out["features"][1]["properties"]
    assert p0["time_utc"] == "2020-12-16T17:31:00.000Z"
    assert p0["times_utc"] == ["2020-12-16T17:30:00.000Z", "2020-12-16T17:30:01.500Z", None]
    assert {"time_earliest_utc", "time_latest_utc", "time_nominal_utc"} <= set(p1)
    assert out["landing"]["time_utc"] == "2020-12-16T17:40:00.000Z"
    assert "wall_time_utc" not in p0 and "time_in_stage_utc" not in out and "descent_time_utc" not in out
    assert doc["landing"] == {"time_s": 600.0}, "the input is not changed"
    assert with_crossing_utc(doc, None) is doc
    assert set(CROSSING_TIME_KEYS.values()) == {k[: -len("_s")] + "_utc" for k in CROSSING_TIME_KEYS}


def test_a_result_carries_provenance_and_utc_only_when_known() -> None:
    fc = {"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"time_s": 10.0}}]}
    plain = with_day(ce5(), fc)
    assert plain["properties"]["provenance"]["atmosphere"]["source"].startswith("US Standard Atmosphere 1976")
    assert plain["properties"]["provenance"]["wind"]["levels"] == 8
    assert "deployment_utc" not in plain["properties"] and "time_utc" not in plain["features"][0]["properties"]
    timed = with_day(ce5(utc="2020-12-16T17:30:00Z"), fc)
    assert timed["properties"]["deployment_utc"] == "2020-12-16T17:30:00.000Z"
    assert timed["features"][0]["properties"]["time_utc"] == "2020-12-16T17:30:10.000Z"
    summary = with_day(ce5(utc="2020-12-16T17:30:00Z"), {"landing": {"time_s": 1.0}})
    assert summary["provenance"] and summary["landing"]["time_utc"] == "2020-12-16T17:30:01.000Z"
    assert with_day(object(), fc) is fc, "a stand-in model has no day"


def test_the_specs_provenance_is_what_results_carry() -> None:
    d = copy.deepcopy(load_case("ce5").to_dict())
    d["wind"]["provenance"] = {"format": "uwyo", "sha256": "ab" * 32}
    d["atmosphere"]["provenance"] = {"format": "uwyo", "note": "too few levels: USSA76"}
    prov = result_provenance(Case.from_dict(d))
    assert prov == {"wind": d["wind"]["provenance"], "atmosphere": d["atmosphere"]["provenance"]}
