"""University of Wyoming radiosonde soundings, TEXT:LIST (weather.uwyo.edu/upperair/sounding.html).

The page (HTML, or the same text saved without tags) holds one or more soundings, each as

    <H2>53068 ZBER Erenhot Observations at 12Z 16 Dec 2020</H2>
    <PRE>
    -----------------------------------------------------------------------------
       PRES   HGHT   TEMP   DWPT   RELH   MIXR   DRCT   SKNT   THTA   THTE   THTV
        hPa     m      C      C      %    g/kg    deg   knot     K      K      K
    -----------------------------------------------------------------------------
     1000.0    120
      893.0   1104  -13.3  -17.3     72   1.03    270      6  263.1  266.3  263.3
    ...
    </PRE><H3>Station information and sounding indices</H3><PRE>
                             Station number: 53068
                           Observation time: 201216/1200
                           Station latitude: 43.65
    ...

Columns are right-aligned in 7-character fields, a missing value is blank; the column meanings
and units are the site's "Description of the sounding columns" (upperair/columns.html).
**HGHT is geopotential height in metres above sea level**; it is converted to geometric altitude
with the station latitude (`app.winds.heights`). DRCT is the direction FROM in degrees true, SKNT
the speed in knots. Levels below the station elevation (the mandatory 1000/925 hPa levels of a
high station, which carry only an extrapolated height) are not measurements and are dropped.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from datetime import UTC, datetime

import numpy as np

from app.winds.errors import WindImportError
from app.winds.heights import geometric_from_geopotential_m, method_text
from app.winds.profile import KNOT_MPS, ZERO_CELSIUS_K, Profile, check_range
from app.winds.provenance import Provenance
from app.winds.times import iso_z

_TAG = re.compile(r"<[^>]*>")
_HEADER = re.compile(r"^\s*PRES\s+HGHT\b")
_TITLE = re.compile(
    r"^\s*(?P<number>\S+)\s+(?P<name>.*?)\s*Observations at\s+(?P<hour>\d{1,2})Z\s+(?P<day>\d{1,2})\s+"
    r"(?P<month>[A-Za-z]{3})\s+(?P<year>\d{4})"
)
_INDICES = "Station information and sounding indices"

# column -> (profile field, unit accepted in the file (lower case), factor, offset, valid range in file units)
_COLUMNS: dict[str, tuple[str, tuple[str, ...], float, float, tuple[float, float]]] = {
    "PRES": ("pressure_pa", ("hpa", "mb"), 100.0, 0.0, (0.1, 1100.0)),
    "HGHT": ("altitude_m", ("m",), 1.0, 0.0, (-500.0, 60_000.0)),
    "TEMP": ("temperature_k", ("c",), 1.0, ZERO_CELSIUS_K, (-120.0, 60.0)),
    "DWPT": ("dewpoint_k", ("c",), 1.0, ZERO_CELSIUS_K, (-150.0, 60.0)),
    "RELH": ("relative_humidity_pct", ("%",), 1.0, 0.0, (0.0, 110.0)),
    "MIXR": ("mixing_ratio_kg_kg", ("g/kg",), 0.001, 0.0, (0.0, 100.0)),
    "DRCT": ("direction_from_deg", ("deg",), 1.0, 0.0, (0.0, 360.0)),
    "SKNT": ("speed_mps", ("knot", "kt", "knots"), KNOT_MPS, 0.0, (0.0, 291.0)),  # 150 m/s, the spec's limit
    "SPED": ("speed_mps", ("m/s",), 1.0, 0.0, (0.0, 150.0)),
}
_MONTHS = {
    m: i + 1 for i, m in enumerate(["jan", "feb", "mar", "apr", "may", "jun", "jul", "aug", "sep", "oct", "nov", "dec"])
}


@dataclass(frozen=True)
class _Section:
    title_line: int | None  # 0-based line index of the "Observations at" title
    header_line: int
    rows: tuple[int, int]  # [first, end) line indices of data rows
    indices: dict[str, str]


def looks_like_uwyo(text: str) -> bool:
    """Whether a text holds a TEXT:LIST table header (PRES HGHT ...)."""
    return any(_HEADER.match(_TAG.sub("", line)) for line in text.splitlines()[:400])


def _sections(lines: list[str]) -> list[_Section]:
    out: list[_Section] = []
    i = 0
    title: int | None = None
    while i < len(lines):
        if _TITLE.match(lines[i]):
            title = i
        if not _HEADER.match(lines[i]):
            i += 1
            continue
        header = i
        i += 2  # the units line
        while i < len(lines) and set(lines[i].strip()) <= {"-"} and lines[i].strip():
            i += 1
        first = i
        while i < len(lines) and lines[i].strip() and _INDICES not in lines[i] and not _TITLE.match(lines[i]):
            i += 1
        end = i
        while i < len(lines) and not lines[i].strip():  # saved as text, a blank line comes first
            i += 1
        indices: dict[str, str] = {}
        if i < len(lines) and _INDICES in lines[i]:
            i += 1
            while i < len(lines) and ":" in lines[i] and not _TITLE.match(lines[i]):
                key, _, value = lines[i].partition(":")
                indices[key.strip()] = value.strip()
                i += 1
        out.append(_Section(title, header, (first, end), indices))
        title = None
    return out


def _time(section: _Section, lines: list[str], source: str) -> datetime | None:
    obs = section.indices.get("Observation time")
    if obs:
        try:
            return datetime.strptime(obs, "%y%m%d/%H%M").replace(tzinfo=UTC)
        except ValueError:
            raise WindImportError(source, "Observation time", f"{obs!r}; expected yymmdd/hhmm") from None
    if section.title_line is not None:
        m = _TITLE.match(lines[section.title_line])
        assert m is not None
        month = _MONTHS.get(m["month"].lower())
        if month is not None:
            return datetime(int(m["year"]), month, int(m["day"]), int(m["hour"]), tzinfo=UTC)
    return None


def _float_index(section: _Section, key: str, source: str) -> float | None:
    raw = section.indices.get(key)
    if raw is None:
        return None
    try:
        return float(raw)
    except ValueError:
        raise WindImportError(source, key, f"{raw!r} is not a number") from None


def read_uwyo(
    text: str, source: str, prov: Provenance, *, time_utc: datetime | None = None
) -> tuple[Profile, dict[str, float | None]]:
    """Parse a TEXT:LIST page into a profile (geometric altitudes ASL) and the station's position.

    Parameters
    ----------
    text : the page, HTML or plain text.
    source : the file's name, for errors.
    prov : provenance to fill (station, time, columns, heights, dropped levels).
    time_utc : with several soundings in the page, the one nearest this time is taken.

    Returns
    -------
    the profile, and ``{"latitude_deg", "longitude_deg", "elevation_m"}`` (None where not given).
    """
    lines = [_TAG.sub("", line).rstrip("\r") for line in text.splitlines()]
    sections = _sections(lines)
    if not sections:
        raise WindImportError(source, "header", "no 'PRES HGHT ...' table header; expected a TEXT:LIST sounding")
    times = [_time(s, lines, source) for s in sections]
    if len(sections) > 1:
        if time_utc is None or any(t is None for t in times):
            listed = ", ".join(t.strftime("%Y-%m-%dT%H:%MZ") if t else "?" for t in times)
            raise WindImportError(
                source, "soundings", f"the page holds {len(sections)} soundings ({listed}); pass --time to choose one"
            )
        k = int(np.argmin([abs((t - time_utc).total_seconds()) for t in times if t is not None]))
        prov.warnings.append(
            f"the page holds {len(sections)} soundings: took the one nearest {time_utc:%Y-%m-%dT%H:%MZ}"
        )
    else:
        k = 0
    section, when = sections[k], times[k]

    header = lines[section.header_line]
    units = lines[section.header_line + 1] if section.header_line + 1 < len(lines) else ""
    spans: list[tuple[str, int, int]] = []
    start = 0
    for m in re.finditer(r"\S+", header):
        spans.append((m.group(), start, m.end()))
        start = m.end()
    unit_of = {name: "" for name, _, _ in spans}
    for m in re.finditer(r"\S+", units):
        for name, lo, hi in spans:
            if lo <= m.end() - 1 < hi:
                unit_of[name] = m.group()
    names = [name for name, _, _ in spans]
    if "HGHT" not in names or "DRCT" not in names or not ({"SKNT", "SPED"} & set(names)):
        raise WindImportError(
            source, f"line {section.header_line + 1}", f"columns {names}; expected HGHT, DRCT and SKNT (or SPED)"
        )
    used = [(name, lo, hi) for name, lo, hi in spans if name in _COLUMNS and not (name == "SPED" and "SKNT" in names)]
    for name, _, _ in used:
        if unit_of[name].lower() not in _COLUMNS[name][1]:
            raise WindImportError(
                source,
                f"line {section.header_line + 2}, column {name}",
                f"unit {unit_of[name]!r}; expected {_COLUMNS[name][1][0]!r}",
            )

    first, end = section.rows
    labels = [f"line {i + 1}" for i in range(first, end)]
    raw = np.full((len(used), end - first), np.nan)
    for r, i in enumerate(range(first, end)):
        row = lines[i]
        for c, (name, lo, hi) in enumerate(used):
            field = row[lo:hi].strip()
            if not field:
                continue
            try:
                raw[c, r] = float(field)
            except ValueError:
                raise WindImportError(
                    source, f"line {i + 1}, column {name}", f"{field!r} is not a number; expected a number or a blank"
                ) from None
    if end == first:
        raise WindImportError(source, f"line {first + 1}", "the table has no rows")
    for c, (name, _, _) in enumerate(used):
        lo_v, hi_v = _COLUMNS[name][4]
        check_range(raw[c], lo_v, hi_v, source, labels, f"column {name}")

    lat = _float_index(section, "Station latitude", source)
    lon = _float_index(section, "Station longitude", source)
    elev = _float_index(section, "Station elevation", source)
    prov.levels["in_file"] = end - first
    hght = raw[[n for n, _, _ in used].index("HGHT")]
    keep = np.ones(hght.size, dtype=bool)
    if elev is not None:
        # Surface HGHT equals the station elevation; anything lower is an extrapolated mandatory level.
        keep = ~(hght < elev - 1.0)
        for below in np.flatnonzero(~keep):
            prov.drop(f"below the station elevation ({elev:g} m): extrapolated level not used", labels[below])

    columns: dict[str, np.ndarray] = {}
    for c, (name, _, _) in enumerate(used):
        field_name, _, factor, offset, _ = _COLUMNS[name]
        columns[field_name] = raw[c, keep] * factor + offset
    columns["altitude_m"] = geometric_from_geopotential_m(hght[keep], lat)
    kept_labels = [lab for lab, ok in zip(labels, keep, strict=True) if ok]

    title = _TITLE.match(lines[section.title_line]) if section.title_line is not None else None
    identifier = section.indices.get("Station identifier")
    station_name = title["name"] if title else None
    if station_name and identifier and station_name.startswith(identifier + " "):
        station_name = station_name[len(identifier) + 1 :]
    prov.station = {
        k: v
        for k, v in {
            "number": section.indices.get("Station number") or (title["number"] if title else None),
            "identifier": identifier,
            "name": station_name,
            "latitude_deg": lat,
            "longitude_deg": lon,
            "elevation_m": elev,
        }.items()
        if v is not None
    }
    prov.time_utc = iso_z(when) if when else None
    if when is None:
        prov.warnings.append("no observation time in the page")
    prov.columns_used = [f"{name} ({unit_of[name]})" for name, _, _ in used]
    prov.heights = {
        "in_file": "HGHT: geopotential metres above sea level",
        "converted_to": "geometric metres above sea level",
        "method": method_text(lat),
    }
    return Profile.from_columns(kept_labels, **columns), {
        "latitude_deg": lat,
        "longitude_deg": lon,
        "elevation_m": elev,
    }
