"""POST /api/v1/winds/import on the real app: raw body or multipart, a key needed, 422 naming the place."""

from __future__ import annotations

import json
import random
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from typer.testing import CliRunner
from winds_mangle import mangle

from app.cli import build_app

KEY = "winds-test-key"
AUTH = {"Authorization": f"Bearer {KEY}"}
URL = "/api/v1/winds/import"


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


def _cli(*args: str) -> dict[str, Any]:
    res = CliRunner().invoke(build_app(), ["wind", "import", *args])
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


def test_raw_body_returns_what_the_cli_prints(client: TestClient, data_dir: Path) -> None:
    path = data_dir / "uwyo_53068_2020121612.html"
    res = client.post(URL, content=path.read_bytes(), headers=AUTH, params={"filename": path.name})
    assert res.status_code == 200, res.text
    assert res.json() == _cli(str(path))


def test_multipart_grid_with_point_and_time(client: TestClient, data_dir: Path) -> None:
    path = data_dir / "era5_pressure_levels.nc"
    params = {"lat": 42.2, "lon": 111.6, "time": "2020-12-16T13:00:00Z", "ground_m": 1000.0}
    res = client.post(URL, files={"file": (path.name, path.read_bytes())}, params=params, headers=AUTH)
    assert res.status_code == 200, res.text
    body = res.json()
    cli = _cli(str(path), "--lat", "42.2", "--lon", "111.6", "--time", "2020-12-16T13:00:00Z", "--ground-m", "1000")
    assert body == cli
    assert body["provenance"]["file"] == path.name and body["suggested_uncertainty"]


def test_a_key_is_needed(client: TestClient, data_dir: Path) -> None:
    body = (data_dir / "profile_uv.csv").read_bytes()
    assert client.post(URL, content=body).status_code == 401
    assert client.post(URL, content=body, headers={"Authorization": "Bearer nope"}).status_code == 401


@pytest.mark.parametrize(
    ("body", "params", "loc", "words"),
    [
        (b"", {}, ["body"], "empty body"),
        (b"just some notes\n", {"filename": "notes.txt"}, ["body", "file"], "notes.txt: file: not a known format"),
        (
            b"# reference: ASL geometric\naltitude_m,speed_mps,direction_deg\n0,1,2\n5,x,2\n",
            {},
            ["body", "line 4, column speed_mps"],
            "not a number",
        ),
        (b"x", {"format": "bufr"}, ["query", "format"], "expected one of"),
        (b"x", {"time": "noon"}, ["query", "time"], "ISO 8601"),
        (b"x", {"lat": 91}, ["query", "lat"], "less than or equal"),
    ],
)
def test_bad_input_is_a_422_naming_the_place(
    client: TestClient, body: bytes, params: dict[str, Any], loc: list[str], words: str
) -> None:
    res = client.post(URL, content=body, params=params, headers=AUTH)
    assert res.status_code == 422, res.text
    detail = res.json()["detail"][0]
    assert detail["loc"] == loc
    assert words in detail["msg"]


def test_a_file_that_crashes_the_grib_library_is_a_422_and_the_server_lives_on(
    client: TestClient, data_dir: Path
) -> None:
    bad = mangle((data_dir / "gfs_pressure_levels.grib2").read_bytes(), random.Random(18))  # ecCodes aborts
    res = client.post(URL, content=bad, params={"lat": 42.1, "lon": 111.6, "filename": "bad.grib2"}, headers=AUTH)
    assert res.status_code == 422, res.text
    assert res.json()["detail"][0]["msg"].startswith("bad.grib2: file:")
    assert client.get("/api/v1/health").status_code in (200, 503)  # still serving


def test_grid_errors_over_http(client: TestClient, data_dir: Path) -> None:
    path = data_dir / "gfs_pressure_levels.grib2"
    res = client.post(
        URL, content=path.read_bytes(), params={"lat": 10, "lon": 111.6, "time": "2020-12-16T13:00Z"}, headers=AUTH
    )
    assert res.status_code == 422
    assert res.json()["detail"][0]["loc"] == ["body", "variable latitude"]
    multipart_without_file = client.post(URL, files={"other": ("a.txt", b"x")}, headers=AUTH)
    assert multipart_without_file.status_code == 422
    assert multipart_without_file.json()["detail"][0]["loc"] == ["body", "file"]


@pytest.mark.parametrize("mode", ["positive", "negative"])
def test_no_generated_request_is_a_server_error(client: TestClient, mode: str) -> None:
    import schemathesis
    from hypothesis import HealthCheck, given, settings
    from schemathesis import GenerationMode
    from schemathesis.checks import not_a_server_error

    operation = schemathesis.openapi.from_asgi("/openapi.json", client.app)[URL]["POST"]
    codes: list[int] = []

    @given(case=operation.as_strategy(generation_mode=GenerationMode(mode)))
    @settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck), database=None)
    def run(case: Any) -> None:
        for headers in (AUTH, {}):
            codes.append(case.call_and_validate(headers=headers, checks=[not_a_server_error]).status_code)

    run()
    assert codes and max(codes) < 500
