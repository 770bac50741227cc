"""Bad cases are refused before any integration, naming the field; failed runs are flagged."""

from __future__ import annotations

import copy
import json
import math
from typing import Any

import numpy as np
import pytest

from app.engine import Case, CaseError, load_case, simulate_batch


def ce5() -> dict[str, Any]:
    return copy.deepcopy(load_case("ce5").to_dict())


def expect_field(d: dict[str, Any], field: str) -> None:
    with pytest.raises(CaseError) as err:
        Case.from_dict(d)
    assert err.value.field == field, str(err.value)


def test_builtin_case_round_trips() -> None:
    case = load_case("ce5")
    assert Case.from_dict(json.loads(json.dumps(case.to_dict()))) == case
    assert case.parameter_names[:3] == ("wind_direction_deg", "wind_speed_pct", "density_pct")
    assert len(case.uncertainty) == 10


def test_every_value_of_the_builtin_case_has_a_source() -> None:
    d = ce5()
    sources = d["sources"]

    def covered(path: str) -> bool:
        # A source for "wind" covers "wind.speed_mps[3]"; one for "stages[1].trigger" its kind and value.
        parts = path.replace("[", ".[").split(".")
        return any(".".join(parts[:k]).replace(".[", "[") in sources for k in range(1, len(parts) + 1))

    def leaves(x: Any, path: str):
        if isinstance(x, dict):
            for k, v in x.items():
                yield from leaves(v, f"{path}.{k}" if path else k)
        elif isinstance(x, list):
            for i, v in enumerate(x):
                yield from leaves(v, f"{path}[{i}]")
        elif isinstance(x, int | float) and not isinstance(x, bool):
            yield path

    missing = [
        p for p in leaves({k: v for k, v in d.items() if k not in ("sources", "spec_version")}, "") if not covered(p)
    ]
    assert not missing, missing
    assert all(len(s) > 20 for s in sources.values())


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda d: d["capsule"].update(mass_kg=0.0), "capsule.mass_kg"),
        (lambda d: d["capsule"].update(mass_kg=-5.0), "capsule.mass_kg"),
        (lambda d: d["stages"][1].update(drag_area_m2=0.0), "stages[1].drag_area_m2"),
        (lambda d: d["deployment"].update(altitude_m=900.0), "deployment.altitude_m"),
        (lambda d: d["deployment"].update(speed_mps=math.nan), "deployment.speed_mps"),
        (lambda d: d["wind"].update(altitudes_m=[1000.0, 900.0, *d["wind"]["altitudes_m"][2:]]), "wind.altitudes_m[1]"),
        (lambda d: d["wind"].update(speed_mps=[6.0, "fast", *d["wind"]["speed_mps"][2:]]), "wind.speed_mps[1]"),
        (lambda d: d["uncertainty"][2].update(half_width=-1.0), "uncertainty[2].half_width"),
        (lambda d: d["uncertainty"][0].update(name="gravity_pct"), "uncertainty[0].name"),
        (lambda d: d["capsule"].update(colour="red"), "capsule.colour"),
        (lambda d: d.update(ground_altitude_m=None), "ground_altitude_m"),
    ],
)
def test_unflyable_cases_name_the_field(mutate: Any, field: str) -> None:
    d = ce5()
    mutate(d)
    expect_field(d, field)


def test_altitudes_outside_the_flight_are_refused() -> None:
    case = load_case("ce5")
    with pytest.raises(CaseError) as err:
        simulate_batch(case, None, [9000.0, 12000.0])
    assert err.value.field == "altitudes_m[1]"
    with pytest.raises(CaseError) as err:
        simulate_batch(case, None, [500.0])
    assert err.value.field == "altitudes_m[0]"


def test_bad_deviation_rows_name_row_and_parameter() -> None:
    case = load_case("ce5")
    U = np.zeros((3, 10))
    U[2, 7] = -400.0  # capsule mass would be negative
    with pytest.raises(CaseError) as err:
        simulate_batch(case, U, [1000.0])
    assert err.value.field == "U[2, 7]"
    U = np.zeros((2, 10))
    U[1, 3] = np.nan
    with pytest.raises(CaseError) as err:
        simulate_batch(case, U, [1000.0])
    assert err.value.field == "U[1, 3]"
    with pytest.raises(CaseError):
        simulate_batch(case, np.zeros((2, 9)), [1000.0])


def test_a_run_that_does_not_land_is_failed_not_a_landing_point() -> None:
    d = ce5()
    d["integrator"]["max_time_s"] = 60.0
    r = simulate_batch(Case.from_dict(d), np.zeros((2, 10)), [9000.0, 1000.0])
    assert r.failed.all() and r.n_failed == 2
    assert np.isnan(r.east_m[:, 1]).all()
    assert np.isfinite(r.east_m[:, 0]).all()  # crossings before the failure are still true
    assert r.failure_counts() == {"timeout": 2}


def problems_of(d: dict[str, Any]) -> dict[str, str]:
    with pytest.raises(CaseError) as err:
        Case.from_dict(d)
    return {p.field: p.message for p in err.value.problems}


def test_every_problem_is_reported_at_once_with_the_limit() -> None:
    d = ce5()
    d["capsule"]["inertia_kgm2"] = [5e-324, 5e-324, 5e-324]
    d["capsule"]["drag_area_m2"] = 5e-324  # within [0, 1000]: a vanishing capsule drag area is physical
    d["stages"][1]["riser_length_m"] = 5e-324
    d["wind"]["foo"] = 1
    found = problems_of(d)
    assert set(found) == {
        "capsule.inertia_kgm2[0]", "capsule.inertia_kgm2[1]", "capsule.inertia_kgm2[2]",
        "stages[1].riser_length_m", "wind.foo",
    }  # fmt: skip
    assert "outside [0.001, 1e+06] kg m2" in found["capsule.inertia_kgm2[0]"]
    assert "outside [0.1, 500] m" in found["stages[1].riser_length_m"]
    d = ce5()
    d["capsule"]["mass_kg"] = 1e-320
    assert "outside [1, 20000] kg" in problems_of(d)["capsule.mass_kg"]


def test_whole_case_rules_are_all_reported() -> None:
    d = ce5()
    d["deployment"]["altitude_m"] = 900.0
    d["stages"][1]["trigger"] = {"kind": "altitude", "value_m": 20_000.0}
    d["uncertainty"][1]["name"] = "wind_direction_deg"
    d["uncertainty"][1]["unit"] = "deg"
    found = problems_of(d)
    assert {"deployment.altitude_m", "stages[1].trigger.value_m", "uncertainty[1].name"} <= set(found)
    # A rule between fields runs once its fields are valid: a broken wind table is reported on its own.
    wind = {**d["wind"], "speed_mps": d["wind"]["speed_mps"][:-1]}
    assert "wind.speed_mps" in problems_of({**ce5(), "wind": wind})


def test_rigid_body_damper_and_step_cap_rules() -> None:
    d = ce5()
    d["capsule"]["inertia_kgm2"] = [1e-3, 38.0, 38.0]  # a needle of 298 kg: thinner than a tungsten ball
    assert "tungsten" in problems_of(d)["capsule.inertia_kgm2[0]"]
    d = ce5()
    d["capsule"].update(mass_kg=1.0, inertia_kgm2=[1e-3, 1e-3, 1e-3])
    assert "stops the swing" in problems_of(d)["model.hinge_damping_nms"]
    d = ce5()
    d["integrator"]["max_step_s"] = 1e-4  # 3600 s in 0.1 ms steps: 36 million steps
    assert "step cap" in problems_of(d)["integrator.max_step_s"]


def test_a_document_without_a_version_is_version_one_and_a_newer_one_is_refused() -> None:
    d = ce5()
    d.pop("spec_version")
    assert load_case(d).spec_version == 1 and load_case(d) == load_case("ce5")
    assert "spec_version" in problems_of({**ce5(), "spec_version": 99})


def test_the_engine_reads_tuples_and_the_effective_values() -> None:
    case = load_case("ce5")
    assert isinstance(case.stages, tuple) and isinstance(case.wind.altitudes_m, tuple)
    assert isinstance(case.capsule.inertia_kgm2, tuple) and len(case.capsule.inertia_kgm2) == 3
    assert case.stages[0].trigger.kind == "time" and case.stages[0].trigger.value == 0.0
    assert case.uncertainty[0].sigma == case.uncertainty[0].half_width / 3.0
    d = ce5()
    del d["stages"][1]["reefed_drag_area_m2"], d["stages"][1]["name"], d["uncertainty"][0]["unit"]
    again = Case.from_dict(d)
    assert again.stages[1].reefed_drag_area_m2 == again.stages[1].drag_area_m2  # no reefing by default
    assert again.stages[1].name == "stage1" and again.uncertainty[0].unit == "deg"
    with pytest.raises(ValueError):
        case.capsule.mass_kg = 1.0  # type: ignore[misc]  # frozen
