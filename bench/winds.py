"""Benchmark of the wind importers: a sounding of N levels, and one column of a large NetCDF read lazily.

Prints one JSON object. Usage:

    python bench/winds.py                        # 100-level sounding, 1 GB ERA5-layout file
    python bench/winds.py --levels 400 --repeat 50
    python bench/winds.py --grid-gb 0            # the sounding only

The grid file is written under var/bench_winds/ (never committed; kept between runs unless
--rewrite) in ERA5's layout on a 0.5 deg global grid: 37 pressure levels, u, v, t, z, q, r, one
time every 6 h until the file reaches --grid-gb, NetCDF-4 chunked (1, 37, 91, 180) as the Climate
Data Store delivers it. The column is read warm (the file is in the page cache after writing;
dropping the cache would slow every other process on a shared machine), so the figure is what the
importer itself costs. Its peak resident memory is compared with the file's size: the column read
is lazy when it is a small fraction.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from machine import cpu_model

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

LEVELS_HPA = np.array(
    [
        1000,
        975,
        950,
        925,
        900,
        875,
        850,
        825,
        800,
        775,
        750,
        700,
        650,
        600,
        550,
        500,
        450,
        400,
        350,
        300,
        250,
        225,
        200,
        175,
        150,
        125,
        100,
        70,
        50,
        30,
        20,
        10,
        7,
        5,
        3,
        2,
        1,
    ],
    dtype=np.float64,
)  # fmt: skip  (ERA5's 37 levels)


def sounding_text(levels: int) -> str:
    """A TEXT:LIST page of `levels` rows from 910 to 20 hPa (smooth, standard-like profile)."""
    p = np.geomspace(910.0, 20.0, levels)
    h_gp = 44_330.8 * (1.0 - (p / 1013.25) ** 0.190263)  # USSA76 troposphere, extended: fine for timing
    t = np.maximum(15.0 - 6.5e-3 * h_gp, -56.5) - 20.0
    td = t - 5.0 - 10.0 * (h_gp / 10_000.0)
    d = (270.0 + 30.0 * np.cos(h_gp / 4000.0)) % 360.0
    s = 5.0 + 80.0 * np.exp(-(((h_gp - 10_000.0) / 4000.0) ** 2))
    rows = [
        f"{pp:7.1f}{round(hh):7d}{tt:7.1f}{dd:7.1f}{50:7d}{1.0:7.2f}{round(dr):7d}{round(ss):7d}{300.0:7.1f}{301.0:7.1f}{300.5:7.1f}"
        for pp, hh, tt, dd, dr, ss in zip(p, h_gp + 966.0, t, td, d, s, strict=True)
    ]
    return (
        "<HTML>\n<H2>53068 ZBER Erenhot Observations at 12Z 16 Dec 2020</H2>\n<PRE>\n" + "-" * 77 + "\n"
        "   PRES   HGHT   TEMP   DWPT   RELH   MIXR   DRCT   SKNT   THTA   THTE   THTV\n"
        "    hPa     m      C      C      %    g/kg    deg   knot     K      K      K \n"
        + "-" * 77
        + "\n"
        + "\n".join(rows)
        + "\n</PRE><H3>Station information and sounding indices</H3><PRE>\n"
        "                           Observation time: 201216/1200\n"
        "                           Station latitude: 43.65\n"
        "                          Station longitude: 112.00\n"
        "                          Station elevation: 966.0\n</PRE>\n"
    )


def bench_sounding(levels: int, repeat: int) -> dict[str, object]:
    from app.winds import import_bytes

    data = sounding_text(levels).encode()
    import_bytes(data, "bench.html")  # first call: imports, numba-compiled USSA76 loaded from cache
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = import_bytes(data, "bench.html").to_dict()
        times.append(time.perf_counter() - t0)
    return {
        "levels": levels,
        "bytes": len(data),
        "wind_levels": len(out["wind"]["altitudes_m"]),
        "atmosphere_rows": len(out["atmosphere"]["altitudes_m"]),
        "repeat": repeat,
        "median_ms": round(1e3 * statistics.median(times), 3),
        "min_ms": round(1e3 * min(times), 3),
        "budget_ms": 50.0,
    }


def write_grid(path: Path, target_bytes: float) -> dict[str, object]:
    import netCDF4

    lat = np.linspace(90.0, -90.0, 361)
    lon = np.arange(0.0, 360.0, 0.5)
    names = {
        "z": ("geopotential", "m**2 s**-2"),
        "t": ("air_temperature", "K"),
        "q": ("specific_humidity", "kg kg**-1"),
        "r": ("relative_humidity", "%"),
        "u": ("eastward_wind", "m s**-1"),
        "v": ("northward_wind", "m s**-1"),
    }
    per_time = len(names) * LEVELS_HPA.size * lat.size * lon.size * 4
    n_times = max(2, math.ceil(target_bytes / per_time))
    h = 44_330.8 * (1.0 - (LEVELS_HPA / 1013.25) ** 0.190263)
    base = {
        "z": 9.80665 * h,
        "t": np.maximum(288.15 - 6.5e-3 * h, 216.65),
        "q": 5e-3 * np.exp(-h / 2500.0),
        "r": np.full(h.size, 60.0),
        "u": 10.0 + 30.0 * np.exp(-(((h - 10_000.0) / 4000.0) ** 2)),
        "v": np.full(h.size, -3.0),
    }
    t0 = time.perf_counter()
    path.parent.mkdir(parents=True, exist_ok=True)
    with netCDF4.Dataset(path, "w", format="NETCDF4") as nc:
        nc.createDimension("valid_time", n_times)
        nc.createDimension("pressure_level", LEVELS_HPA.size)
        nc.createDimension("latitude", lat.size)
        nc.createDimension("longitude", lon.size)
        vt = nc.createVariable("valid_time", "i8", ("valid_time",))
        vt.units = "seconds since 1970-01-01"
        vt.calendar = "proleptic_gregorian"
        start = int(datetime(2020, 12, 16, tzinfo=UTC).timestamp())
        vt[:] = start + 6 * 3600 * np.arange(n_times)
        pl = nc.createVariable("pressure_level", "f8", ("pressure_level",))
        pl.units = "hPa"
        pl[:] = LEVELS_HPA
        nc.createVariable("latitude", "f8", ("latitude",))[:] = lat
        nc["latitude"].units = "degrees_north"
        nc.createVariable("longitude", "f8", ("longitude",))[:] = lon
        nc["longitude"].units = "degrees_east"
        dims = ("valid_time", "pressure_level", "latitude", "longitude")
        rng = np.random.default_rng(0)
        for name, (std, units) in names.items():
            var = nc.createVariable(name, "f4", dims, chunksizes=(1, LEVELS_HPA.size, 91, 180))
            var.standard_name = std
            var.units = units
            for k in range(n_times):
                # The level's base value, a gentle latitude term, and noise: no two columns alike.
                noise = rng.standard_normal((lat.size, lon.size), dtype=np.float32)
                field = base[name][:, None, None] * (1.0 + 0.01 * np.cos(np.radians(lat))[None, :, None])
                var[k] = (field + 0.01 * np.abs(base[name]).mean() * noise[None]).astype(np.float32)
    return {"times": n_times, "write_s": round(time.perf_counter() - t0, 1)}


_READER = r"""
import json, resource, statistics, sys, time
from datetime import UTC, datetime
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from app.winds import ImportOptions, import_file
from app.winds.grid import read_grid_column
from app.winds.provenance import Provenance, sha256_file
import xarray, netCDF4  # the libraries' own memory is not the column's

path, repeat = Path(sys.argv[2]), int(sys.argv[3])
opts = ImportOptions(latitude_deg=42.07, longitude_deg=111.53, time_utc=datetime(2020, 12, 16, 3, tzinfo=UTC))
rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
column, full = [], []
for _ in range(repeat):
    t0 = time.perf_counter()
    read_grid_column(path, "netcdf", path.name, Provenance("netcdf", path.name), opts)
    column.append(time.perf_counter() - t0)
rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
for _ in range(repeat):
    t0 = time.perf_counter()
    out = import_file(path, opts).to_dict()
    full.append(time.perf_counter() - t0)
t0 = time.perf_counter()
sha256_file(path)
hash_s = time.perf_counter() - t0
print(json.dumps({
    "column_read_s": round(statistics.median(column), 4),
    "column_read_peak_rss_growth_bytes": rss1 - rss0,
    "import_with_sha256_s": round(statistics.median(full), 3),
    "sha256_alone_s": round(hash_s, 3),
    "levels": len(out["wind"]["altitudes_m"]),
}))
"""


def bench_grid(path: Path, gb: float, rewrite: bool, repeat: int) -> dict[str, object]:
    """Write the file if needed, then time the column in a fresh process (its memory is the column's alone)."""
    import os
    import subprocess

    made: dict[str, object] = {}
    if rewrite or not path.exists() or abs(path.stat().st_size - gb * 1e9) > 0.3 * gb * 1e9:
        made = write_grid(path, gb * 1e9)
    run = subprocess.run(
        [sys.executable, "-c", _READER, str(ROOT), str(path), str(repeat)],
        capture_output=True,
        text=True,
        check=True,
    )
    load = os.getloadavg()[0]
    return {
        "file_bytes": path.stat().st_size,
        **made,
        "repeat": repeat,
        **json.loads(run.stdout),
        "load_average_1min": round(load, 2),
        "budget_s": 2.0,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--levels", type=int, default=100, help="rows of the sounding")
    ap.add_argument("--repeat", type=int, default=30, help="timed imports of the sounding")
    ap.add_argument("--grid-gb", type=float, default=1.0, help="size of the NetCDF file (0 = skip)")
    ap.add_argument("--grid-repeat", type=int, default=3, help="timed column reads")
    ap.add_argument("--grid-path", type=Path, default=ROOT / "var" / "bench_winds" / "era5_global.nc")
    ap.add_argument("--rewrite", action="store_true", help="write the NetCDF file again")
    args = ap.parse_args()
    result: dict[str, object] = {
        "benchmark": "winds",
        "machine": {"cpu": cpu_model(), "python": platform.python_version()},
        "sounding": bench_sounding(args.levels, args.repeat),
    }
    if args.grid_gb > 0:
        result["grid"] = bench_grid(args.grid_path, args.grid_gb, args.rewrite, args.grid_repeat)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
