"""`tubes montecarlo` and `tubes sensitivity` on the built-in CE-5 case (small N)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from app.cli import build_app
from app.engine import load_case

runner = CliRunner()


def write_spec(tmp_path: Path, job: dict[str, object] | None = None, **case_changes: object) -> Path:
    spec = {**load_case("ce5").to_dict(), **case_changes}
    if job is not None:
        spec["job"] = job
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(spec))
    return path


def test_montecarlo_writes_json_geojson_png(tmp_path: Path) -> None:
    spec = write_spec(tmp_path, job={"seed": 4, "altitudes_m": [5000.0], "n": 40})
    out = tmp_path / "mc"
    result = runner.invoke(build_app(), ["montecarlo", str(spec), "--out", str(out)])
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "montecarlo.json").read_text())
    assert doc["n"] == 40 and doc["seed"] == 4  # taken from the spec's job
    assert doc["altitudes_m"] == [5000.0, load_case("ce5").ground_altitude_m]
    geo = json.loads((out / "montecarlo.geojson").read_text())
    assert geo["type"] == "FeatureCollection"
    assert {f["properties"]["kind"] for f in geo["features"]} >= {"montecarlo_cloud", "convex_hull", "ellipse"}
    assert (out / "montecarlo.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # -n on the command line wins over job.n; same seed, same cloud.
    again = runner.invoke(build_app(), ["montecarlo", str(spec), "-n", "40", "--out", str(tmp_path / "mc2")])
    assert again.exit_code == 0, again.output
    assert json.loads((tmp_path / "mc2" / "montecarlo.json").read_text()) == doc


def test_sensitivity_writes_sobol_json_and_png(tmp_path: Path) -> None:
    spec = write_spec(tmp_path, job={"seed": 1})
    out = tmp_path / "sobol"
    result = runner.invoke(build_app(), ["sensitivity", str(spec), "-n", "8", "-a", "5000", "--out", str(out)])
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "sobol.json").read_text())
    names = [p.name for p in load_case("ce5").uncertainty]
    assert doc["names"] == names and doc["n_base"] == 8 and doc["n_simulations"] == 8 * 12 + 1
    assert set(doc["selected"]) <= set(names)
    land = doc["outputs"]["landing_distance_m"]
    for key in ("S1", "S1_conf", "ST", "ST_conf"):
        assert len(land[key]) == len(names)
    assert "east_m@5000" in doc["outputs"] and "north_m@1000" in doc["outputs"]
    assert (out / "sobol.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "sobol_map.png").exists()


@pytest.mark.parametrize(
    ("args", "job", "field"),
    [
        (["sensitivity", "-n", "100"], None, "n"),
        (["sensitivity", "-n", "64"], {"budget": 100}, "n"),
        (["montecarlo", "-n", "500"], {"budget": 100}, "n"),
        (["montecarlo", "-n", "10"], {"parameters": ["wind_speed_pct", "luck"]}, "parameters[1]"),
        (["montecarlo", "-n", "10", "-a", "20000"], None, "altitudes_m[0]"),
        (["montecarlo", "-n", "10"], {"seed": "seven"}, "job.seed"),
    ],
)
def test_bad_input_exits_2_naming_the_field(
    tmp_path: Path, args: list[str], job: dict[str, object] | None, field: str
) -> None:
    spec = write_spec(tmp_path, job=job)
    result = runner.invoke(build_app(), [args[0], str(spec), *args[1:], "--out", str(tmp_path / "o")])
    assert result.exit_code == 2
    assert field in result.output
    assert not (tmp_path / "o").exists()


def test_negative_half_width_is_refused(tmp_path: Path) -> None:
    unc = load_case("ce5").to_dict()["uncertainty"]
    unc[2]["half_width"] = -1.0
    spec = write_spec(tmp_path, uncertainty=unc)
    result = runner.invoke(build_app(), ["montecarlo", str(spec), "-n", "10", "--out", str(tmp_path / "o")])
    assert result.exit_code == 2
    assert "uncertainty[2].half_width" in result.output
