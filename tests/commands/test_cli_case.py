"""`tubes case`, `tubes simulate` and `tubes validate` end to end (real CLI, real files)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from typer.testing import CliRunner

from app.cli import build_app
from app.engine import load_case
from app.engine.atmosphere import G0_MPS2, standard_atmosphere

runner = CliRunner()


def test_case_prints_a_spec_that_loads_back(tmp_path: Path) -> None:
    res = runner.invoke(build_app(), ["case", "ce5"])
    assert res.exit_code == 0, res.output
    spec = json.loads(res.output)
    assert spec["capsule"]["mass_kg"] + spec["stages"][-1]["canopy_mass_kg"] == pytest.approx(310.0)
    assert load_case(spec) == load_case("ce5")


def test_simulate_writes_csv_and_geojson(tmp_path: Path) -> None:
    res = runner.invoke(build_app(), ["simulate", "ce5", "--altitudes", "9000,5000", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output)
    assert summary["status"] == "landed"
    assert [a["altitude_m"] for a in summary["at_altitudes"]] == [9000.0, 5000.0]
    with open(tmp_path / "trajectory.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert float(rows[-1]["altitude_m"]) <= 1000.0 + 1e-6 < float(rows[0]["altitude_m"])
    fc = json.loads((tmp_path / "trajectory.geojson").read_text())
    line = fc["features"][0]["geometry"]
    assert line["type"] == "LineString" and len(line["coordinates"][0]) == 3
    lon, lat = fc["features"][1]["geometry"]["coordinates"]
    assert lon == pytest.approx(summary["landing"]["lon_deg"], abs=1e-6) and 41 < lat < 43


def test_simulate_names_the_bad_field(tmp_path: Path) -> None:
    spec = load_case("ce5").to_dict()
    spec["capsule"]["mass_kg"] = -1
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(spec))
    res = runner.invoke(build_app(), ["simulate", str(p)])
    assert res.exit_code != 0 and "capsule.mass_kg" in res.output


def _quasi_steady_trace(path: Path, speed_factor: float) -> None:
    """A descent at the local terminal speed of the main canopy (calm air), from an independent ODE."""
    case = load_case("ce5")
    mass = case.capsule.mass_kg + case.stages[-1].canopy_mass_kg
    cds = case.stages[-1].drag_area_m2

    def v_term(h: float) -> float:
        return math.sqrt(2 * mass * G0_MPS2 / (float(standard_atmosphere(h)[2]) * cds))

    t = np.linspace(0.0, 150.0, 151)
    sol = solve_ivp(lambda _t, y: [-v_term(y[0])], (0, 150.0), [4000.0], t_eval=t, rtol=1e-10, atol=1e-8)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s", "altitude_m", "speed_mps"])
        for ti, hi in zip(t, sol.y[0], strict=True):
            w.writerow([ti, hi, speed_factor * v_term(hi)])


def _single_stage_calm_spec(tmp_path: Path) -> Path:
    spec = load_case("ce5").to_dict()
    main = spec["stages"][-1]
    main.update(trigger={"kind": "time", "value_s": 0.0}, reefed_drag_area_m2=main["drag_area_m2"],
                inflation_time_s=0.01, reefed_time_s=0.0, disreef_time_s=0.01)  # fmt: skip
    spec["stages"] = [main]
    spec["capsule"]["drag_area_m2"] = 0.0
    spec["wind"] = {"altitudes_m": [0.0], "speed_mps": [0.0], "direction_from_deg": [0.0]}
    spec["deployment"]["flight_path_angle_deg"] = 90.0
    p = tmp_path / "spec.json"
    p.write_text(json.dumps(spec))
    return p


def test_validate_reports_small_errors_on_a_consistent_trace_and_large_on_a_wrong_one(tmp_path: Path) -> None:
    spec = _single_stage_calm_spec(tmp_path)
    good = tmp_path / "good.csv"
    _quasi_steady_trace(good, 1.0)
    res = runner.invoke(build_app(), ["validate", str(good), "--case", str(spec), "--out", str(tmp_path / "g")])
    assert res.exit_code == 0, res.output
    m = json.loads(res.output)
    assert m["samples_compared"] == 151
    assert m["speed_rmse_relative"] < 0.01
    assert m["altitude_max_error_m"] < 5.0
    assert (tmp_path / "g" / "validation.png").stat().st_size > 10_000
    wrong = tmp_path / "wrong.csv"
    _quasi_steady_trace(wrong, 1.1)  # speeds 10 % off the physics
    m2 = json.loads(runner.invoke(build_app(), ["validate", str(wrong), "--case", str(spec)]).output)
    assert 0.07 < m2["speed_rmse_relative"] < 0.13


def test_validate_refuses_a_trace_without_speed(tmp_path: Path) -> None:
    p = tmp_path / "t.csv"
    p.write_text("time_s,altitude_m\n0,1000\n1,990\n2,980\n")
    res = runner.invoke(build_app(), ["validate", str(p)])
    assert res.exit_code != 0 and "trace.speed_mps" in res.output
