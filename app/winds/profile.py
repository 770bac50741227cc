"""The common profile every importer produces, and the one cleaning every profile goes through.

A `Profile` holds the levels of one column as read: geometric altitude above sea level, wind speed
and direction FROM, and optionally pressure, temperature and humidity; NaN marks a missing value.
`clean_profile` turns it into a `CleanProfile` the same way whatever the format was:

1. levels without a height are dropped; so are levels below the data's own surface (a radiosonde's
   station elevation: the mandatory levels "below ground" are extrapolations, not measurements);
2. levels are sorted by altitude (dropsondes and some exports list them top down);
3. levels closer than 0.5 m in altitude are one level: their values are averaged (wind by its
   east/north components) and the merge is recorded;
4. a level whose pressure does not fall with height is dropped whole (its height is wrong);
5. a temperature that falls faster with height than the autoconvective lapse rate g/Rd = 34.2 K/km
   (plus 0.5 K of reading resolution) means density increasing with height, which the air cannot
   sustain over a measured layer: that temperature (and its humidity) is dropped, the wind kept;
6. a calm (speed 0) with no direction gets direction 0, as WMO code reports a calm (00000);
   a level with a speed but no direction, or no speed, is not used for the wind.

Each of these is written into the import's provenance with the levels it touched.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields, replace

import numpy as np
import numpy.typing as npt

from app.engine.atmosphere import G0_MPS2, M0_KG_PER_MOL, R_STAR_J_PER_MOL_K
from app.winds.errors import WindImportError
from app.winds.provenance import Provenance

FloatArray = npt.NDArray[np.float64]

KNOT_MPS = 1852.0 / 3600.0
"""One knot (international nautical mile per hour), m/s."""
FOOT_M = 0.3048
"""One international foot, m."""
ZERO_CELSIUS_K = 273.15
DUPLICATE_TOLERANCE_M = 0.5
AUTOCONVECTIVE_LAPSE_K_PER_M = G0_MPS2 / (R_STAR_J_PER_MOL_K / M0_KG_PER_MOL)
"""g / Rd = 0.03416 K/m: the lapse rate at which density is constant with height."""
TEMPERATURE_RESOLUTION_K = 0.5
MAX_WIND_LEVELS = 500
"""The spec's wind table holds at most 500 rows; denser soundings (1 s data) are thinned to it."""
_THERMO = ("temperature_k", "dewpoint_k", "relative_humidity_pct", "mixing_ratio_kg_kg", "specific_humidity_kg_kg")


@dataclass(frozen=True)
class Profile:
    """Levels of one column as read (any order), NaN where a value is missing.

    Attributes
    ----------
    altitude_m : geometric altitude above sea level, m.
    speed_mps : horizontal wind speed, m/s.
    direction_from_deg : direction the wind blows FROM, degrees clockwise from north.
    pressure_pa, temperature_k, dewpoint_k : optional thermodynamics (all NaN when absent).
    relative_humidity_pct, mixing_ratio_kg_kg, specific_humidity_kg_kg : other humidity measures.
    labels : where each level came from ("line 14", "850 hPa"), for provenance and errors.
    """

    altitude_m: FloatArray
    speed_mps: FloatArray
    direction_from_deg: FloatArray
    pressure_pa: FloatArray
    temperature_k: FloatArray
    dewpoint_k: FloatArray
    relative_humidity_pct: FloatArray
    mixing_ratio_kg_kg: FloatArray
    specific_humidity_kg_kg: FloatArray
    labels: tuple[str, ...]

    @classmethod
    def from_columns(cls, labels: list[str] | tuple[str, ...], **columns: npt.ArrayLike | None) -> Profile:
        """A profile from the columns a format has; the others are NaN."""
        n = len(labels)
        values: dict[str, FloatArray] = {}
        for f in fields(cls):
            if f.name == "labels":
                continue
            col = columns.pop(f.name, None)
            arr = np.full(n, np.nan) if col is None else np.asarray(col, dtype=np.float64).reshape(-1)
            if arr.size != n:
                raise ValueError(f"column {f.name} has {arr.size} values for {n} levels")
            values[f.name] = arr
        if columns:
            raise TypeError(f"unknown profile columns: {sorted(columns)}")
        return cls(labels=tuple(labels), **values)

    def take(self, index: npt.NDArray[np.intp]) -> Profile:
        """The levels at ``index``, in that order."""
        arrays = {f.name: getattr(self, f.name)[index] for f in fields(self) if f.name != "labels"}
        return Profile(labels=tuple(self.labels[i] for i in index), **arrays)

    @property
    def size(self) -> int:
        return len(self.labels)


@dataclass(frozen=True)
class CleanProfile:
    """A cleaned profile: wind levels (strictly increasing altitude) and the full cleaned column."""

    wind_altitude_m: FloatArray
    wind_speed_mps: FloatArray
    wind_direction_from_deg: FloatArray
    column: Profile

    def wind_dict(self) -> dict[str, list[float]]:
        """The spec's ``wind`` object."""
        return {
            "altitudes_m": [round(float(x), 2) for x in self.wind_altitude_m],
            "speed_mps": [round(float(x), 3) for x in self.wind_speed_mps],
            "direction_from_deg": [round(float(x), 2) for x in self.wind_direction_from_deg],
        }


def speed_direction_from_components(east_mps: npt.ArrayLike, north_mps: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Speed (m/s) and direction FROM (deg, in [0, 360)) of east/north wind components; calm -> 0 deg."""
    u = np.asarray(east_mps, dtype=np.float64)
    v = np.asarray(north_mps, dtype=np.float64)
    speed = np.hypot(u, v)
    direction = np.degrees(np.arctan2(-u, -v)) % 360.0
    return speed, np.where(speed > 0.0, direction, 0.0)


def thin_indices(altitude_m: FloatArray, max_levels: int) -> npt.NDArray[np.intp]:
    """At most ``max_levels`` indices of increasing altitudes, evenly spread in altitude, ends kept.

    For each of ``max_levels`` evenly spaced altitudes the first level at or above it is kept, so a
    table that is already small enough comes back whole.
    """
    if altitude_m.size <= max_levels:
        return np.arange(altitude_m.size)
    targets = np.linspace(altitude_m[0], altitude_m[-1], max_levels)
    return np.unique(np.minimum(np.searchsorted(altitude_m, targets), altitude_m.size - 1))


def _merge_duplicates(p: Profile, prov: Provenance) -> Profile:
    """Levels closer than DUPLICATE_TOLERANCE_M (p sorted by altitude) become one, values averaged."""
    z = p.altitude_m
    group = np.concatenate([[0], np.cumsum(np.diff(z) >= DUPLICATE_TOLERANCE_M)])
    if group[-1] == z.size - 1:
        return p
    from app.engine.wind import wind_components_mps

    east, north = wind_components_mps(p.speed_mps, np.where(p.speed_mps == 0.0, 0.0, p.direction_from_deg))
    columns: dict[str, list[float]] = {f.name: [] for f in fields(p) if f.name != "labels"}
    labels: list[str] = []
    n_groups = int(group[-1]) + 1
    for g in range(n_groups):
        members = np.flatnonzero(group == g)
        labels.append("+".join(p.labels[i] for i in members))
        if members.size == 1:
            for name in columns:
                columns[name].append(float(getattr(p, name)[members[0]]))
            continue
        prov.drop("duplicate height: levels merged (mean of the values given; wind by components)", labels[-1])
        for name in columns:
            if name in ("speed_mps", "direction_from_deg"):
                continue
            vals = getattr(p, name)[members]
            columns[name].append(float(np.mean(vals[np.isfinite(vals)])) if np.isfinite(vals).any() else np.nan)
        ok = np.isfinite(east[members]) & np.isfinite(north[members])
        if ok.any():
            s, d = speed_direction_from_components(east[members][ok].mean(), north[members][ok].mean())
            columns["speed_mps"].append(float(s))
            columns["direction_from_deg"].append(float(d))
        else:
            columns["speed_mps"].append(np.nan)
            columns["direction_from_deg"].append(np.nan)
    return Profile.from_columns(labels, **columns)


def _inconsistent_levels(z: FloatArray, values: FloatArray, bad_layer: Callable[[int, int], bool]) -> list[int]:
    """Indices to drop so that no two consecutive kept levels form a bad layer.

    For a bad layer (a, b) the level whose removal makes its other neighbour consistent is dropped;
    when either would do, an end level goes first (a surface reading heated by the ground, the last
    reading of a failing sonde), else the one further from the line through its two neighbours.
    """
    kept = [int(i) for i in np.flatnonzero(np.isfinite(values))]
    dropped: list[int] = []
    while True:
        k = next((k for k in range(len(kept) - 1) if bad_layer(kept[k], kept[k + 1])), None)
        if k is None:
            return sorted(dropped)
        a, b = kept[k], kept[k + 1]
        drop_a_ok = k == 0 or not bad_layer(kept[k - 1], b)
        drop_b_ok = k + 2 == len(kept) or not bad_layer(a, kept[k + 2])
        if drop_a_ok != drop_b_ok:
            victim = a if drop_a_ok else b
        elif k == 0:
            victim = a
        elif k + 2 == len(kept):
            victim = b
        else:

            def off_line(i: int, lo: int, hi: int) -> float:
                f = (z[i] - z[lo]) / (z[hi] - z[lo])
                return abs(values[i] - (values[lo] + f * (values[hi] - values[lo])))

            victim = a if off_line(a, kept[k - 1], b) >= off_line(b, a, kept[k + 2]) else b
        kept.remove(victim)
        dropped.append(victim)


def clean_profile(
    p: Profile, prov: Provenance, *, surface_m: float | None = None, source: str = "file"
) -> CleanProfile:
    """Clean a profile as the module docstring says; WindImportError if fewer than two wind levels remain."""
    keep = np.isfinite(p.altitude_m)
    for i in np.flatnonzero(~keep):
        prov.drop("no height: level not used", p.labels[i])
    if surface_m is not None:
        below = keep & (p.altitude_m < surface_m - 1.0)
        for i in np.flatnonzero(below):
            prov.drop(f"below the surface ({surface_m:.0f} m): level not used", p.labels[i])
        keep &= ~below
    p = p.take(np.flatnonzero(keep))
    prov.levels.setdefault("in_file", len(keep))

    order = np.argsort(p.altitude_m, kind="stable")
    if p.size > 1 and np.any(np.diff(p.altitude_m) < 0):
        descending = bool(np.all(np.diff(p.altitude_m) <= 0))
        prov.warnings.append(
            "levels were listed top down: sorted by altitude"
            if descending
            else "levels were out of order: sorted by altitude"
        )
    p = _merge_duplicates(p.take(order), prov)

    z = p.altitude_m
    log_p = np.log(np.where(p.pressure_pa > 0.0, p.pressure_pa, np.nan))
    bad_pressure = _inconsistent_levels(z, log_p, lambda a, b: bool(log_p[b] >= log_p[a]))
    for j in bad_pressure:
        prov.drop("pressure does not fall with height: level not used", p.labels[j])
    if bad_pressure:
        p = p.take(np.setdiff1d(np.arange(p.size), bad_pressure))
        z = p.altitude_m

    t = p.temperature_k

    def too_steep(a: int, b: int) -> bool:
        return bool(t[a] - t[b] > AUTOCONVECTIVE_LAPSE_K_PER_M * (z[b] - z[a]) + TEMPERATURE_RESOLUTION_K)

    junk = _inconsistent_levels(z, t, too_steep)
    if junk:
        cleared = {name: getattr(p, name).copy() for name in _THERMO}
        for j in junk:
            prov.drop(
                "superadiabatic beyond the autoconvective lapse rate (34.2 K/km): temperature and humidity not used",
                p.labels[j],
            )
            for arr in cleared.values():
                arr[j] = np.nan
        p = replace(p, **cleared)

    speed = p.speed_mps
    direction = p.direction_from_deg
    calm_no_dir = (speed == 0.0) & ~np.isfinite(direction)
    for i in np.flatnonzero(calm_no_dir):
        prov.drop("calm with no direction: direction set to 0 (WMO calm)", p.labels[i])
    direction = np.where(calm_no_dir, 0.0, direction)
    has_wind = np.isfinite(speed) & np.isfinite(direction)
    for i in np.flatnonzero(~has_wind):
        prov.drop("no wind (speed or direction missing): not used for the wind", p.labels[i])
    prov.levels["wind"] = int(has_wind.sum())
    if has_wind.sum() < 2:
        raise WindImportError(
            source,
            "levels",
            f"{int(has_wind.sum())} usable wind level(s) after cleaning; expected at least two levels "
            "with a height, a speed and a direction",
        )
    keep = np.flatnonzero(has_wind)
    if keep.size > MAX_WIND_LEVELS:
        keep = keep[thin_indices(z[keep], MAX_WIND_LEVELS)]
        prov.warnings.append(
            f"{int(has_wind.sum())} wind levels thinned to {keep.size}, evenly in altitude (the spec's table takes "
            f"{MAX_WIND_LEVELS})"
        )
        prov.levels["wind"] = int(keep.size)
    z_wind = z[keep]
    prov.held.append(
        f"wind held below {z_wind[0]:.0f} m and above {z_wind[-1]:.0f} m (the lowest and highest wind levels)"
    )
    return CleanProfile(z_wind, speed[keep], direction[keep] % 360.0, p)


def check_range(
    values: FloatArray, lo: float, hi: float, source: str, labels: tuple[str, ...] | list[str], what: str
) -> None:
    """WindImportError naming the first level whose ``what`` lies outside [lo, hi] (NaN passes: missing)."""
    bad = np.flatnonzero(np.isfinite(values) & ((values < lo) | (values > hi)))
    if bad.size:
        i = int(bad[0])
        raise WindImportError(source, f"{labels[i]}, {what}", f"{values[i]:g} is outside the expected [{lo:g}, {hi:g}]")
