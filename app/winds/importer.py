"""One entry point for every format: a file in, the spec's ``wind`` and ``atmosphere`` objects out.

`import_file` / `import_bytes` detect or take the format, read the file into a `Profile`, clean it
(`app.winds.profile`), build the day's atmosphere (`app.winds.density`) and return a `WindImport`
whose ``to_dict()`` is what ``tubes wind import`` prints and ``POST /api/v1/winds/import`` returns::

    {"wind": {"altitudes_m": [...], "speed_mps": [...], "direction_from_deg": [...]},
     "atmosphere": {"model": "profile", "altitudes_m": [...], "density_kg_m3": [...], "temperature_k": [...]},
     "provenance": {...},
     "suggested_uncertainty": [{"name": "wind_direction_deg", ...}, ...]}   # only with a spread

Either the whole file imports or a `WindImportError` is raised: nothing half-imported is returned.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from app.winds.csv_profile import looks_like_csv, read_csv_profile
from app.winds.density import day_atmosphere
from app.winds.errors import WindImportError
from app.winds.grid import looks_like_grid, read_grid_column
from app.winds.isolation import run_isolated
from app.winds.options import ImportOptions
from app.winds.profile import CleanProfile, clean_profile
from app.winds.provenance import Provenance, sha256_bytes, sha256_file
from app.winds.uwyo import looks_like_uwyo, read_uwyo

FORMATS = ("uwyo", "csv", "netcdf", "grib")
_EXPECTED = "a University of Wyoming TEXT:LIST sounding, a CSV profile with units in its header, NetCDF or GRIB2"


@dataclass(frozen=True)
class WindImport:
    """An imported profile: the spec's ``wind`` and ``atmosphere`` objects, provenance, suggested half widths."""

    wind: dict[str, list[float]]
    atmosphere: dict[str, Any]
    provenance: dict[str, Any]
    suggested_uncertainty: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"wind": self.wind, "atmosphere": self.atmosphere, "provenance": self.provenance}
        if self.suggested_uncertainty:
            out["suggested_uncertainty"] = self.suggested_uncertainty
        return out


def detect_format(head: bytes, source: str) -> str:
    """The format of a file from its first bytes (up to 64 kB); WindImportError if none fits."""
    grid = looks_like_grid(head)
    if grid is not None:
        return grid
    text = _decode(head)
    if looks_like_uwyo(text):
        return "uwyo"
    if looks_like_csv(text):
        return "csv"
    raise WindImportError(source, "file", f"not a known format; expected {_EXPECTED}")


def _decode(data: bytes) -> str:
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def _distance_km(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    p1, p2 = math.radians(lat1), math.radians(lat2)
    a = math.sin((p2 - p1) / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(math.radians(lon2 - lon1) / 2) ** 2
    return 2.0 * 6_371.0 * math.asin(math.sqrt(a))


def _finish(
    clean: CleanProfile, prov: Provenance, options: ImportOptions
) -> tuple[dict[str, list[float]], dict[str, Any]]:
    top = float(clean.wind_altitude_m[-1])
    if options.deployment_altitude_m is not None and options.deployment_altitude_m > top:
        prov.warnings.append(
            f"the wind data stop at {top:.0f} m, below the deployment at {options.deployment_altitude_m:.0f} m: "
            f"the wind at {top:.0f} m is held over the top {options.deployment_altitude_m - top:.0f} m"
        )
    bottom = float(clean.wind_altitude_m[0])
    if options.ground_m is not None and options.ground_m < bottom - 1.0:
        prov.warnings.append(
            f"the wind data start at {bottom:.0f} m, above the ground at {options.ground_m:.0f} m: held below"
        )
    atmosphere = day_atmosphere(clean, prov, ground_m=options.ground_m)
    return clean.wind_dict(), atmosphere


def _text_import(data: bytes, fmt: str, source: str, prov: Provenance, options: ImportOptions) -> WindImport:
    text = _decode(data)
    if fmt == "uwyo":
        profile, station = read_uwyo(text, source, prov, time_utc=options.time_utc)
        lat, lon = station["latitude_deg"], station["longitude_deg"]
    else:
        profile, meta, _ = read_csv_profile(text, source, prov, ground_m=options.ground_m)
        lat, lon = meta["latitude_deg"], meta["longitude_deg"]
        if options.ground_m is None and meta["ground_m"] is not None:
            options = replace(options, ground_m=meta["ground_m"])  # the file's own ground, for the density floor
    if None not in (lat, lon, options.latitude_deg, options.longitude_deg):
        assert (
            lat is not None
            and lon is not None
            and options.latitude_deg is not None
            and options.longitude_deg is not None
        )
        km = _distance_km(lat, lon, options.latitude_deg, options.longitude_deg)
        prov.location = {
            "latitude_deg": options.latitude_deg,
            "longitude_deg": options.longitude_deg,
            "distance_from_data_km": round(km, 1),
        }
    clean = clean_profile(profile, prov, source=source)
    wind, atmosphere = _finish(clean, prov, options)
    return WindImport(wind, atmosphere, prov.to_dict())


def _suggested(spread: dict[str, Any] | None) -> list[dict[str, Any]]:
    if spread is None:
        return []
    return [
        {
            "name": "wind_direction_deg",
            "unit": "deg",
            "half_width": round(spread["wind_direction_deg"], 2),
            "distribution": "gaussian",
        },
        {
            "name": "wind_speed_pct",
            "unit": "%",
            "half_width": round(spread["wind_speed_pct"], 2),
            "distribution": "gaussian",
        },
    ]


def _grid_import(path: Path, fmt: str, source: str, prov: Provenance, options: ImportOptions) -> WindImport:
    profiles, spread = read_grid_column(path, fmt, source, prov, options)
    clean = clean_profile(profiles[0], prov, surface_m=options.ground_m, source=source)
    wind, atmosphere = _finish(clean, prov, options)
    if spread is not None:
        prov.spread = {
            **spread,
            "rule": "each column fitted as a rotation and scale of the mean wind (least squares, 100 m steps); "
            "half width = 3 x sample standard deviation (sigma = half_width / 3)",
        }
    return WindImport(wind, atmosphere, prov.to_dict(), _suggested(spread))


def _check_format(fmt: str | None, source: str) -> str | None:
    if fmt is None:
        return None
    if fmt not in FORMATS:
        raise WindImportError(source, "format", f"{fmt!r}; expected one of {', '.join(FORMATS)}")
    return fmt


@contextmanager
def _as_import_error(source: str) -> Iterator[None]:
    """Whatever a malformed file makes a parser raise becomes a WindImportError naming the file.

    The readers raise WindImportError for every case they know; this catches the ones they do not
    (a library's own exception on a corrupt file, a date that does not exist), so an upload is
    never a server error.
    """
    try:
        yield
    except WindImportError:
        raise
    except Exception as exc:  # cfgrib/ecCodes, HDF5 and friends raise types of their own
        raise WindImportError(source, "file", f"cannot be read ({type(exc).__name__}: {exc})") from exc


def import_bytes(
    data: bytes, name: str, options: ImportOptions | None = None, *, isolate: tuple[str, ...] = ()
) -> WindImport:
    """Import a file's content (an upload). Grid formats are spooled to a temporary file for xarray.

    Files of a format in ``isolate`` are read in a child process (`app.winds.isolation`): a library
    crashing on a corrupt file then costs a WindImportError, not the caller's process.
    """
    with _as_import_error(name):
        if isolate and _format_of(data[:65536], name, options) in isolate:
            result: WindImport = run_isolated(_import_bytes, (data, name, options), name)
            return result
        return _import_bytes(data, name, options)


def import_file(path: Path, options: ImportOptions | None = None, *, isolate: tuple[str, ...] = ()) -> WindImport:
    """Import a file on disk. A grid is read lazily; its SHA-256 is computed alongside, in a thread.

    ``isolate`` as for `import_bytes` (the CLI isolates GRIB: ecCodes can abort on a damaged file).
    """
    with _as_import_error(path.name):
        if isolate and path.is_file():
            with open(path, "rb") as fh:
                if _format_of(fh.read(65536), path.name, options) in isolate:
                    result: WindImport = run_isolated(_import_file, (path, options), path.name)
                    return result
        return _import_file(path, options)


def _format_of(head: bytes, source: str, options: ImportOptions | None) -> str:
    return _check_format((options or ImportOptions()).format, source) or detect_format(head, source)


def _import_bytes(data: bytes, name: str, options: ImportOptions | None) -> WindImport:
    options = options or ImportOptions()
    fmt = _check_format(options.format, name) or detect_format(data[:65536], name)
    prov = Provenance(format=fmt, file=name, sha256=sha256_bytes(data), size_bytes=len(data))
    if fmt in ("uwyo", "csv"):
        return _text_import(data, fmt, name, prov, options)
    with tempfile.TemporaryDirectory(prefix="tubes-wind-") as tmp:
        path = Path(tmp) / ("upload.nc" if fmt == "netcdf" else "upload.grib2")
        path.write_bytes(data)
        return _grid_import(path, fmt, name, prov, options)


def _import_file(path: Path, options: ImportOptions | None) -> WindImport:
    options = options or ImportOptions()
    source = path.name
    if not path.is_file():
        raise WindImportError(source, "file", f"no such file: {path}")
    with open(path, "rb") as fh:
        head = fh.read(65536)
    fmt = _check_format(options.format, source) or detect_format(head, source)
    if fmt in ("uwyo", "csv"):
        data = path.read_bytes()
        prov = Provenance(format=fmt, file=source, sha256=sha256_bytes(data), size_bytes=len(data))
        return _text_import(data, fmt, source, prov, options)
    prov = Provenance(format=fmt, file=source, size_bytes=path.stat().st_size)
    with ThreadPoolExecutor(max_workers=1) as pool:
        digest = pool.submit(sha256_file, path)
        result = _grid_import(path, fmt, source, prov, options)
        result.provenance["sha256"] = digest.result()
    return result
