"""What every command does with SPEC: the API's paths in its errors, the schema, the dry run."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from app.cli import build_app
from app.engine import load_case
from app.spec import Spec

runner = CliRunner()


def write(tmp_path: Path, spec: dict[str, Any]) -> Path:
    p = tmp_path / "spec.json"
    p.write_text(json.dumps(spec))
    return p


def test_every_problem_is_named_by_the_apis_path_without_body(tmp_path: Path) -> None:
    spec = load_case("ce5").to_dict()
    spec["wind"]["foo"] = 1
    spec["capsule"]["mass_kg"] = 1e-320
    spec["job"] = {"n": 0}
    res = runner.invoke(build_app(), ["montecarlo", str(write(tmp_path, spec)), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    for path in ("spec.wind.foo", "spec.capsule.mass_kg"):
        assert f"error in {path}:" in res.output, res.output
    assert "[1, 20000] kg" in res.output
    # Once the case is valid, the job's own rule (Monte Carlo needs a run) is named the same way.
    ok = load_case("ce5").to_dict()
    res = runner.invoke(build_app(), ["montecarlo", str(write(tmp_path, {**ok, "job": {"n": 0}})), "-o", "x"])
    assert res.exit_code == 2 and "error in spec.job.n:" in res.output and "[1, 10000000] runs" in res.output


def test_schema_is_the_spec_models_json_schema() -> None:
    res = runner.invoke(build_app(), ["case", "--schema"])
    assert res.exit_code == 0, res.output
    schema = json.loads(res.output)
    assert schema == Spec.model_json_schema(by_alias=True)
    assert {"capsule", "stages", "wind", "job", "spec_version"} <= set(schema["properties"])


@pytest.mark.parametrize(
    ("command", "args", "simulations"),
    [
        ("montecarlo", ["-n", "300"], 301),
        ("sensitivity", ["-n", "32"], 32 * 12 + 1),
        ("tube", ["--altitudes", "3000", "--budget", "5000"], None),
    ],
)
def test_dry_run_prints_the_resolved_job_and_its_cost_and_writes_nothing(
    tmp_path: Path, command: str, args: list[str], simulations: int | None
) -> None:
    out = tmp_path / "out"
    res = runner.invoke(build_app(), [command, "ce5", "--out", str(out), *args, "--dry-run"])
    assert res.exit_code == 0, res.output
    est = json.loads(res.output[res.output.index("{") :])
    assert est["kind"] == command and est["settings"]["kind"] == command
    if simulations is not None:
        assert est["simulations"] == simulations
    else:
        assert est["simulations"] <= est["budget"] == 5000 and est["settings"]["altitudes_m"] == [3000.0]
    assert est["estimated_s"] > 0 and est["rate_descents_per_s"] > 0
    assert not out.exists()
