"""Gridded forecasts and reanalyses on pressure levels: the column at a point and time, read lazily.

Files: ERA5 pressure levels as the Copernicus Climate Data Store delivers them in NetCDF (variables
u, v, t, z, q and/or r on ``pressure_level`` x ``latitude`` x ``longitude`` x ``valid_time``, older
files ``level``/``time``; ERA5 parameter database: u 131, v 132, t 130, z 129 (geopotential, m2 s-2),
q 133, r 157), GFS/GEFS converted to NetCDF (``gh`` geopotential height in gpm, ``isobaric`` in Pa,
...), and GRIB2 read through cfgrib/ecCodes (``isobaricInhPa`` levels). Variables are found by
their CF ``standard_name`` first, then by the usual short names. A ``number``/``member`` dimension
is an ensemble.

The file is opened without loading (xarray, ``cache=False``): only the 2 x 2 corner columns and the
two bracketing times are read, so a 1 GB file costs what a few kB of it cost. Every variable is
interpolated bilinearly in latitude/longitude and linearly in time on its pressure levels; the
geopotential height of each level (z / g0, or gh) is converted to geometric altitude at the
point's latitude. Levels below the ground (reanalyses extrapolate under the terrain) are dropped
when the ground is known.

Spread, where the file holds several members (or, without members, several times within
``SPREAD_WINDOW_H`` of the deployment): each member's column is fitted, by least squares over 100 m
altitude steps (between the ground and the deployment altitude when known), as a rotation d_k and a
scale s_k of the members' mean wind, w_k ~ s_k exp(-i d_k) w_mean. The engine perturbs a profile by
exactly one such rotation and scale, so the suggested half widths are 3 x the sample standard
deviation of d_k (deg, `wind_direction_deg`) and of s_k / mean(s) (%, `wind_speed_pct`), the case's
convention sigma = half_width / 3. Spread over times measures how much the wind changes in the
window, a proxy for forecast error, not an ensemble: provenance says which it was.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from app.engine.atmosphere import G0_MPS2
from app.winds.errors import WindImportError
from app.winds.heights import geometric_from_geopotential_m, method_text
from app.winds.options import ImportOptions
from app.winds.profile import Profile, check_range, speed_direction_from_components
from app.winds.provenance import Provenance
from app.winds.times import iso_z, to_datetime64

FloatArray = npt.NDArray[np.float64]
SPREAD_WINDOW_H = 6.0
SPREAD_STEP_M = 100.0

# canonical name -> (CF standard names, short names in ERA5 / GFS / cfgrib / CMIP files)
_VARIABLES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "u": (("eastward_wind",), ("u", "ugrd", "u-component_of_wind_isobaric", "ua", "var131")),
    "v": (("northward_wind",), ("v", "vgrd", "v-component_of_wind_isobaric", "va", "var132")),
    "t": (("air_temperature",), ("t", "tmp", "temperature_isobaric", "ta", "air", "var130")),
    "z": (("geopotential",), ("z", "var129")),
    "gh": (("geopotential_height",), ("gh", "hgt", "geopotential_height_isobaric", "zg")),
    "q": (("specific_humidity",), ("q", "spfh", "specific_humidity_isobaric", "hus", "var133")),
    "r": (("relative_humidity",), ("r", "rh", "relative_humidity_isobaric", "hur", "var157")),
}
_LEVEL_NAMES = ("pressure_level", "level", "isobaricinhpa", "isobaric", "plev", "lev", "pressure")
_LAT_NAMES = ("latitude", "lat")
_LON_NAMES = ("longitude", "lon")
_MEMBER_NAMES = ("number", "member", "realization", "ensemble", "ens")
# Values no real column has (a fill value that was not masked, a wrong unit): refused, not used.
# Humidity may dip just below zero: ERA5's stratospheric q has small negative values (numerics).
_PLAUSIBLE = {"u": (-150.0, 150.0), "v": (-150.0, 150.0), "t": (150.0, 350.0), "q": (-1e-3, 0.1), "r": (-5.0, 150.0)}
_PRESSURE_UNITS = {"hpa": 100.0, "millibar": 100.0, "millibars": 100.0, "mb": 100.0, "mbar": 100.0, "pa": 1.0}


@dataclass(frozen=True)
class _Bracket:
    index: list[int] | slice
    weights: FloatArray | None
    text: str


def _engine(path: Path, fmt: str) -> str:
    if fmt == "grib":
        return "cfgrib"
    with open(path, "rb") as fh:
        magic = fh.read(8)
    if importlib.util.find_spec("netCDF4") is not None:
        return "netcdf4"
    return "h5netcdf" if magic.startswith(b"\x89HDF") else "scipy"


def open_grid(path: Path, fmt: str, source: str) -> Any:
    """The file as a lazily indexed xarray Dataset (nothing loaded)."""
    import xarray as xr

    engine = _engine(path, fmt)
    kwargs: dict[str, Any] = {"engine": engine, "cache": False, "decode_timedelta": True}
    if engine == "cfgrib":
        # No .idx file beside the input (uploads live in a temp dir; read-only data stays untouched).
        kwargs["backend_kwargs"] = {"indexpath": "", "filter_by_keys": {"typeOfLevel": "isobaricInhPa"}}
    try:
        return xr.open_dataset(path, **kwargs)
    except Exception as exc:  # the libraries raise OSError, ValueError, KeyError, EOFError...
        raise WindImportError(source, "file", f"cannot be opened as {fmt} ({engine}): {exc}") from None


def _find_variable(ds: Any, canonical: str) -> str | None:
    """By CF standard name, then by short name; of several, one on pressure levels (not t2m beside t)."""
    standard, names = _VARIABLES[canonical]
    lower = {str(n).lower(): str(n) for n in ds.data_vars}
    found = [str(n) for n, da in ds.data_vars.items() if da.attrs.get("standard_name") in standard]
    found += [lower[n] for n in names if n in lower and lower[n] not in found]
    on_levels = [n for n in found if _find_dim(ds[n].dims, _LEVEL_NAMES) is not None]
    return on_levels[0] if on_levels else (found[0] if found else None)


def _find_dim(dims: tuple[Any, ...], candidates: tuple[str, ...]) -> str | None:
    lower = {str(d).lower(): str(d) for d in dims}
    return next((lower[c] for c in candidates if c in lower), None)


def _bracket(values: FloatArray, x: float, what: str, source: str, *, periodic: bool = False) -> _Bracket:
    """Indices and weights of the two grid points around x (values monotonic, either way)."""
    n = values.size
    if n == 1:
        if abs(values[0] - x) > 1e-6 * max(1.0, abs(x)):
            raise WindImportError(source, f"variable {what}", f"{x:g} is not in the grid, which has only {values[0]:g}")
        return _Bracket([0], np.ones(1), f"{what} {values[0]:g}")
    descending = values[0] > values[-1]
    v = values[::-1] if descending else values
    if not np.all(np.diff(v) > 0):
        raise WindImportError(
            source, f"variable {what}", "coordinate is not strictly monotonic; expected a regular grid"
        )
    if periodic:
        span = v[-1] - v[0]
        step = span / (n - 1)
        x = v[0] + (x - v[0]) % 360.0
        if x > v[-1] and span + step >= 360.0 - 1e-6:  # global grid: between the last and first column
            w = (x - v[-1]) / (v[0] + 360.0 - v[-1])
            i_last, i_first = (0, n - 1) if descending else (n - 1, 0)
            return _Bracket([i_last, i_first], np.array([1.0 - w, w]), f"{what} {v[-1]:g}..{v[0] + 360.0:g}")
    if not v[0] <= x <= v[-1]:
        raise WindImportError(
            source, f"variable {what}", f"{x:g} is outside the grid's {v[0]:g} .. {v[-1]:g}; expected a point inside"
        )
    k = min(int(np.searchsorted(v, x, side="right")) - 1, n - 2)
    w = float((x - v[k]) / (v[k + 1] - v[k]))
    lo, hi = (n - 2 - k, n - 1 - k) if descending else (k, k + 1)
    weights = np.array([w, 1.0 - w]) if descending else np.array([1.0 - w, w])
    return _Bracket(slice(lo, hi + 1), weights, f"{what} {v[k]:g}..{v[k + 1]:g} (weight {w:.3f} on {v[k + 1]:g})")


def _time_axis(ds: Any, var: str) -> tuple[str | None, npt.NDArray[np.datetime64]]:
    """The variable's time dimension (None if it has none) and the valid times along it."""
    da = ds[var]
    for dim in da.dims:
        if dim not in ds.coords:
            continue
        timelike = np.issubdtype(ds[dim].dtype, np.datetime64) or np.issubdtype(ds[dim].dtype, np.timedelta64)
        if timelike and "valid_time" in ds.coords and ds["valid_time"].dims == (dim,):
            # cfgrib: a forecast's `time` is its reference time; valid_time = time + step.
            return str(dim), ds["valid_time"].values.astype("datetime64[ns]")
        if np.issubdtype(ds[dim].dtype, np.datetime64):
            return str(dim), ds[dim].values.astype("datetime64[ns]")
        if np.issubdtype(ds[dim].dtype, np.timedelta64):
            base = ds.coords.get("time")
            if base is not None and base.ndim == 0:
                return str(dim), (base.values + ds[dim].values).astype("datetime64[ns]")
    for name in ("valid_time", "time"):
        if name in ds.coords and ds[name].ndim == 0 and np.issubdtype(ds[name].dtype, np.datetime64):
            return None, np.atleast_1d(ds[name].values.astype("datetime64[ns]"))
    return None, np.array([], dtype="datetime64[ns]")


def _hours(t: np.datetime64) -> float:
    return float(t.astype("datetime64[s]").astype(np.int64)) / 3600.0


def _time_bracket(times: npt.NDArray[np.datetime64], when: datetime | None, source: str) -> tuple[_Bracket, datetime]:
    if times.size == 0:
        if when is None:
            raise WindImportError(
                source, "variable time", "the file has no time; pass --time (the deployment's UTC time)"
            )
        return _Bracket([], np.ones(1), "no time in the file"), when
    if when is None:
        if times.size > 1:
            span = f"{iso_z(_to_datetime(times.min()))} .. {iso_z(_to_datetime(times.max()))}"
            raise WindImportError(source, "variable time", f"{times.size} times ({span}); pass --time to choose")
        return _Bracket([0], np.ones(1), f"time {times[0]}"), _to_datetime(times[0])
    hours = np.array([_hours(t) for t in times])
    target = _hours(to_datetime64(when))
    if not hours.min() - 1e-6 <= target <= hours.max() + 1e-6:
        span = f"{iso_z(_to_datetime(times.min()))} .. {iso_z(_to_datetime(times.max()))}"
        raise WindImportError(
            source, "variable time", f"{iso_z(when)} is outside the file's times {span}; expected a time inside"
        )
    b = _bracket(hours, target, "time", source)
    assert b.weights is not None
    index = b.index if isinstance(b.index, list) else list(range(b.index.start, b.index.stop))
    text = "time " + " .. ".join(iso_z(_to_datetime(times[i])) for i in index)
    if len(index) == 2:
        text += f" (weight {b.weights[1]:.3f} on the later)"
    return _Bracket(b.index, b.weights, text), when


def _to_datetime(t: np.datetime64) -> datetime:
    from datetime import UTC

    seconds = int(t.astype("datetime64[s]").astype(np.int64))
    return datetime(1970, 1, 1, tzinfo=UTC) + timedelta(seconds=seconds)


def _read(ds: Any, var: str, picks: dict[str, _Bracket], order: list[str], source: str) -> FloatArray:
    """The variable at the picked indices, weighted and summed over the picked dimensions.

    A pick whose ``weights`` is None is kept as the first axis of the result instead of summed.
    Returns an array over (the kept pick, if any, then) the ``order`` dimensions (member, level).
    """
    da = ds[var]
    extra = [d for d in da.dims if d not in picks and d not in order]
    sizes = {d: da.sizes[d] for d in extra}
    if any(s > 1 for s in sizes.values()):
        raise WindImportError(
            source,
            f"variable {var}",
            f"unexpected dimensions {sizes}; expected time, level, latitude, longitude (and member)",
        )
    index: dict[str, Any] = {d: b.index for d, b in picks.items() if d in da.dims}
    index.update({d: 0 for d in extra})
    sub = da.isel(index)
    summed = [d for d in picks if d in sub.dims and picks[d].weights is not None]
    kept = [d for d in picks if d in sub.dims and picks[d].weights is None]
    try:
        block = np.asarray(sub.transpose(*summed, *kept, *[d for d in order if d in sub.dims]).values, dtype=np.float64)
    except Exception as exc:  # a truncated or corrupt file fails here, at the first real read
        raise WindImportError(source, f"variable {var}", f"cannot be read: {exc}") from None
    for d in summed:
        weights = picks[d].weights
        assert weights is not None
        block = np.tensordot(weights, block, axes=([0], [0]))
    return block


# What each variable's `units` may say (lower case, without spaces, "*", "^" and "."), and what is assumed.
_UNITS = {
    "u": (("ms-1", "m/s"), "m/s"),
    "v": (("ms-1", "m/s"), "m/s"),
    "t": (("k", "kelvin"), "K"),
    "z": (("m2s-2", "m/s2"), "m2 s-2"),
    "gh": (("gpm", "m"), "gpm"),
    "q": (("kgkg-1", "kg/kg", "1"), "kg/kg"),
    "r": (("%", "percent"), "%"),
}


def _check_units(ds: Any, key: str, var: str, source: str, prov: Provenance) -> None:
    raw = str(ds[var].attrs.get("units", ""))
    unit = raw.lower().translate(str.maketrans("", "", " *^."))
    accepted, assumed = _UNITS[key]
    if not unit:
        prov.warnings.append(f"variable {var} has no units: taken as {assumed}")
    elif unit not in accepted:
        raise WindImportError(source, f"variable {var}", f"units {raw!r}; expected {assumed}")


def _pressure_pa(ds: Any, level_dim: str, source: str) -> FloatArray:
    coord = ds[level_dim]
    units = str(coord.attrs.get("units", "")).strip().lower()
    values = np.asarray(coord.values, dtype=np.float64)
    if units in _PRESSURE_UNITS:
        return values * _PRESSURE_UNITS[units]
    if units:
        raise WindImportError(source, f"variable {level_dim}", f"units {units!r}; expected hPa or Pa (pressure levels)")
    return values * (100.0 if values.max() <= 1100.0 else 1.0)


def _geopotential_height_m(ds: Any, name: str, values: FloatArray) -> tuple[FloatArray, str]:
    units = str(ds[name].attrs.get("units", "")).replace(" ", "").lower()
    if name == _find_variable(ds, "z") or "m**2" in units or "m2s-2" in units or "m^2" in units:
        return values / G0_MPS2, f"{name}: geopotential (m2 s-2) / g0 = geopotential height"
    return values, f"{name}: geopotential height (gpm)"


def rotation_scale_spread(
    columns: list[tuple[FloatArray, FloatArray, FloatArray]], z_lo: float | None, z_hi: float | None
) -> dict[str, Any] | None:
    """Fit each column's wind as a rotation and scale of the mean wind; half widths = 3 sample std.

    Parameters
    ----------
    columns : (altitude_m increasing, east_mps, north_mps) per member or time.
    z_lo, z_hi : altitude range to fit over (None = where all columns have data).
    """
    columns = [
        (z[ok], u[ok], v[ok]) for z, u, v in columns for ok in [np.isfinite(z) & np.isfinite(u) & np.isfinite(v)]
    ]
    if len(columns) < 2 or any(z.size < 2 for z, _, _ in columns):
        return None
    lo = max(float(np.nanmin(z)) for z, _, _ in columns)
    hi = min(float(np.nanmax(z)) for z, _, _ in columns)
    lo = lo if z_lo is None else max(lo, z_lo)
    hi = hi if z_hi is None else min(hi, z_hi)
    grid = np.arange(lo, hi + 1e-6, SPREAD_STEP_M)
    if len(columns) < 2 or grid.size < 2:
        return None
    w = np.array([np.interp(grid, z, u) + 1j * np.interp(grid, z, v) for z, u, v in columns])
    mean = w.mean(axis=0)
    power = float(np.sum(np.abs(mean) ** 2))
    if power == 0.0:
        return None
    c = (np.conj(mean)[None, :] * w).sum(axis=1) / power
    if not np.all(np.isfinite(c)):
        return None
    rotation_deg = -np.degrees(np.angle(c))
    scale = np.abs(c)
    residual = w - c[:, None] * mean[None, :]
    return {
        "members": len(columns),
        "altitude_range_m": [round(lo, 1), round(hi, 1)],
        "rotation_deg": [round(float(x), 3) for x in rotation_deg],
        "scale": [round(float(x), 4) for x in scale],
        "residual_rms_mps": round(float(np.sqrt(np.mean(np.abs(residual) ** 2))), 3),
        "wind_direction_deg": 3.0 * float(np.std(rotation_deg, ddof=1)),
        "wind_speed_pct": 300.0 * float(np.std(scale, ddof=1) / np.mean(scale)),
    }


def read_grid_column(
    path: Path, fmt: str, source: str, prov: Provenance, query: ImportOptions
) -> tuple[list[Profile], dict[str, Any] | None]:
    """The column at the query's point and time, per member; and the spread, when there is one.

    Returns
    -------
    one Profile per member (one for a deterministic file; the first is the one to use when the
    file is an ensemble: the member mean), and the `rotation_scale_spread` result or None.
    """
    ds = open_grid(path, fmt, source)
    try:
        return _column(ds, source, prov, query, engine=_engine(path, fmt))
    finally:
        ds.close()


def _column(
    ds: Any, source: str, prov: Provenance, query: ImportOptions, engine: str
) -> tuple[list[Profile], dict[str, Any] | None]:
    names = {c: _find_variable(ds, c) for c in _VARIABLES}
    for need in ("u", "v"):
        if names[need] is None:
            raise WindImportError(
                source,
                f"variable {need}",
                f"not found; expected {_VARIABLES[need][0][0]} (names {_VARIABLES[need][1][:3]})",
            )
    height_var = names["z"] or names["gh"]
    if height_var is None:
        raise WindImportError(source, "variable z", "no geopotential (z) or geopotential height (gh); expected one")
    u_var = str(names["u"])
    dims = ds[u_var].dims
    level_dim = _find_dim(dims, _LEVEL_NAMES)
    lat_dim = _find_dim(dims, _LAT_NAMES)
    lon_dim = _find_dim(dims, _LON_NAMES)
    member_dim = _find_dim(dims, _MEMBER_NAMES)
    if level_dim is None or lat_dim is None or lon_dim is None:
        raise WindImportError(
            source, f"variable {u_var}", f"dimensions {dims}; expected pressure level, latitude and longitude"
        )

    lats = np.asarray(ds[lat_dim].values, dtype=np.float64)
    lons = np.asarray(ds[lon_dim].values, dtype=np.float64)
    lat = query.latitude_deg if query.latitude_deg is not None else (float(lats[0]) if lats.size == 1 else None)
    lon = query.longitude_deg if query.longitude_deg is not None else (float(lons[0]) if lons.size == 1 else None)
    if lat is None or lon is None:
        raise WindImportError(
            source,
            "variable latitude" if lat is None else "variable longitude",
            "the grid has several points; pass --lat and --lon",
        )
    b_lat = _bracket(lats, lat, "latitude", source)
    b_lon = _bracket(lons, lon, "longitude", source, periodic=True)
    time_dim, times = _time_axis(ds, u_var)
    b_time, when = _time_bracket(times, query.time_utc, source)
    picks: dict[str, _Bracket] = {lat_dim: b_lat, lon_dim: b_lon}
    if time_dim is not None:
        picks = {time_dim: b_time, **picks}
    order = ([member_dim] if member_dim else []) + [level_dim]

    wanted = {"u": u_var, "v": str(names["v"]), "height": height_var}
    for optional in ("t", "q", "r"):
        if names[optional] is not None:
            wanted[optional] = str(names[optional])
    for key, var in wanted.items():
        _check_units(ds, key if key != "height" else ("z" if var == names["z"] else "gh"), var, source, prov)
    fields = {key: _read(ds, var, picks, order, source) for key, var in wanted.items()}
    n_members = ds.sizes[member_dim] if member_dim else 1
    fields = {k: v if member_dim else v[None, :] for k, v in fields.items()}
    gph, height_text = _geopotential_height_m(ds, height_var, fields["height"])
    altitude = geometric_from_geopotential_m(gph, lat)
    pressure = _pressure_pa(ds, level_dim, source)
    labels = [f"{p / 100.0:g} hPa" for p in pressure]

    for key, (lo, hi) in _PLAUSIBLE.items():
        if key in fields:
            check_range(fields[key].ravel(), lo, hi, source, labels * n_members, f"variable {wanted[key]}")
    check_range(altitude.ravel(), -1_000.0, 80_000.0, source, labels * n_members, f"variable {height_var} (altitude)")
    profiles: list[Profile] = []
    for m in range(n_members):
        speed, direction = speed_direction_from_components(fields["u"][m], fields["v"][m])
        bad = ~(np.isfinite(fields["u"][m]) & np.isfinite(fields["v"][m]))
        speed[bad] = np.nan
        direction[bad] = np.nan
        profiles.append(
            Profile.from_columns(
                labels,
                altitude_m=altitude[m],
                speed_mps=speed,
                direction_from_deg=direction,
                pressure_pa=pressure,
                temperature_k=fields["t"][m] if "t" in fields else None,
                specific_humidity_kg_kg=fields["q"][m] if "q" in fields else None,
                relative_humidity_pct=fields["r"][m] if "r" in fields else None,
            )
        )

    spread: dict[str, Any] | None = None
    spread_columns: list[tuple[FloatArray, FloatArray, FloatArray]] = []
    if n_members > 1:
        spread_columns = [(altitude[m], fields["u"][m], fields["v"][m]) for m in range(n_members)]
        spread_kind = f"ensemble of {n_members} members ({member_dim})"
    elif time_dim is not None and times.size > 1:
        target = _hours(to_datetime64(when))
        near = [k for k, t in enumerate(times) if abs(_hours(t) - target) <= SPREAD_WINDOW_H]
        if len(near) >= 2:
            at_times = {**picks, time_dim: _Bracket(near, None, "")}
            cols = {key: _read(ds, wanted[key], at_times, order, source) for key in ("u", "v", "height")}
            cols = {k: v[:, 0, :] if member_dim else v for k, v in cols.items()}
            gph_t, _ = _geopotential_height_m(ds, height_var, cols["height"])
            alt_t = geometric_from_geopotential_m(gph_t, lat)
            spread_columns = [(alt_t[k], cols["u"][k], cols["v"][k]) for k in range(len(near))]
            spread_kind = f"{len(near)} times within {SPREAD_WINDOW_H:g} h of the deployment (not an ensemble)"
    if spread_columns:
        sortable = [(z[np.argsort(z)], u[np.argsort(z)], v[np.argsort(z)]) for z, u, v in spread_columns]
        spread = rotation_scale_spread(sortable, query.ground_m, query.deployment_altitude_m)
        if spread is not None:
            spread["from"] = spread_kind

    if n_members > 1:
        # The column to use is the ensemble mean (of the components; levels are the same pressures).
        mean = {k: np.nanmean(v, axis=0) for k, v in fields.items()}
        mgph, _ = _geopotential_height_m(ds, height_var, mean["height"])
        speed, direction = speed_direction_from_components(mean["u"], mean["v"])
        profiles.insert(
            0,
            Profile.from_columns(
                labels,
                altitude_m=geometric_from_geopotential_m(mgph, lat),
                speed_mps=speed,
                direction_from_deg=direction,
                pressure_pa=pressure,
                temperature_k=mean.get("t"),
                specific_humidity_kg_kg=mean.get("q"),
                relative_humidity_pct=mean.get("r"),
            ),
        )
        prov.interpolated.append(f"ensemble mean of {n_members} members (wind by components)")

    attrs = {
        k: str(ds.attrs[k]) for k in ("title", "institution", "source", "Conventions", "GRIB_centre") if k in ds.attrs
    }
    history = str(ds.attrs.get("history", "")).strip().splitlines()
    if history:
        attrs["history"] = history[0][:200]
    prov.dataset = {"engine": engine, "members": n_members, **attrs}
    prov.time_utc = iso_z(when)
    prov.location = {"latitude_deg": lat, "longitude_deg": lon}
    prov.columns_used = [f"{var} ({ds[var].attrs.get('units') or '?'})" for var in wanted.values()]
    prov.heights = {
        "in_file": height_text,
        "converted_to": "geometric metres above sea level",
        "method": method_text(lat),
    }
    prov.interpolated += [f"bilinear in space: {b_lat.text}; {b_lon.text}", f"linear in time: {b_time.text}"]
    if "t" not in wanted:
        prov.warnings.append("no temperature (t) in the file")
    return profiles, spread


def looks_like_grid(head: bytes) -> str | None:
    """``"netcdf"`` or ``"grib"`` from a file's first bytes, else None."""
    if head.startswith(b"\x89HDF\r\n\x1a\n") or head[:3] == b"CDF":
        return "netcdf"
    if b"GRIB" in head[:1024]:
        return "grib"
    return None
