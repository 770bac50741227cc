"""`tubes wind import` end to end: the real CLI on the real files."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from app.cli import build_app

runner = CliRunner()


def test_import_prints_the_spec_objects(data_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "wind.json"
    res = runner.invoke(
        build_app(), ["wind", "import", str(data_dir / "uwyo_53068_2020121612.html"), "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    printed = json.loads(res.stdout)
    assert set(printed) == {"wind", "atmosphere", "provenance"}
    assert set(printed["wind"]) == {"altitudes_m", "speed_mps", "direction_from_deg"}
    assert printed["atmosphere"]["model"] == "profile"
    assert json.loads(out.read_text()) == printed


def test_the_case_gives_place_time_and_ground(data_dir: Path) -> None:
    res = runner.invoke(build_app(), ["wind", "import", str(data_dir / "uwyo_stops_at_500hpa.txt"), "--case", "ce5"])
    assert res.exit_code == 0, res.output
    prov = json.loads(res.stdout)["provenance"]
    # CE-5's deployment is at 11 km over Siziwang Banner, 175 km from Erenhot; its ground 1000 m.
    assert any("below the deployment at 11000 m" in w for w in prov["warnings"])
    assert 150.0 < prov["location"]["distance_from_data_km"] < 200.0


def test_grid_options_and_errors(data_dir: Path, tmp_path: Path) -> None:
    nc = str(data_dir / "era5_pressure_levels.nc")
    notes = tmp_path / "notes.txt"
    notes.write_text("Winds were light in the morning.\n")
    ok = runner.invoke(
        build_app(), ["wind", "import", nc, "--lat", "42.2", "--lon", "111.6", "--time", "2020-12-16T20:00+08:00"]
    )
    assert ok.exit_code == 0, ok.output
    assert json.loads(ok.stdout)["provenance"]["time_utc"] == "2020-12-16T12:00:00Z"
    for args, words in (
        ([nc], "era5_pressure_levels.nc: variable latitude: the grid has several points; pass --lat and --lon"),
        ([nc, "--lat", "42", "--lon", "111.6", "--time", "noon"], "--time: time 'noon'; expected ISO 8601"),
        ([nc, "--format", "bufr"], "format: 'bufr'; expected one of uwyo, csv, netcdf, grib"),
        ([str(notes)], "notes.txt: file: not a known format"),
        ([str(data_dir / "missing.txt")], "no such file"),
    ):
        res = runner.invoke(build_app(), ["wind", "import", *args])
        assert res.exit_code == 2, (args, res.output)
        assert words in res.stderr, res.stderr
        assert res.stdout == ""  # nothing half-imported is printed


def test_a_grib_file_that_crashes_eccodes_is_an_error_message(data_dir: Path, tmp_path: Path) -> None:
    import random

    from winds_mangle import mangle

    bad = tmp_path / "bad.grib2"
    bad.write_bytes(mangle((data_dir / "gfs_pressure_levels.grib2").read_bytes(), random.Random(18)))
    res = runner.invoke(build_app(), ["wind", "import", str(bad), "--lat", "42.1", "--lon", "111.6"])
    assert res.exit_code == 2
    assert "error: bad.grib2: file:" in res.stderr
