"""CSV wind profiles with the units in the column names and the height reference in a header line.

The format (specified here and in tests/winds/data/README.md)::

    # reference: AGL geometric          required: ASL or AGL, and geometric or geopotential
    # station: ship Yuanwang-5           optional, free text
    # time: 2020-12-16T12:00:00Z         optional, ISO 8601 (no zone = UTC)
    # latitude_deg: 42.1                 optional (used to convert geopotential heights)
    # longitude_deg: 111.5               optional
    # ground_m: 1000                     optional: ground altitude ASL for AGL heights
    height_ft,speed_kt,direction_deg,pressure_hpa,temperature_c,dewpoint_c
    0,8,300,898.2,-12.1,-16.0
    ...

Columns, one height and one wind pair required, the rest optional, any order, unknown ones ignored
(and listed in provenance): height ``altitude_m``, ``altitude_ft``, ``height_m`` or ``height_ft``;
wind ``speed_mps`` or ``speed_kt`` with ``direction_deg`` (= ``direction_from_deg``, the direction
the wind blows FROM, degrees true), or ``u_mps``/``v_mps`` (``u_kt``/``v_kt``) eastward/northward;
``pressure_hpa``/``pressure_pa``, ``temperature_c``/``temperature_k``, ``dewpoint_c``/``dewpoint_k``,
``relative_humidity_pct``, ``mixing_ratio_g_kg``, ``specific_humidity_kg_kg``. An empty cell, ``NA``
or ``nan`` is a missing value. AGL heights need a ground altitude (``--ground-m``, the case's
ground, or the ``ground_m`` header line).
"""

from __future__ import annotations

import csv
from datetime import datetime

import numpy as np

from app.winds.errors import WindImportError
from app.winds.heights import geometric_from_geopotential_m, geopotential_from_geometric_m, method_text
from app.winds.profile import (
    FOOT_M,
    KNOT_MPS,
    ZERO_CELSIUS_K,
    Profile,
    check_range,
    speed_direction_from_components,
)
from app.winds.provenance import Provenance
from app.winds.times import iso_z, parse_utc

# column -> (quantity, factor, offset to SI, valid range in the column's own unit)
_COLUMNS: dict[str, tuple[str, float, float, tuple[float, float]]] = {
    "altitude_m": ("height", 1.0, 0.0, (-500.0, 60_000.0)),
    "height_m": ("height", 1.0, 0.0, (-500.0, 60_000.0)),
    "altitude_ft": ("height", FOOT_M, 0.0, (-1_600.0, 200_000.0)),
    "height_ft": ("height", FOOT_M, 0.0, (-1_600.0, 200_000.0)),
    "speed_mps": ("speed_mps", 1.0, 0.0, (0.0, 150.0)),  # the spec's limit (jet-stream record ~110 m/s)
    "speed_kt": ("speed_mps", KNOT_MPS, 0.0, (0.0, 291.0)),
    "direction_deg": ("direction_from_deg", 1.0, 0.0, (0.0, 360.0)),
    "direction_from_deg": ("direction_from_deg", 1.0, 0.0, (0.0, 360.0)),
    "u_mps": ("u", 1.0, 0.0, (-150.0, 150.0)),
    "v_mps": ("v", 1.0, 0.0, (-150.0, 150.0)),
    "u_kt": ("u", KNOT_MPS, 0.0, (-291.0, 291.0)),
    "v_kt": ("v", KNOT_MPS, 0.0, (-291.0, 291.0)),
    "pressure_hpa": ("pressure_pa", 100.0, 0.0, (0.1, 1100.0)),
    "pressure_pa": ("pressure_pa", 1.0, 0.0, (10.0, 110_000.0)),
    "temperature_c": ("temperature_k", 1.0, ZERO_CELSIUS_K, (-120.0, 60.0)),
    "temperature_k": ("temperature_k", 1.0, 0.0, (150.0, 335.0)),
    "dewpoint_c": ("dewpoint_k", 1.0, ZERO_CELSIUS_K, (-150.0, 60.0)),
    "dewpoint_k": ("dewpoint_k", 1.0, 0.0, (120.0, 335.0)),
    "relative_humidity_pct": ("relative_humidity_pct", 1.0, 0.0, (0.0, 110.0)),
    "mixing_ratio_g_kg": ("mixing_ratio_kg_kg", 0.001, 0.0, (0.0, 100.0)),
    "specific_humidity_kg_kg": ("specific_humidity_kg_kg", 1.0, 0.0, (0.0, 0.1)),
}
_MISSING = {"", "na", "nan", "null", "none", "-"}
_REFERENCE_HELP = "expected '# reference: ASL|AGL geometric|geopotential' before the column names"


def looks_like_csv(text: str) -> bool:
    """Whether the first non-comment line names a height column of this format."""
    for line in text.splitlines()[:200]:
        if line.strip() and not line.lstrip().startswith("#"):
            names = {c.strip().lower() for c in line.split(",")}
            return bool(names & {k for k, v in _COLUMNS.items() if v[0] == "height"})
    return False


def _reference(meta: dict[str, tuple[int, str]], source: str) -> tuple[bool, bool]:
    """(above ground?, geopotential?) from the ``reference`` header line."""
    if "reference" not in meta:
        raise WindImportError(source, "header", f"no height reference; {_REFERENCE_HELP}")
    line, text = meta["reference"]
    words = {w.strip(",;").lower() for w in text.split()}
    base = words & {"asl", "agl"}
    kind = words & {"geometric", "geopotential"}
    if len(base) != 1 or len(kind) != 1:
        raise WindImportError(source, f"line {line}", f"reference {text!r}; {_REFERENCE_HELP}")
    return base == {"agl"}, kind == {"geopotential"}


def _meta_float(meta: dict[str, tuple[int, str]], key: str, source: str) -> float | None:
    if key not in meta:
        return None
    line, text = meta[key]
    try:
        return float(text)
    except ValueError:
        raise WindImportError(source, f"line {line}", f"{key} {text!r} is not a number") from None


def read_csv_profile(
    text: str, source: str, prov: Provenance, *, ground_m: float | None = None
) -> tuple[Profile, dict[str, float | None], datetime | None]:
    """Parse a CSV profile into a profile of geometric altitudes ASL.

    Returns
    -------
    the profile, ``{"latitude_deg", "longitude_deg", "ground_m"}`` from the header, and its time.
    """
    meta: dict[str, tuple[int, str]] = {}
    header: list[str] | None = None
    rows: list[tuple[int, list[str]]] = []
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            key, sep, value = stripped.lstrip("#").partition(":")
            if sep and header is None:
                meta[key.strip().lower()] = (number, value.strip())
            continue
        cells = next(csv.reader([line]))
        if header is None:
            header = [c.strip().lower() for c in cells]
            header_line = number
            continue
        if len(cells) != len(header):
            raise WindImportError(
                source,
                f"line {number}",
                f"{len(cells)} fields; expected {len(header)} as in the header (line {header_line})",
            )
        rows.append((number, cells))
    if header is None:
        raise WindImportError(source, "header", "no column names; expected e.g. 'altitude_m,speed_mps,direction_deg'")

    agl, geopotential = _reference(meta, source)
    known = [name for name in header if name in _COLUMNS]
    quantities = [_COLUMNS[name][0] for name in known]
    for q in set(quantities):
        if quantities.count(q) > 1:
            dup = [n for n in known if _COLUMNS[n][0] == q]
            raise WindImportError(source, f"line {header_line}", f"columns {dup} give the same quantity; expected one")
    if "height" not in quantities:
        raise WindImportError(
            source, f"line {header_line}", "no height column; expected altitude_m, altitude_ft, height_m or height_ft"
        )
    polar = {"speed_mps", "direction_from_deg"} <= set(quantities)
    cartesian = {"u", "v"} <= set(quantities)
    if polar == cartesian:
        raise WindImportError(
            source,
            f"line {header_line}",
            "expected exactly one wind pair: speed_mps|speed_kt with direction_deg, or u_mps and v_mps"
            + (" (both were given)" if polar else ""),
        )
    ignored = [name for name in header if name not in _COLUMNS]
    if ignored:
        prov.warnings.append(f"columns not used: {ignored}")

    labels = [f"line {n}" for n, _ in rows]
    values: dict[str, np.ndarray] = {}
    for name in known:
        col = header.index(name)
        q, factor, offset, (lo, hi) = _COLUMNS[name]
        arr = np.full(len(rows), np.nan)
        for r, (number, cells) in enumerate(rows):
            cell = cells[col].strip()
            if cell.lower() in _MISSING:
                continue
            try:
                arr[r] = float(cell)
            except ValueError:
                raise WindImportError(
                    source, f"line {number}, column {name}", f"{cell!r} is not a number; expected a number or empty"
                ) from None
        check_range(arr, lo, hi, source, labels, f"column {name}")
        values[q] = arr * factor + offset
    if cartesian and not polar:
        values["speed_mps"], values["direction_from_deg"] = speed_direction_from_components(
            values.pop("u"), values.pop("v")
        )

    lat = _meta_float(meta, "latitude_deg", source)
    lon = _meta_float(meta, "longitude_deg", source)
    file_ground = _meta_float(meta, "ground_m", source)
    if ground_m is not None and file_ground is not None and abs(ground_m - file_ground) > 0.5:
        prov.warnings.append(f"ground {ground_m:g} m given, file says {file_ground:g} m: used {ground_m:g} m")
    ground = ground_m if ground_m is not None else file_ground
    height = values.pop("height")
    if agl and ground is None:
        raise WindImportError(
            source, f"line {meta['reference'][0]}", "heights are above ground: pass --ground-m (or give ground_m)"
        )
    if geopotential:
        asl = height + (geopotential_from_geometric_m(ground, lat) if agl and ground is not None else 0.0)
        values["altitude_m"] = geometric_from_geopotential_m(asl, lat)
    else:
        values["altitude_m"] = height + (ground if agl and ground is not None else 0.0)
    prov.heights = {
        "in_file": f"{'geopotential' if geopotential else 'geometric'} {'above ground' if agl else 'above sea level'}",
        "converted_to": "geometric metres above sea level",
    }
    if agl:
        prov.heights["ground_m"] = f"{ground:g}"
    if geopotential:
        prov.heights["method"] = method_text(lat)
    prov.columns_used = known
    when = None
    if "time" in meta:
        time_line, text_time = meta["time"]
        when = parse_utc(text_time, source, f"line {time_line}")
        prov.time_utc = iso_z(when)
    if "station" in meta:
        prov.station = {"name": meta["station"][1]}
    return Profile.from_columns(labels, **values), {"latitude_deg": lat, "longitude_deg": lon, "ground_m": ground}, when
