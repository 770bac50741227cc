"""Resolution of a request into a ResolvedJob: defaults filled once, kind rules, box, budget, storage."""

from __future__ import annotations

import copy
import json
from typing import Any

import pytest

from app.engine import load_case
from app.engine.reach import TubeSettings
from app.preflight import ResolvedJob, resolve
from app.spec import (
    DEFAULT_FACES_BUDGET,
    DEFAULT_MONTECARLO_N,
    DEFAULT_SOBOL_N,
    PAPER_ALTITUDES_M,
    PAPER_PARAMETERS,
    CaseError,
    MonteCarloSettings,
    SensitivitySettings,
    SimulateSettings,
    Spec,
)


@pytest.fixture(scope="module")
def ce5() -> dict[str, Any]:
    return load_case("ce5").to_dict()


def spec(ce5: dict[str, Any], **job: Any) -> Spec:
    return Spec.model_validate({**copy.deepcopy(ce5), **({"job": job} if job else {})})


def problems(kind: str, s: Spec, max_budget: int | None = None) -> dict[str, str]:
    with pytest.raises(CaseError) as err:
        resolve(kind, s, max_budget)
    return {p.field: p.message for p in err.value.problems}


def test_defaults_are_filled_once_and_every_kind_gets_its_own(ce5: dict[str, Any]) -> None:
    s = spec(ce5)
    sim = resolve("simulate", s).settings
    assert isinstance(sim, SimulateSettings) and sim.altitudes_m == PAPER_ALTITUDES_M
    mc = resolve("montecarlo", s).settings
    assert isinstance(mc, MonteCarloSettings)
    assert (mc.n, mc.seed, mc.design, mc.parameters) == (DEFAULT_MONTECARLO_N, 0, "random", s.parameter_names)
    sobol = resolve("sensitivity", s)
    assert isinstance(sobol.settings, SensitivitySettings) and sobol.settings.n == DEFAULT_SOBOL_N
    assert sobol.simulations == DEFAULT_SOBOL_N * (len(s.uncertainty) + 2) + 1
    tube = resolve("tube", s).settings
    assert isinstance(tube, TubeSettings)
    # The paper's six parameters and altitudes, the faces method within its default budget (not the
    # paper's 50-minute run).
    assert tube.parameters == PAPER_PARAMETERS and tube.budget == DEFAULT_FACES_BUDGET and tube.method == "faces"
    assert tube.max_simulations == DEFAULT_FACES_BUDGET
    assert tube.altitudes_m == PAPER_ALTITUDES_M  # 9 km is below the lowest deployment, 10.5 km


def test_the_tube_resolution_is_the_engines_derivation(ce5: dict[str, Any]) -> None:
    job = {"budget": 20_000, "altitudes_m": [9000, 5000], "seed": 4, "method": "moead"}
    resolved = resolve("tube", spec(ce5, **job), max_budget=2_000_000)
    assert resolved.settings == TubeSettings.from_job(load_case("ce5"), job)
    assert resolved.simulations == resolved.settings.max_simulations <= 20_000 == resolved.budget
    assert resolved.settings.budget_note  # the budget reduced the run, and says so


def test_kind_rules_name_the_job_field_and_the_limit(ce5: dict[str, Any]) -> None:
    assert "is outside [1, 10000000] runs" in problems("montecarlo", spec(ce5, n=0))["job.n"]
    assert "power of two" in problems("sensitivity", spec(ce5, n=100))["job.n"]
    assert "[0, 200000]" in problems("tube", spec(ce5, n=300_000))["job.n"]
    found = problems("montecarlo", spec(ce5, altitudes_m=[10_700, 500]))
    assert set(found) == {"job.altitudes_m[0]", "job.altitudes_m[1]"}  # every problem at once
    assert "[1000, 10500)" in found["job.altitudes_m[0]"]  # ground <= h < lowest deployment


def test_the_budget_is_capped_and_checked(ce5: dict[str, Any]) -> None:
    assert "cap of 1000" in problems("montecarlo", spec(ce5, budget=5000), max_budget=1000)["job.budget"]
    assert "budget of 1000" in problems("montecarlo", spec(ce5), max_budget=1000)["job.n"]
    assert resolve("montecarlo", spec(ce5, n=999), max_budget=1000).simulations == 1000
    assert "population" in str(problems("tube", spec(ce5, population=1000, generations=1000), max_budget=10**6))


def test_the_box_a_job_samples_must_stay_physical(ce5: dict[str, Any]) -> None:
    d = copy.deepcopy(ce5)
    mass = next(i for i, p in enumerate(d["uncertainty"]) if p["name"] == "mass_kg")
    d["uncertainty"][mass]["half_width"] = 400.0  # 298 +- 400 kg reaches -102 kg
    s = Spec.model_validate(d)
    assert resolve("simulate", s).simulations == 1  # the nominal flies; nothing samples the box
    assert "-102 kg" in problems("montecarlo", s)[f"uncertainty[{mass}].half_width"]
    # A tube varies the paper's six (not the mass) by default: its box is physical.
    assert resolve("tube", s, max_budget=2_000_000).settings.parameters == PAPER_PARAMETERS
    assert f"uncertainty[{mass}].half_width" in problems("tube", spec_with_mass(d, mass))


def spec_with_mass(d: dict[str, Any], mass: int) -> Spec:
    return Spec.model_validate({**d, "job": {"parameters": ["mass_kg", "wind_speed_pct"]}})


def test_a_sampling_job_whose_nominal_cannot_land_is_refused(ce5: dict[str, Any]) -> None:
    d = copy.deepcopy(ce5)
    d["integrator"]["max_time_s"] = 60.0  # the descent takes ten minutes
    s = Spec.model_validate(d)
    assert resolve("simulate", s).simulations == 1  # a simulate job reports the timeout as its result
    assert "still in the air" in problems("montecarlo", s)["integrator.max_time_s"]


def test_the_stored_resolution_reads_back_as_it_was(ce5: dict[str, Any]) -> None:
    for kind in ("simulate", "montecarlo", "sensitivity", "tube"):
        resolved = resolve(kind, spec(ce5, n=64, seed=3), max_budget=2_000_000)
        stored = json.loads(json.dumps(resolved.stored()))  # through the JSON column
        assert ResolvedJob.from_stored(stored) == resolved
        assert stored["settings"]["kind"] == kind == resolved.kind


def test_a_raw_spec_stored_before_resolutions_is_resolved_once(ce5: dict[str, Any]) -> None:
    raw = {**ce5, "job": {"n": 10, "seed": 2}}  # what the API stored until now
    resolved = ResolvedJob.from_stored(raw, "montecarlo", 2_000_000)
    assert resolved == resolve("montecarlo", spec(ce5, n=10, seed=2), 2_000_000)
    with pytest.raises(CaseError):
        ResolvedJob.from_stored({"spec_version": 1, "case": {}})
