"""`tubes tube SPEC` with a tracked state and zones: the same spec as the API, rings below the state."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from typer.testing import CliRunner

from app.cli import build_app
from app.engine import load_case, simulate
from app.engine.geo import enu_to_lonlat

SQUARE = [[111.50, 42.00], [111.80, 42.00], [111.80, 42.20], [111.50, 42.20], [111.50, 42.00]]


def tracked_spec(tmp_path: Path, **state: Any) -> Path:
    case = load_case("ce5")
    tr = simulate(case)
    i = int((tr.altitude_m > 5000.0).sum())
    lon, lat = enu_to_lonlat(case, tr.east_m[i], tr.north_m[i])
    spec = case.to_dict()
    spec["state"] = {
        "time_s": float(tr.time_s[i]),
        "latitude_deg": float(lat),
        "longitude_deg": float(lon),
        "altitude_m": float(tr.altitude_m[i]),
        "velocity_enu_mps": [float(tr.v_east_mps[i]), float(tr.v_north_mps[i]), float(tr.v_up_mps[i])],
        "stage": "main",
        "time_in_stage_s": float(tr.time_s[i]) - 20.0,
        "half_widths": {"position_m": 50.0, "velocity_mps": 1.0},
        **state,
    }
    spec["job"] = {
        "population": 10,
        "generations": 1,
        "n": 100,
        "zones": {
            "type": "FeatureCollection",
            "features": [
                {
                    "type": "Feature",
                    "properties": {"name": "area"},
                    "geometry": {"type": "Polygon", "coordinates": [SQUARE]},
                }
            ],
        },
    }
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(spec))
    return path


def test_tube_from_a_state_on_the_command_line(tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = CliRunner().invoke(build_app(), ["tube", str(tracked_spec(tmp_path)), "--out", str(out), "--workers", "1"])
    assert result.exit_code == 0, result.output
    fc = json.loads((out / "tube.geojson").read_text())
    rings = [f["properties"] for f in fc["features"] if f["properties"]["kind"] == "ring"]
    assert sorted(r["altitude_m"] for r in rings) == [1000.0, 3000.0]
    assert all(r["time_earliest_s"] <= r["time_nominal_s"] <= r["time_latest_s"] for r in rings)
    zone = next(f["properties"] for f in fc["features"] if f["properties"]["kind"] == "zone")
    assert zone["name"] == "area" and zone["reachable"] is True
    metrics = json.loads((out / "metrics.json").read_text())
    assert "state_east_m" in metrics["parameters"] and metrics["landing_window"]["time_nominal_s"] > 0


def test_a_bad_state_exits_2_naming_the_field(tmp_path: Path) -> None:
    result = CliRunner().invoke(
        build_app(), ["tube", str(tracked_spec(tmp_path, stage="reserve")), "--out", str(tmp_path / "o")]
    )
    assert result.exit_code == 2
    assert "state.stage" in result.output + (getattr(result, "stderr", "") or "")
