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
