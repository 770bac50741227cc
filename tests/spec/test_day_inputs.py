"""The day's inputs in the spec: a tabulated atmosphere, the deployment's UTC time, provenance.

Every problem is named at its own item (``atmosphere.density_kg_m3[3]``, never the union's tag in the
path), a profile must span the flight, and what ``tubes wind import`` prints is a valid atmosphere.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.engine import Case, CaseError, load_case
from app.engine.atmosphere import standard_atmosphere
from app.spec import ProfileAtmosphere, StandardAtmosphere
from app.spec.docs import field_rows
from app.spec.limits import MAX_PROVENANCE_CHARS
from app.winds import ImportOptions, import_file

DATA = Path(__file__).resolve().parents[1] / "winds" / "data"


def ce5() -> dict[str, Any]:
    return copy.deepcopy(load_case("ce5").to_dict())


def standard_profile(bottom_m: float = 0.0, top_m: float = 20_000.0, step_m: float = 500.0) -> dict[str, Any]:
    """USSA76 written as a day's table (for the shape checks; the engine tests compare the flights)."""
    z = np.arange(bottom_m, top_m + 0.5 * step_m, step_m)
    t, p, rho = standard_atmosphere(z)
    return {
        "model": "profile",
        "altitudes_m": z.tolist(),
        "density_kg_m3": rho.tolist(),
        "temperature_k": t.tolist(),
        "pressure_pa": p.tolist(),
    }


def problems(d: dict[str, Any]) -> dict[str, str]:
    with pytest.raises(CaseError) as err:
        Case.from_dict(d)
    return {p.field: p.message for p in err.value.problems}


def test_what_the_importer_prints_is_a_valid_atmosphere_with_provenance() -> None:
    imported = import_file(
        DATA / "uwyo_53068_2020121612.html", ImportOptions(ground_m=1000.0, deployment_altitude_m=11_000.0)
    ).to_dict()
    d = ce5()
    d["wind"] = {**imported["wind"], "provenance": imported["provenance"]}
    d["atmosphere"] = {**imported["atmosphere"], "provenance": imported["provenance"]}
    case = Case.from_dict(d)
    assert isinstance(case.atmosphere, ProfileAtmosphere)
    assert case.atmosphere.altitudes_m[0] <= 1000.0 and case.atmosphere.altitudes_m[-1] >= 11_000.0
    assert case.atmosphere.provenance is not None and case.atmosphere.provenance["sha256"]
    assert case.wind.provenance == imported["provenance"]
    # The stored form reads back to the same case (the worker reads the stored resolution).
    assert Case.from_dict(json.loads(json.dumps(case.to_dict()))) == case


def test_a_standard_atmosphere_without_the_model_tag_is_still_the_standard() -> None:
    d = ce5()
    d["atmosphere"] = {"density_scale": 1.1}
    atm = Case.from_dict(d).atmosphere
    assert isinstance(atm, StandardAtmosphere) and atm.density_scale == 1.1


def test_profile_problems_are_named_at_their_item_without_the_union_tag() -> None:
    d = ce5()
    prof = standard_profile()
    prof["density_kg_m3"][3] = -0.2
    prof["density_kg_m3"][7] = 2.5
    d["atmosphere"] = prof
    found = problems(d)
    assert "atmosphere.density_kg_m3[3]" in found and "kg/m3" in found["atmosphere.density_kg_m3[3]"], found
    assert "atmosphere.density_kg_m3[7]" in found
    # The table's own rules (checked once every value is valid), every broken one at once:
    prof = standard_profile()
    prof["altitudes_m"][5] = prof["altitudes_m"][4]
    prof["temperature_k"] = prof["temperature_k"][:-1]
    d["atmosphere"] = prof
    found = {**found, **problems(d)}
    assert "strictly increase" in found["atmosphere.altitudes_m[5]"]
    assert "equal length" in found["atmosphere.temperature_k"]
    assert not any(".profile." in f for f in found), found
    d["atmosphere"] = {"model": "sounding"}
    assert "not an atmosphere model" in problems(d)["atmosphere.model"]
    d["atmosphere"] = {**standard_profile(), "density_scale": 1.0, "foo": 1}
    assert "atmosphere.foo" in problems(d)


def test_a_profile_must_span_the_flight() -> None:
    d = ce5()  # ground 1000 m, deployment 11 km
    d["atmosphere"] = standard_profile(bottom_m=1500.0, top_m=9000.0)
    found = problems(d)
    assert "above the ground" in found["atmosphere.altitudes_m[0]"]
    last = len(d["atmosphere"]["altitudes_m"]) - 1
    assert "below the deployment" in found[f"atmosphere.altitudes_m[{last}]"]


def test_a_job_that_raises_the_deployment_must_stay_inside_the_profile() -> None:
    from app.spec import box_problems

    d = ce5()
    d["atmosphere"] = standard_profile(top_m=11_200.0)  # the 11 km deployment + 500 m half width leaves it
    case = Case.from_dict(d)
    found = [p for p in box_problems(case, ["deployment_altitude_m"])]
    assert found and "highest deployment (11500 m)" in found[0].message
    assert box_problems(case, ["wind_speed_pct"]) == []


def test_the_deployment_time_needs_a_zone_and_is_kept_in_utc() -> None:
    d = ce5()
    d["deployment"]["utc"] = "2020-12-17T01:30:00+08:00"
    case = Case.from_dict(d)
    assert case.deployment.utc is not None and case.deployment.utc.utcoffset().total_seconds() == 0
    assert case.to_dict()["deployment"]["utc"] == "2020-12-16T17:30:00Z"
    assert Case.from_dict(case.to_dict()) == case
    for bad, words in (("2020-12-16T17:30:00", "no zone"), ("yesterday", "not ISO 8601"), (1608139800, "datetime")):
        d["deployment"]["utc"] = bad
        message = problems(d)["deployment.utc"]
        assert words in message, (bad, message)


def test_provenance_must_be_small_json() -> None:
    d = ce5()
    d["wind"]["provenance"] = {"file": "x.txt", "bad": math.nan}
    assert "JSON" in problems(d)["wind.provenance"]
    d["wind"]["provenance"] = {"notes": "x" * MAX_PROVENANCE_CHARS}
    assert "carried into every result" in problems(d)["wind.provenance"]
    d["wind"]["provenance"] = ["not", "an", "object"]
    assert "wind.provenance" in problems(d)


def test_the_docs_table_lists_the_new_fields_with_their_limits() -> None:
    rows = {r.path: r for r in field_rows()}
    for path in ("atmosphere.altitudes_m", "atmosphere.density_kg_m3", "atmosphere.temperature_k"):
        assert rows[path].limit is not None and rows[path].limit.reason, path
    assert rows["atmosphere.provenance"].type == "JSON object"
    assert rows["wind.provenance"].type == "JSON object"
    assert "ISO 8601" in rows["deployment.utc"].type
    assert "`ussa1976`" in rows["atmosphere.model"].type and "`profile`" in rows["atmosphere.model"].type
