"""One definition per spec field: the models, the limits table, the parameter registry and the docs agree."""

from __future__ import annotations

from pathlib import Path
from typing import get_args

import pytest

from app.spec import CROSS_FIELD_RULES, LIMITS, PARAMETER_NAMES, UNCERTAIN_PARAMETERS, Spec, UncertainParameter
from app.spec.docs import BEGIN, END, field_rows, section, updated

DOCS = Path(__file__).resolve().parents[2] / "docs" / "interfaces.md"


def test_the_docs_table_is_the_generated_one() -> None:
    text = DOCS.read_text()
    assert BEGIN in text and END in text, "docs/interfaces.md lost its generated-section markers"
    assert updated(text) == text, (
        "docs/interfaces.md is stale: run `python -m app.spec.docs --write docs/interfaces.md`"
    )


def _table_paths(text: str) -> list[str]:
    table = text.split("| field | type | default |", 1)[1].split("\n\n", 1)[0]
    return [line.split("`")[1] for line in table.splitlines()[2:]]


def test_every_field_is_in_the_table_exactly_once() -> None:
    model_paths = [r.path for r in field_rows()]
    table_paths = _table_paths(section())
    assert len(model_paths) == len(set(model_paths)), "a field is defined twice in the models"
    assert table_paths == model_paths
    # The table in the file is that table (not a hand-kept copy).
    assert _table_paths(DOCS.read_text()) == model_paths
    for expected in ("capsule.mass_kg", "stages[].trigger.value_m", "uncertainty[].sigma", "job.n", "job.budget"):
        assert expected in model_paths


def test_every_field_is_described_and_every_number_is_limited() -> None:
    rows = field_rows()
    assert all(r.description for r in rows), [r.path for r in rows if not r.description]
    unlimited = [r.path for r in rows if r.type in ("number", "integer", "list of number") and r.limit is None]
    assert unlimited == []


def test_the_limits_table_names_real_fields_and_is_what_they_use() -> None:
    by_path = {r.path: r for r in field_rows()}
    for key, lim in LIMITS.items():
        # "wind.speed_mps[]" limits every item of the list field wind.speed_mps; "job.n@tube" a kind's job.n.
        path = key.split("@")[0].removesuffix("[]")
        assert path in by_path, f"LIMITS[{key!r}] names no field"
        if "@" not in key:
            assert by_path[path].limit is lim, f"{path} does not use LIMITS[{key!r}]"
        assert lim.reason and len(lim.reason) > 20, key
    for path in CROSS_FIELD_RULES:
        # A rule is reported at a field ("wind.altitudes_m[]") or at an object holding fields ("stages[0].trigger").
        base = path.replace("[0]", "[]").removesuffix("[]")
        assert any(p == base or p.startswith(f"{base}.") for p in by_path), f"rule at {path!r} names no field"


def test_the_parameter_names_are_the_registry() -> None:
    name_type = UncertainParameter.model_fields["name"].annotation
    assert get_args(name_type) == PARAMETER_NAMES == tuple(UNCERTAIN_PARAMETERS)
    schema = Spec.model_json_schema()
    assert schema["$defs"]["UncertainParameter"]["properties"]["name"]["enum"] == list(PARAMETER_NAMES)
    for d in UNCERTAIN_PARAMETERS.values():
        assert d.deviation == "rotate" or d.limit in LIMITS or d.deviation == "offset"
        if d.deviation == "offset":  # a tracked state's measurement: bounded by its half-width limits
            assert f"state.half_widths.{'position_m' if d.unit == 'm' else 'velocity_mps'}" in LIMITS


def test_the_step_cap_rule_is_the_integrators() -> None:
    from app.engine import integrate
    from app.spec.limits import MAX_STEPS_PER_RUN

    assert integrate._MAX_STEPS >= MAX_STEPS_PER_RUN


@pytest.mark.parametrize("path", ["capsule.mass_kg", "wind.speed_mps", "job.population"])
def test_the_json_schema_carries_the_limits(path: str) -> None:
    schema = Spec.model_json_schema()
    defs = schema["$defs"]
    section_name, field = path.split(".")
    model = {"capsule": "Capsule", "wind": "Wind", "job": "JobSettings"}[section_name]
    prop = defs[model]["properties"][field]
    text = str(prop)
    lim = LIMITS[path if path in LIMITS else f"{path}[]"]
    assert str(lim.low) in text and str(lim.high) in text and prop["description"]
