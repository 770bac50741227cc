"""The day's inputs end to end: a sounding into a spec (CLI `--wind`, the API), and every result of
every kind carrying its provenance and, with `deployment.utc`, its crossing times in UTC."""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
from collections.abc import Iterator
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from typer.testing import CliRunner

from app.cli import build_app
from app.engine import load_case
from app.preflight import resolve
from app.spec import Spec
from app.winds import ImportOptions, import_file
from worker.runners import run_local

KEY = "winds-test-key"
AUTH = {"Authorization": f"Bearer {KEY}"}
SOUNDING = "uwyo_53068_2020121612.html"
UTC = "2020-12-16T17:30:00Z"
runner = CliRunner()


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def day_spec(data_dir: Path, **job: Any) -> dict[str, Any]:
    """CE-5 with the day's sounding (as `tubes wind import --case ce5` prints it) and a deployment time."""
    d = copy.deepcopy(load_case("ce5").to_dict())
    imported = import_file(
        data_dir / SOUNDING, ImportOptions(ground_m=d["ground_altitude_m"], deployment_altitude_m=11_000.0)
    ).to_dict()
    d["wind"] = {**imported["wind"], "provenance": imported["provenance"]}
    d["atmosphere"] = {**imported["atmosphere"], "provenance": imported["provenance"]}
    d["deployment"]["utc"] = UTC
    if job:
        d["job"] = job
    return d


def seconds_after(text: str) -> float:
    start = datetime.fromisoformat(UTC.replace("Z", "+00:00"))
    return (datetime.fromisoformat(text.replace("Z", "+00:00")) - start) / timedelta(seconds=1)


def check_day(doc: dict[str, Any], digest: str) -> None:
    prov = doc["provenance"]
    assert prov["wind"]["sha256"] == digest and prov["atmosphere"]["sha256"] == digest
    assert prov["wind"]["format"] == "uwyo" and prov["atmosphere"]["extrapolated"]
    assert doc["deployment_utc"] == "2020-12-16T17:30:00.000Z"


def test_a_simulate_result_has_its_track_and_landing_in_utc(data_dir: Path) -> None:
    job = resolve("simulate", Spec.model_validate(day_spec(data_dir)))
    out = run_local(job, lambda f, s: None)
    check_day(out.result["properties"], sha256(data_dir / SOUNDING))
    check_day(out.summary, sha256(data_dir / SOUNDING))
    kinds = {f["properties"]["kind"]: f for f in out.result["features"]}
    track = kinds["nominal"]
    times = track["properties"]["times_s"]
    assert len(times) == len(track["geometry"]["coordinates"]) and times[0] == 0.0
    assert all(b >= a for a, b in itertools.pairwise(times)) and times[-1] > 60.0
    assert [round(seconds_after(t), 3) for t in track["properties"]["times_utc"]] == pytest.approx(times, abs=1e-3)
    landing = kinds["landing"]["properties"]
    assert seconds_after(landing["time_utc"]) == pytest.approx(landing["time_s"], abs=1e-3)
    assert 0.0 <= times[-1] - landing["time_s"] < 1.0  # the last step ends just below the ground
    assert out.summary["landing"]["time_utc"] == landing["time_utc"]
    # The KML/CZML descriptions say it too.
    from app.export.features import describe

    assert ("Time (UTC)", landing["time_utc"]) in describe(kinds["landing"])


def test_monte_carlo_and_sensitivity_results_carry_the_day(data_dir: Path) -> None:
    digest = sha256(data_dir / SOUNDING)
    mc = run_local(
        resolve("montecarlo", Spec.model_validate(day_spec(data_dir, n=24, seed=3, altitudes_m=[5000, 1000]))),
        lambda f, s: None,
    )
    check_day(mc.result["properties"], digest)
    check_day(mc.summary, digest)
    nominal = [f["properties"] for f in mc.result["features"] if f["properties"]["kind"] == "nominal"]
    clouds = [f["properties"] for f in mc.result["features"] if f["properties"]["kind"] == "montecarlo_cloud"]
    assert [p["altitude_m"] for p in nominal] == [5000, 1000]
    for p in nominal:
        assert p["time_s"] > 0 and seconds_after(p["time_utc"]) == pytest.approx(p["time_s"], abs=1e-3)
    high, ground = clouds
    assert 0 < high["time_earliest_s"] <= high["time_latest_s"] < ground["time_earliest_s"] <= ground["time_latest_s"]
    assert seconds_after(ground["time_latest_utc"]) == pytest.approx(ground["time_latest_s"], abs=1e-3)
    sobol = run_local(
        resolve("sensitivity", Spec.model_validate(day_spec(data_dir, n=2, seed=1, altitudes_m=[1000]))),
        lambda f, s: None,
    )
    check_day(sobol.result["properties"], digest)
    check_day(sobol.summary, digest)


def write(tmp_path: Path, spec: dict[str, Any]) -> Path:
    p = tmp_path / "spec.json"
    p.write_text(json.dumps(spec))
    return p


def test_the_cli_takes_the_days_file_with_wind(data_dir: Path, tmp_path: Path) -> None:
    """`tubes simulate|tube SPEC --wind FILE`: the file's wind and atmosphere replace the spec's."""
    ce5 = load_case("ce5").to_dict()
    spec = write(tmp_path, {**ce5, "deployment": {**ce5["deployment"], "utc": UTC}})
    res = runner.invoke(build_app(), ["simulate", str(spec), "--wind", str(data_dir / SOUNDING)])
    assert res.exit_code == 0, res.output
    printed = json.loads(res.stdout)
    check_day(printed, sha256(data_dir / SOUNDING))
    assert seconds_after(printed["landing"]["time_utc"]) == pytest.approx(printed["landing"]["time_s"], abs=1e-3)
    plain = json.loads(runner.invoke(build_app(), ["simulate", str(spec)]).stdout)
    assert plain["landing"]["east_m"] != pytest.approx(printed["landing"]["east_m"], abs=50.0), "the day's wind flew"

    tube_spec = write(tmp_path, {**ce5, "job": {"altitudes_m": [3000], "population": 10, "generations": 1, "n": 8}})
    out = tmp_path / "tube"
    res = runner.invoke(
        build_app(), ["tube", str(tube_spec), "--wind", str(data_dir / SOUNDING), "--out", str(out), "--workers", "1"]
    )
    assert res.exit_code == 0, res.output
    digest = sha256(data_dir / SOUNDING)
    for doc in (
        json.loads((out / "tube.geojson").read_text())["properties"],
        json.loads((out / "metrics.json").read_text()),
    ):
        assert doc["provenance"]["wind"]["sha256"] == digest and doc["provenance"]["atmosphere"]["sha256"] == digest
        assert "deployment_utc" not in doc  # this spec gives no time


def test_a_file_the_importer_refuses_is_named_at_wind(data_dir: Path, tmp_path: Path) -> None:
    notes = tmp_path / "notes.txt"
    notes.write_text("Winds were light in the morning.\n")
    res = runner.invoke(build_app(), ["simulate", "ce5", "--wind", str(notes)])
    assert res.exit_code == 2
    assert "error in --wind:" in res.output and "notes.txt" in res.output
    res = runner.invoke(build_app(), ["montecarlo", "ce5", "-o", str(tmp_path), "--wind", str(tmp_path / "none.txt")])
    assert res.exit_code == 2 and "error in --wind:" in res.output


@pytest.fixture()
def client(tmp_path: Path) -> Iterator[TestClient]:
    from app.api.main import create_app
    from app.config import get_settings

    settings = get_settings(
        data_dir=tmp_path / "var",
        database_url=f"sqlite:///{tmp_path / 'tubes.sqlite'}",
        redis_url=None,
        api_keys=[KEY],
        sweep_interval_s=0,
    )
    with TestClient(create_app(settings), raise_server_exceptions=False) as c:
        yield c


def test_the_api_takes_an_imported_profile_and_names_a_bad_item(client: TestClient, data_dir: Path) -> None:
    spec = day_spec(data_dir)
    est = client.post("/api/v1/jobs/estimate", json={"kind": "simulate", "spec": spec}, headers=AUTH)
    assert est.status_code == 200, est.text
    bad = copy.deepcopy(spec)
    bad["atmosphere"]["density_kg_m3"][3] = -1.0
    bad["deployment"]["utc"] = "2020-12-16T17:30:00"
    res = client.post("/api/v1/jobs", json={"kind": "simulate", "spec": bad}, headers=AUTH)
    assert res.status_code == 422, res.text
    locs = {tuple(d["loc"]): d["msg"] for d in res.json()["detail"]}
    assert ("body", "spec", "atmosphere", "density_kg_m3", 3) in locs, locs
    assert "kg/m3" in locs[("body", "spec", "atmosphere", "density_kg_m3", 3)]
    assert "no zone" in locs[("body", "spec", "deployment", "utc")]
    assert client.get("/api/v1/jobs").json()["count"] == 0
