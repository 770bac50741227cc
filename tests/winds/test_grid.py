"""Gridded columns (ERA5/GFS NetCDF, GRIB2 through cfgrib) against the analytic fields the files were written from."""

from __future__ import annotations

import tracemalloc
from datetime import UTC, datetime
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest
import xarray as xr

from app.winds import ImportOptions, WindImportError, import_file
from app.winds.heights import geometric_from_geopotential_m

T0 = datetime(2020, 12, 16, tzinfo=UTC)


def _expected(make_data: ModuleType, lat: float, lon: float, hours: float) -> dict[str, np.ndarray]:
    u, v = make_data.analytic("u", lat, lon, hours), make_data.analytic("v", lat, lon, hours)
    return {
        "altitude": geometric_from_geopotential_m(make_data.analytic("gh", lat, lon, hours), lat),
        "speed": np.hypot(u, v),
        "direction": np.degrees(np.arctan2(-u, -v)) % 360.0,
        "t": make_data.analytic("t", lat, lon, hours),
    }


def _check_column(result: dict[str, Any], expected: dict[str, np.ndarray], keep: slice = slice(None)) -> None:
    wind = result["wind"]
    assert wind["altitudes_m"] == pytest.approx(expected["altitude"][keep], abs=0.05)
    assert wind["speed_mps"] == pytest.approx(expected["speed"][keep], abs=2e-3)
    assert wind["direction_from_deg"] == pytest.approx(expected["direction"][keep], abs=0.02)
    atm = result["atmosphere"]
    z = np.array(atm["altitudes_m"])
    at_levels = [int(np.argmin(np.abs(z - a))) for a in expected["altitude"][keep]]
    assert np.array(atm["temperature_k"])[at_levels] == pytest.approx(expected["t"][keep], abs=2e-3)


def _era5(data_dir: Path, lat: float, lon: float, hour: int) -> dict[str, Any]:
    when = datetime(2020, 12, 16, hour, tzinfo=UTC)
    opts = ImportOptions(latitude_deg=lat, longitude_deg=lon, time_utc=when)
    return import_file(data_dir / "era5_pressure_levels.nc", opts).to_dict()


# Inside a cell between the two times; and the grid's last row and column at a file time (weights 1).
@pytest.mark.parametrize(("lat", "lon", "hour"), [(42.1, 111.6, 14), (41.5, 112.0, 18)])
def test_era5_column_is_bilinear_in_space_and_linear_in_time(
    data_dir: Path, make_data: ModuleType, lat: float, lon: float, hour: int
) -> None:
    _check_column(_era5(data_dir, lat, lon, hour), _expected(make_data, lat, lon, float(hour)))


def test_era5_provenance(data_dir: Path) -> None:
    result = _era5(data_dir, 42.1, 111.6, 14)
    prov = result["provenance"]
    assert prov["time_utc"] == "2020-12-16T14:00:00Z"
    assert prov["location"] == {"latitude_deg": 42.1, "longitude_deg": 111.6}
    assert prov["heights"]["in_file"].startswith("z: geopotential")
    assert any("bilinear" in s for s in prov["interpolated"]) and any("weight 0.333" in s for s in prov["interpolated"])
    assert prov["density"]["vapour_pressure_from"] == ["specific humidity"]  # q before ERA5's ice-aware r
    # Two times within 6 h: a spread, said to be over times, not an ensemble.
    assert "not an ensemble" in prov["spread"]["from"]
    assert {u["name"] for u in result["suggested_uncertainty"]} == {"wind_direction_deg", "wind_speed_pct"}


def test_levels_under_the_ground_are_dropped(data_dir: Path, make_data: ModuleType) -> None:
    when = datetime(2020, 12, 16, 12, tzinfo=UTC)
    opts = ImportOptions(latitude_deg=42.0, longitude_deg=111.5, time_utc=when, ground_m=1000.0)
    result = import_file(data_dir / "era5_pressure_levels.nc", opts).to_dict()
    _check_column(result, _expected(make_data, 42.0, 111.5, 12.0), slice(2, None))
    dropped = next(d for d in result["provenance"]["dropped"] if "below the surface" in d["reason"])
    assert dropped["levels"] == ["1000 hPa", "925 hPa"]


def test_grib2_through_cfgrib(data_dir: Path, make_data: ModuleType) -> None:
    # Steps 0 and 6 h from 12Z: valid 12Z and 18Z; 15Z is half way.
    when = datetime(2020, 12, 16, 15, tzinfo=UTC)
    path = data_dir / "gfs_pressure_levels.grib2"
    result = import_file(path, ImportOptions(latitude_deg=42.3, longitude_deg=111.9, time_utc=when)).to_dict()
    _check_column(result, _expected(make_data, 42.3, 111.9, 15.0))
    prov = result["provenance"]
    assert prov["format"] == "grib" and prov["dataset"]["engine"] == "cfgrib"
    assert prov["heights"]["in_file"] == "gh: geopotential height (gpm)"
    assert prov["density"]["vapour_pressure_from"] == ["relative humidity"]
    assert not list(path.parent.glob("*.idx"))  # cfgrib wrote no index beside the data


def test_ensemble_spread_recovers_the_members_rotations_and_scales(data_dir: Path) -> None:
    path = data_dir / "ensemble_members.nc"
    with xr.open_dataset(path) as ds:
        rotations, scales = np.asarray(ds.attrs["rotations_deg"]), np.asarray(ds.attrs["scales"])
        u = ds["u"].isel(valid_time=0).interp(latitude=42.2, longitude=111.7).values
        v = ds["v"].isel(valid_time=0).interp(latitude=42.2, longitude=111.7).values
    result = import_file(path, ImportOptions(latitude_deg=42.2, longitude_deg=111.7)).to_dict()
    half = {s["name"]: s["half_width"] for s in result["suggested_uncertainty"]}
    # The rule: 3 sample standard deviations of the fitted rotations (deg) and relative scales (%).
    assert half["wind_direction_deg"] == pytest.approx(3.0 * np.std(rotations, ddof=1), abs=0.02)
    assert half["wind_speed_pct"] == pytest.approx(300.0 * np.std(scales, ddof=1) / np.mean(scales), abs=0.02)
    spread = result["provenance"]["spread"]
    assert spread["members"] == 5 and spread["residual_rms_mps"] < 0.01
    assert np.diff(spread["rotation_deg"]) == pytest.approx(np.diff(rotations), abs=0.01)
    # The column used is the members' mean wind (by components).
    assert result["wind"]["speed_mps"] == pytest.approx(np.hypot(u.mean(axis=0), v.mean(axis=0)), abs=2e-3)


def _gfs_like(path: Path, make_data: ModuleType, lons: np.ndarray | None = None) -> None:
    """GFS as converted to NetCDF: `isobaric` in Pa, `lat`/`lon`, `time`, short names, no standard names."""
    lats = np.array([41.0, 42.0, 43.0])
    lons = np.array([111.0, 112.0]) if lons is None else lons
    hours = np.array([0.0, 3.0, 6.0])
    times = np.datetime64("2020-12-16T00:00", "ns") + (hours * 3600e9).astype("timedelta64[ns]")
    names = {"u": "UGRD", "v": "VGRD", "t": "TMP", "gh": "HGT"}
    data = {}
    for key, name in names.items():
        values = np.empty((hours.size, make_data.LEVELS_HPA.size, lats.size, lons.size), dtype=np.float32)
        for k, h in enumerate(hours):
            for i, la in enumerate(lats):
                for j, lo in enumerate(lons):
                    values[k, :, i, j] = make_data.analytic(key, la, lo, h)
        data[name] = (("time", "isobaric", "lat", "lon"), values, {"units": {"gh": "gpm"}.get(key, "")})
    ds = xr.Dataset(
        data,
        coords={
            "time": times,
            "isobaric": ("isobaric", make_data.LEVELS_HPA * 100.0, {"units": "Pa"}),
            "lat": lats,
            "lon": lons,
        },
    )
    ds.to_netcdf(path)


def test_gfs_names_pascal_levels_and_time_dimension(tmp_path: Path, make_data: ModuleType) -> None:
    path = tmp_path / "gfs.nc"
    _gfs_like(path, make_data)
    when = datetime(2020, 12, 16, 4, 30, tzinfo=UTC)
    result = import_file(path, ImportOptions(latitude_deg=42.5, longitude_deg=111.25, time_utc=when)).to_dict()
    _check_column(result, _expected(make_data, 42.5, 111.25, 4.5))
    assert result["provenance"]["columns_used"] == ["UGRD (?)", "VGRD (?)", "HGT (gpm)", "TMP (?)"]


def test_longitude_across_the_seam_of_a_global_grid(tmp_path: Path) -> None:
    lons = np.arange(0.0, 360.0, 2.5)
    u = np.zeros((2, 1, lons.size), dtype=np.float32)
    u[:, :, lons == 357.5] = 10.0
    u[:, :, lons == 0.0] = 20.0
    ds = xr.Dataset(
        {
            "u": (("level", "latitude", "longitude"), u[:, :1, :].repeat(2, axis=1)),
            "v": (("level", "latitude", "longitude"), np.zeros((2, 2, lons.size), dtype=np.float32)),
            "z": (
                ("level", "latitude", "longitude"),
                np.array([1000.0, 9000.0])[:, None, None] * np.ones((2, 2, lons.size)) * 9.80665,
            ),
        },
        coords={"level": ("level", [900.0, 300.0], {"units": "hPa"}), "latitude": [1.0, -1.0], "longitude": lons},
    )
    path = tmp_path / "global.nc"
    ds.to_netcdf(path)
    for lon, speed in ((-1.25, 15.0), (358.75, 15.0), (1.25, 10.0), (356.25, 5.0)):
        r = import_file(path, ImportOptions(latitude_deg=0.0, longitude_deg=lon, time_utc=T0)).to_dict()
        assert r["wind"]["speed_mps"] == pytest.approx([speed, speed], abs=1e-4), lon


def test_the_column_is_read_without_loading_the_file(tmp_path: Path, make_data: ModuleType) -> None:
    """A 40 MB file: the import allocates well under a megabyte of arrays (tracemalloc sees numpy's)."""
    lats, lons = np.linspace(90.0, -90.0, 91), np.arange(0.0, 360.0, 2.0)
    shape = (16, 10, lats.size, lons.size)
    rng = np.random.default_rng(1)
    fields = {name: rng.normal(10.0, 3.0, shape).astype(np.float32) for name in ("u", "v")}
    fields["gh"] = np.broadcast_to(np.linspace(100.0, 16_000.0, 10)[None, :, None, None], shape).astype(np.float32)
    times = np.datetime64("2020-12-16T00:00", "ns") + np.arange(16) * np.timedelta64(3, "h")
    ds = xr.Dataset(
        {
            k: (("time", "level", "latitude", "longitude"), v, {"units": "gpm"} if k == "gh" else {})
            for k, v in fields.items()
        },
        coords={
            "time": times,
            "level": ("level", np.linspace(1000.0, 100.0, 10), {"units": "hPa"}),
            "latitude": lats,
            "longitude": lons,
        },
    )
    path = tmp_path / "big.nc"
    ds.to_netcdf(path, encoding={k: {"chunksizes": (1, 10, 46, 90)} for k in fields})
    del ds, fields
    size = path.stat().st_size
    assert size > 30e6
    opts = ImportOptions(latitude_deg=42.1, longitude_deg=111.6, time_utc=datetime(2020, 12, 16, 13, tzinfo=UTC))
    import_file(path, opts)  # imports and opens the libraries once
    tracemalloc.start()
    result = import_file(path, opts).to_dict()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert len(result["wind"]["altitudes_m"]) == 10
    assert peak < size / 40, f"peak {peak / 1e6:.1f} MB for a {size / 1e6:.0f} MB file"


def test_grid_errors_name_the_variable(data_dir: Path, tmp_path: Path, make_data: ModuleType) -> None:
    era5 = data_dir / "era5_pressure_levels.nc"
    inside = datetime(2020, 12, 16, 13, tzinfo=UTC)
    cases: list[tuple[Path, ImportOptions, str, str]] = [
        (era5, ImportOptions(latitude_deg=50.0, longitude_deg=111.6, time_utc=inside), "variable latitude", "outside"),
        (era5, ImportOptions(latitude_deg=42.0, longitude_deg=100.0, time_utc=inside), "variable longitude", "outside"),
        (
            era5,
            ImportOptions(latitude_deg=42.0, longitude_deg=111.6, time_utc=T0),
            "variable time",
            "2020-12-16T00:00:00Z is outside",
        ),
        (era5, ImportOptions(latitude_deg=42.0, longitude_deg=111.6), "variable time", "pass --time"),
        (era5, ImportOptions(time_utc=inside), "variable latitude", "pass --lat and --lon"),
    ]
    no_u = tmp_path / "no_u.nc"
    with xr.open_dataset(era5) as ds:
        ds.drop_vars("u").load().to_netcdf(no_u)
    cases.append(
        (no_u, ImportOptions(latitude_deg=42.0, longitude_deg=111.6, time_utc=inside), "variable u", "not found")
    )
    truncated = tmp_path / "truncated.nc"
    truncated.write_bytes(era5.read_bytes()[:20_000])
    cases.append(
        (truncated, ImportOptions(latitude_deg=42.0, longitude_deg=111.6, time_utc=inside), "file", "cannot be opened")
    )
    for path, opts, where, words in cases:
        with pytest.raises(WindImportError) as err:
            import_file(path, opts)
        assert (err.value.source, err.value.where) == (path.name, where)
        assert words in err.value.message, err.value.message
