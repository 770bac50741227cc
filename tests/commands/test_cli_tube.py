"""`tubes tube SPEC --out DIR`: files, their contract, the budget, bad input naming the field."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from app.cli import build_app
from app.engine import load_case

# A tiny job: 16 subproblems x 10 x 2 evaluations, 100 Monte Carlo runs, one process.
SMALL_JOB = {"population": 10, "generations": 1, "n": 100}


def _spec(tmp_path: Path, job: dict[str, Any]) -> Path:
    spec = {**load_case("ce5").to_dict(), "job": job}
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(spec))
    return path


def _run(*args: str) -> Any:
    return CliRunner().invoke(build_app(), ["tube", *args])


def _text(result: Any) -> str:
    return result.output + (getattr(result, "stderr", "") or "")


@pytest.fixture(scope="module")
def small_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("tube")
    out = tmp / "out"
    result = _run(str(_spec(tmp, SMALL_JOB)), "--out", str(out), "--altitudes", "9000,3000", "--workers", "1")
    assert result.exit_code == 0, _text(result)
    return out


def test_writes_every_file(small_run: Path) -> None:
    for name in ("tube.geojson", "rings.csv", "metrics.json", "tube.html", "tube_3d.png", "ring_9000m.png",
                 "ring_3000m.png"):  # fmt: skip
        assert (small_run / name).stat().st_size > 0, name
    assert (small_run / "tube_3d.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_metrics_contract(small_run: Path) -> None:
    m = json.loads((small_run / "metrics.json").read_text())
    assert isinstance(m["simulations"], int)
    assert m["method"] == "moead" and m["settings"]["method"] == "moead"
    geojson = json.loads((small_run / "tube.geojson").read_text())
    assert (geojson["properties"]["kind"], geojson["properties"]["method"]) == ("tube", "moead")
    # 2 nominal runs, 16 x 10 x 2 optimiser evaluations at most, 100 Monte Carlo runs + their nominal.
    assert 100 < m["simulations"] <= 2 + 16 * 10 * 2 + 101
    assert [a["altitude_m"] for a in m["altitudes"]] == [9000.0, 3000.0]
    for a in m["altitudes"]:
        assert a["ring_area_m2"] > 0
        assert 0.0 <= a["mc_inside_share"] <= 1.0
        assert a["area_over_mc_hull"] > 0


def test_geojson_and_csv_agree(small_run: Path) -> None:
    fc = json.loads((small_run / "tube.geojson").read_text())
    rings = [f for f in fc["features"] if f["properties"]["kind"] == "ring"]
    assert len(rings) == 2
    counts = {len(f["geometry"]["coordinates"][0]) for f in rings}
    assert counts == {361}
    lines = (small_run / "rings.csv").read_text().strip().splitlines()
    assert lines[0].startswith("altitude_m,angle_deg,east_m,north_m,lon_deg,lat_deg")
    assert len(lines) == 1 + 2 * 360
    first = lines[1].split(",")
    lon, lat = rings[0]["geometry"]["coordinates"][0][0]
    assert float(first[0]) == 9000.0
    assert (float(first[4]), float(first[5])) == pytest.approx((lon, lat), abs=1e-6)
    # CE-5 lies at about 111.5 E, 42 N: a swapped [lat, lon] would fail here.
    coords = np.array(rings[0]["geometry"]["coordinates"][0])
    assert np.all((coords[:, 0] > 110) & (coords[:, 0] < 113) & (coords[:, 1] > 41) & (coords[:, 1] < 43))


def test_map_is_offline(small_run: Path) -> None:
    html = (small_run / "tube.html").read_text()
    assert not re.search(r"<(script|link)\b[^>]*(src|href)\s*=\s*[\"']?(https?:)?//", html, re.I)
    assert "L.map" in html or "L.Map" in html


def test_budget_is_kept_and_reported(tmp_path: Path) -> None:
    out = tmp_path / "out"
    job = {"n": 100, "altitudes_m": [9000, 3000], "method": "moead"}
    result = _run(str(_spec(tmp_path, job)), "--out", str(out), "--budget", "1200", "--workers", "1")
    assert result.exit_code == 0, _text(result)
    m = json.loads((out / "metrics.json").read_text())
    assert m["budget"] == 1200
    assert m["simulations"] <= 1200
    assert m["budget_note"]
    assert m["population"] * (m["generations"] + 1) * 16 <= 1200


@pytest.mark.parametrize(
    ("job", "args", "field"),
    [
        (SMALL_JOB, ["--altitudes", "9000,12000"], "job.altitudes_m[1]"),
        (SMALL_JOB, ["--altitudes", "9000,abc"], "--altitudes"),
        ({**SMALL_JOB, "parameters": ["wind_speed_pct", "nope"]}, [], "job.parameters[1]"),
        ({**SMALL_JOB, "parameters": []}, [], "job.parameters"),
        ({**SMALL_JOB, "population": 3}, [], "job.population"),
        ({**SMALL_JOB, "generations": 100000}, [], "job.generations"),
        (SMALL_JOB, ["--budget", "10"], "job.budget"),
    ],
)
def test_bad_input_names_the_field(tmp_path: Path, job: dict[str, Any], args: list[str], field: str) -> None:
    result = _run(str(_spec(tmp_path, job)), "--out", str(tmp_path / "out"), *args)
    assert result.exit_code == 2
    assert field in _text(result)
    assert not (tmp_path / "out" / "metrics.json").exists()


def test_the_default_run_is_the_default_budget_not_the_papers(tmp_path: Path) -> None:
    from app.spec import DEFAULT_FACES_BUDGET, DEFAULT_TUBE_BUDGET

    result = _run("ce5", "--out", str(tmp_path / "out"), "--dry-run")
    assert result.exit_code == 0, _text(result)
    est = json.loads(result.stdout)
    assert est["budget"] == DEFAULT_FACES_BUDGET and est["simulations"] <= DEFAULT_FACES_BUDGET
    assert est["method"] == "faces" and est["settings"]["budget_note"].startswith("default budget")
    moead = _run(str(_spec(tmp_path, {"method": "moead"})), "--out", str(tmp_path), "--dry-run")
    assert json.loads(moead.stdout)["budget"] == DEFAULT_TUBE_BUDGET
    paper = _run(str(_spec(tmp_path, {"population": 200, "generations": 100})), "--out", str(tmp_path), "--dry-run")
    assert paper.exit_code == 0, _text(paper)
    assert json.loads(paper.stdout)["settings"]["budget"] is None  # the paper's run, uncapped
