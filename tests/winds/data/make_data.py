"""Writes the test files in this folder (run: .venv/bin/python tests/winds/data/make_data.py).

Independent of app.winds on purpose: heights are integrated here with the hypsometric equation and
the gridded fields are analytic, so the importers are checked against values they did not produce.
The sounding is a representative winter night profile over Inner Mongolia (surface inversion,
north-westerly jet near 270 hPa), NOT a real observation: see README.md.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
G0 = 9.80665
RD = 8.31432 / 0.0289644
EPS = 18.01528 / 28.9644

# PRES hPa, TEMP C, DWPT C (None = missing), DRCT deg, SKNT knot (None = missing)
SOUNDING: list[tuple[float, float | None, float | None, int | None, int | None]] = [
    (907.0, -17.9, -21.6, 300, 4),
    (900.0, -15.1, -19.0, 305, 6),
    (885.0, -11.6, -17.6, 310, 10),
    (850.0, -12.9, -20.9, 305, 17),
    (820.0, None, None, 300, 21),
    (800.0, -15.3, -24.3, 300, 23),
    (780.0, -16.5, -27.5, 295, 25),
    (700.0, -21.5, -31.5, 290, 31),
    (650.0, -25.1, -35.1, 285, 36),
    (600.0, -28.9, -38.9, 285, 42),
    (550.0, -33.1, -43.1, 280, 47),
    (500.0, -37.7, -47.7, 280, 53),
    (450.0, -42.5, -51.5, 280, 60),
    (400.0, -47.9, -55.9, 275, 68),
    (350.0, -53.5, -60.5, 275, 78),
    (300.0, -57.9, None, 275, 88),
    (270.0, -59.9, None, 275, 92),
    (250.0, -58.7, None, 275, 90),
    (225.0, -57.3, None, None, None),
    (200.0, -57.5, None, 270, 80),
    (175.0, -58.1, None, 270, 70),
    (150.0, -58.9, None, 270, 62),
    (125.0, -59.5, None, 265, 52),
    (100.0, -60.3, None, 265, 40),
    (85.0, -61.3, None, 260, 30),
    (70.0, -62.1, None, 255, 22),
    (50.0, -61.5, None, 250, 15),
    (40.0, -60.1, None, 245, 12),
    (30.0, -58.9, None, 240, 10),
    (25.0, -57.5, None, None, None),
    (20.0, -56.1, None, 90, 5),
]
STATION = {"number": "53068", "id": "ZBER", "name": "Erenhot", "lat": 43.65, "lon": 112.00, "elev": 966.0}


def es_hpa(t_c: float) -> float:
    return 6.112 * math.exp(17.67 * t_c / (t_c + 243.5))


def heights(rows: list[tuple], surface_m: float) -> list[float]:
    """Geopotential heights by the hypsometric equation from the surface, interpolating T where missing."""
    p = np.array([r[0] for r in rows])
    t = np.array([np.nan if r[1] is None else r[1] + 273.15 for r in rows])
    ok = np.isfinite(t)
    t = np.interp(np.log(p), np.log(p[ok])[::-1], t[ok][::-1])
    e = np.array([0.0 if r[2] is None else es_hpa(r[2]) for r in rows])
    tv = t / (1.0 - e / p * (1.0 - EPS))
    z = [surface_m]
    for i in range(1, len(rows)):
        z.append(z[-1] + RD / G0 * 0.5 * (tv[i - 1] + tv[i]) * math.log(p[i - 1] / p[i]))
    return z


def below_ground(surface_p: float, surface_t: float, surface_m: float) -> list[tuple[float, float]]:
    """UWYO's extrapolated mandatory levels under a high station: (PRES, HGHT) only."""
    out = []
    for p in (1000.0, 925.0):
        if p > surface_p:
            out.append((p, surface_m - RD / G0 * (surface_t + 273.15) * math.log(p / surface_p)))
    return out


def fmt(value: float | None, spec: str) -> str:
    return " " * 7 if value is None else format(format(value, spec), ">7")


def row_text(p: float, z: float, t: float | None, td: float | None, d: int | None, s: int | None) -> str:
    cells = [fmt(p, ".1f"), fmt(round(z), "d")]
    if t is None:
        cells += [" " * 7] * 4
        thermo: list[str] = [" " * 7] * 3
    else:
        cells.append(fmt(t, ".1f"))
        if td is None:
            cells += [" " * 7] * 3
            r = 0.0
        else:
            e = es_hpa(td)
            r = EPS * e / (p - e)
            cells += [fmt(td, ".1f"), fmt(round(100.0 * e / es_hpa(t)), "d"), fmt(1000.0 * r, ".2f")]
        theta = (t + 273.15) * (1000.0 / p) ** 0.2857
        thte = theta * math.exp(2.5e6 * r / (1004.0 * (t + 273.15)))
        thermo = [fmt(theta, ".1f"), fmt(thte, ".1f"), fmt(theta * (1 + 0.61 * r), ".1f")]
    cells += [fmt(d, "d"), fmt(s, "d"), *thermo]
    return "".join(cells).rstrip()


HEADER = (
    "-----------------------------------------------------------------------------\n"
    "   PRES   HGHT   TEMP   DWPT   RELH   MIXR   DRCT   SKNT   THTA   THTE   THTV\n"
    "    hPa     m      C      C      %    g/kg    deg   knot     K      K      K \n"
    "-----------------------------------------------------------------------------\n"
)


def section(rows: list[tuple], when: tuple[int, int, int, str], html: bool, elev: float = STATION["elev"]) -> str:
    hour, day, year, mon = when
    z = heights(rows, elev)
    lines = [fmt(p, ".1f") + fmt(round(zz), "d") for p, zz in below_ground(rows[0][0], rows[0][1], elev)]
    lines += [row_text(r[0], zz, r[1], r[2], r[3], r[4]) for r, zz in zip(rows, z, strict=False)]
    title = f"{STATION['number']} {STATION['id']} {STATION['name']} Observations at {hour:02d}Z {day:02d} {mon} {year}"
    month = ["Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec"].index(mon) + 1
    obs = f"{year % 100:02d}{month:02d}{day:02d}/{hour:02d}00"
    info = [
        ("Station identifier", STATION["id"]),
        ("Station number", STATION["number"]),
        ("Observation time", obs),
        ("Station latitude", f"{STATION['lat']:.2f}"),
        ("Station longitude", f"{STATION['lon']:.2f}"),
        ("Station elevation", f"{elev:.1f}"),
        ("Showalter index", "17.45"),
        ("Lifted index", "20.13"),
        ("Precipitable water [mm] for entire sounding", "2.61"),
    ]
    block = "\n".join(f"{k:>43}: {v}" for k, v in info)
    if html:
        return (
            f"<H2>{title}</H2>\n<PRE>\n{HEADER}" + "\n".join(lines) + "\n"
            "</PRE><H3>Station information and sounding indices</H3><PRE>\n" + block + "\n</PRE>\n"
        )
    return f"{title}\n\n{HEADER}" + "\n".join(lines) + "\n\nStation information and sounding indices\n" + block + "\n"


def page(*sections: str) -> str:
    return (
        '<HTML>\n<TITLE>University of Wyoming - Radiosonde Data</TITLE>\n<BODY BGCOLOR="white">\n'
        + "".join(sections)
        + '<P>Description of the \n<A HREF="/upperair/columns.html">sounding columns and indices</A>.\n</BODY></HTML>\n'
    )


def write_soundings() -> None:
    dec16_12 = (12, 16, 2020, "Dec")
    (HERE / "uwyo_53068_2020121612.html").write_text(page(section(SOUNDING, dec16_12, html=True)))
    # A page of two soundings (00Z and 12Z): the importer needs --time to choose.
    night = [(p, None if t is None else t - 2.0, td if td is None else td - 2.0, d, s) for p, t, td, d, s in SOUNDING]
    (HERE / "uwyo_53068_two_soundings.html").write_text(
        page(section(night, (0, 16, 2020, "Dec"), html=True), section(SOUNDING, dec16_12, html=True))
    )
    # Plain text as saved from the browser, listed top down (as a dropsonde file would be).
    text = section(SOUNDING, dec16_12, html=False)
    head, _, rest = text.partition(HEADER)
    rows, _, tail = rest.partition("\n\n")
    (HERE / "uwyo_descending.txt").write_text(head + HEADER + "\n".join(rows.splitlines()[::-1]) + "\n\n" + tail)
    # A balloon that burst at 500 hPa (about 5.5 km): stops below an 11 km deployment.
    (HERE / "uwyo_stops_at_500hpa.txt").write_text(section(SOUNDING[:12], dec16_12, html=False))
    # Junk rows: a surface reading 13 K too warm (sensor heated on the pad), a cold spike at 550 hPa.
    junk = list(SOUNDING)
    junk[0] = (907.0, -5.0, -9.0, 300, 4)
    junk[10] = (550.0, -60.0, -65.0, 280, 47)
    (HERE / "uwyo_superadiabatic.txt").write_text(section(junk, dec16_12, html=False))
    # Calms: no direction with a zero speed, and a WMO calm (0 deg, 0 kt); a row given twice, and
    # two rows at one height with different winds.
    calm = list(SOUNDING[:10])
    calm[0] = (907.0, -17.9, -21.6, None, 0)
    calm[1] = (900.0, -15.1, -19.0, 0, 0)
    text = section(calm, dec16_12, html=False)
    lines = text.splitlines()
    i700 = next(i for i, line in enumerate(lines) if line.startswith("  700.0"))
    twin = lines[i700][:42] + fmt(292, "d") + fmt(35, "d") + lines[i700][56:]
    lines[i700 + 1 : i700 + 1] = [lines[i700], twin]
    (HERE / "uwyo_calm_and_duplicates.txt").write_text("\n".join(lines) + "\n")


def write_csv() -> None:
    # The US Standard Atmosphere 1976, geometric altitude, from its published tables (NOAA-S/T 76-1562,
    # Table I): temperature, pressure; the density column is the table's, used as the reference.
    table = [
        (0, 288.150, 101325.0, 1.2250),
        (1000, 281.651, 89876.0, 1.1117),
        (2000, 275.154, 79501.0, 1.0066),
        (3000, 268.659, 70121.0, 0.90925),
        (4000, 262.166, 61660.0, 0.81935),
        (5000, 255.676, 54048.0, 0.73643),
        (6000, 249.187, 47217.0, 0.66011),
        (7000, 242.700, 41105.0, 0.59002),
        (8000, 236.215, 35651.0, 0.52579),
        (9000, 229.733, 30800.0, 0.46706),
        (10000, 223.252, 26500.0, 0.41351),
        (11000, 216.774, 22700.0, 0.36480),
        (12000, 216.650, 19399.0, 0.31194),
    ]
    lines = [
        "# reference: ASL geometric",
        "# station: USSA76 tables (NOAA-S/T 76-1562)",
        "altitude_m,speed_mps,direction_deg,pressure_pa,temperature_k,density_table_kg_m3",
    ]
    lines += [f"{z},{5 + z / 1000:.1f},270,{p},{t},{rho}" for z, t, p, rho in table]
    (HERE / "ussa76_table.csv").write_text("\n".join(lines) + "\n")
    # The same sounding as the UWYO page, in feet above ground and knots, with the time and place.
    z = heights(SOUNDING, STATION["elev"])
    rows = [
        "# reference: AGL geopotential",
        "# station: Erenhot 53068 (representative values)",
        "# time: 2020-12-16T12:00:00Z",
        f"# latitude_deg: {STATION['lat']}",
        f"# longitude_deg: {STATION['lon']}",
        f"# ground_m: {STATION['elev']}",
        "height_ft,speed_kt,direction_deg,pressure_hpa,temperature_c,dewpoint_c,remark",
    ]
    for r, zz in zip(SOUNDING, z, strict=False):
        cells = [
            f"{(zz - STATION['elev']) / 0.3048:.1f}",
            "" if r[4] is None else str(r[4]),
            "" if r[3] is None else str(r[3]),
            f"{r[0]}",
            "" if r[1] is None else f"{r[1]}",
            "" if r[2] is None else f"{r[2]}",
            "sig" if r[0] % 50 else "mandatory",
        ]
        rows.append(",".join(cells))
    (HERE / "profile_agl_ft_kt.csv").write_text("\n".join(rows) + "\n")
    # u/v components, geometric heights above sea level, no thermodynamics.
    uv = ["# reference: ASL geometric", "altitude_m,u_mps,v_mps"]
    for alt, u, v in ((1000, 3.0, -4.0), (3000, 10.0, 0.0), (6000, 0.0, 0.0), (9000, -20.0, 20.0)):
        uv.append(f"{alt},{u},{v}")
    (HERE / "profile_uv.csv").write_text("\n".join(uv) + "\n")


# Analytic gridded fields: every variable is linear in latitude, longitude and time on each level,
# so bilinear-in-space, linear-in-time interpolation must reproduce the formula exactly.
LEVELS_HPA = np.array([1000.0, 925.0, 850.0, 700.0, 500.0, 300.0, 250.0, 200.0])
BASE_Z_M = np.array([110.0, 760.0, 1460.0, 3010.0, 5570.0, 9160.0, 10360.0, 11790.0])
BASE_T_K = np.array([266.0, 262.0, 260.0, 251.0, 235.0, 216.0, 215.0, 216.0])
BASE_U = np.array([2.0, 5.0, 9.0, 15.0, 25.0, 40.0, 45.0, 38.0])
BASE_V = np.array([-1.0, -2.0, -3.0, -4.0, -6.0, -8.0, -7.0, -5.0])


def analytic(name: str, lat: float, lon: float, hours: float) -> np.ndarray:
    """The fields of the synthetic ERA5/GFS files at a point, hours since 2020-12-16T00Z."""
    dlat, dlon = lat - 42.0, lon - 111.5
    if name == "u":
        return BASE_U + 0.8 * dlat - 0.5 * dlon + 0.1 * hours
    if name == "v":
        return BASE_V + 0.3 * dlat + 0.6 * dlon - 0.05 * hours
    if name == "t":
        return BASE_T_K - 0.7 * dlat + 0.2 * dlon + 0.02 * hours
    if name == "gh":
        return BASE_Z_M - 12.0 * dlat + 4.0 * dlon + 0.5 * hours
    if name == "q":
        return np.full(LEVELS_HPA.size, 1.0e-3) * np.exp(-(BASE_Z_M - 110.0) / 2500.0) * (1.0 + 0.01 * dlat)
    if name == "r":
        return np.full(LEVELS_HPA.size, 60.0) + 2.0 * dlat - 1.0 * dlon
    raise KeyError(name)


def write_netcdf() -> None:
    import xarray as xr

    lats = np.array([43.0, 42.5, 42.0, 41.5])  # descending, as ERA5 delivers
    lons = np.array([111.0, 111.5, 112.0])
    hours = np.array([12.0, 18.0])
    times = np.datetime64("2020-12-16T00:00") + (hours * 3600).astype("timedelta64[s]")

    def field(name: str) -> np.ndarray:
        out = np.empty((hours.size, LEVELS_HPA.size, lats.size, lons.size), dtype=np.float32)
        for k, h in enumerate(hours):
            for i, la in enumerate(lats):
                for j, lo in enumerate(lons):
                    out[k, :, i, j] = analytic(name, la, lo, h)
        return out

    dims = ("valid_time", "pressure_level", "latitude", "longitude")
    meta = {
        "z": ("geopotential", "m**2 s**-2", "Geopotential", 129),
        "t": ("air_temperature", "K", "Temperature", 130),
        "q": ("specific_humidity", "kg kg**-1", "Specific humidity", 133),
        "r": ("relative_humidity", "%", "Relative humidity", 157),
        "u": ("eastward_wind", "m s**-1", "U component of wind", 131),
        "v": ("northward_wind", "m s**-1", "V component of wind", 132),
    }
    data = {}
    for name, (std, units, long, pid) in meta.items():
        values = field("gh") * G0 if name == "z" else field(name)
        data[name] = (dims, values, {"standard_name": std, "units": units, "long_name": long, "GRIB_paramId": pid})
    ds = xr.Dataset(
        data,
        coords={
            "number": (
                (),
                0,
                {"long_name": "ensemble member numerical id", "units": "1", "standard_name": "realization"},
            ),
            "valid_time": (
                "valid_time",
                times.astype("datetime64[ns]"),
                {"long_name": "time", "standard_name": "time"},
            ),
            "pressure_level": (
                "pressure_level",
                LEVELS_HPA,
                {"units": "hPa", "long_name": "pressure", "stored_direction": "decreasing"},
            ),
            "latitude": ("latitude", lats, {"units": "degrees_north", "standard_name": "latitude"}),
            "longitude": ("longitude", lons, {"units": "degrees_east", "standard_name": "longitude"}),
            "expver": ("valid_time", np.array(["0001", "0001"]), {}),
        },
        attrs={
            "GRIB_centre": "ecmf",
            "institution": "European Centre for Medium-Range Weather Forecasts",
            "Conventions": "CF-1.7",
            "history": "synthetic ERA5-layout test file (tests/winds/data/make_data.py)",
        },
    )
    ds.to_netcdf(
        HERE / "era5_pressure_levels.nc", engine="netcdf4", encoding={v: {"zlib": True, "complevel": 1} for v in meta}
    )

    # An ensemble: 5 members, each the base column turned by a known angle and scaled by a known factor.
    rot_deg = np.array([-10.0, -5.0, 0.0, 5.0, 10.0])
    scale = np.array([0.9, 0.95, 1.0, 1.05, 1.1])
    u0, v0 = field("u")[:1], field("v")[:1]
    members_u, members_v = [], []
    for d, s in zip(rot_deg, scale, strict=False):
        c, sn = math.cos(math.radians(d)), math.sin(math.radians(d))
        # Turning the FROM direction clockwise by d turns the wind vector clockwise by d.
        members_u.append(s * (c * u0 + sn * v0))
        members_v.append(s * (-sn * u0 + c * v0))
    edims = ("number", "valid_time", "pressure_level", "latitude", "longitude")
    ens = xr.Dataset(
        {
            "u": (edims, np.array(members_u, dtype=np.float32), {"units": "m s**-1", "standard_name": "eastward_wind"}),
            "v": (
                edims,
                np.array(members_v, dtype=np.float32),
                {"units": "m s**-1", "standard_name": "northward_wind"},
            ),
            "gh": (
                edims,
                np.repeat(field("gh")[:1][None], 5, axis=0),
                {"units": "gpm", "standard_name": "geopotential_height"},
            ),
            "t": (
                edims,
                np.repeat(field("t")[:1][None], 5, axis=0),
                {"units": "K", "standard_name": "air_temperature"},
            ),
        },
        coords={
            "number": ("number", np.arange(5)),
            "valid_time": ("valid_time", times[:1].astype("datetime64[ns]")),
            "pressure_level": ("pressure_level", LEVELS_HPA, {"units": "hPa"}),
            "latitude": ("latitude", lats, {"units": "degrees_north"}),
            "longitude": ("longitude", lons, {"units": "degrees_east"}),
        },
        attrs={
            "title": "synthetic 5-member ensemble (tests/winds/data/make_data.py)",
            "rotations_deg": rot_deg,
            "scales": scale,
        },
    )
    ens.to_netcdf(HERE / "ensemble_members.nc", engine="netcdf4")


def write_grib() -> None:
    import eccodes

    lats = np.array([43.0, 42.5, 42.0, 41.5])
    lons = np.array([111.0, 111.5, 112.0])
    path = HERE / "gfs_pressure_levels.grib2"
    with open(path, "wb") as out:
        for step in (0, 6):
            for level_i, level in enumerate(LEVELS_HPA):
                for short, name in (("u", "u"), ("v", "v"), ("t", "t"), ("gh", "gh"), ("r", "r")):
                    h = eccodes.codes_grib_new_from_samples("GRIB2")
                    for key, value in (
                        ("centre", "kwbc"),
                        ("dataDate", 20201216),
                        ("dataTime", 1200),
                        ("gridType", "regular_ll"),
                        ("Ni", lons.size),
                        ("Nj", lats.size),
                        ("latitudeOfFirstGridPointInDegrees", lats[0]),
                        ("longitudeOfFirstGridPointInDegrees", lons[0]),
                        ("latitudeOfLastGridPointInDegrees", lats[-1]),
                        ("longitudeOfLastGridPointInDegrees", lons[-1]),
                        ("iDirectionIncrementInDegrees", 0.5),
                        ("jDirectionIncrementInDegrees", 0.5),
                        ("jScansPositively", 0),
                        ("typeOfLevel", "isobaricInhPa"),
                        ("level", int(level)),
                        ("shortName", short),
                        ("stepUnits", 1),
                        ("forecastTime", step),
                        ("bitsPerValue", 24),
                    ):
                        eccodes.codes_set(h, key, value)
                    values = np.array([[analytic(name, la, lo, 12.0 + step)[level_i] for lo in lons] for la in lats])
                    eccodes.codes_set_values(h, values.ravel())
                    eccodes.codes_write(h, out)
                    eccodes.codes_release(h)


if __name__ == "__main__":
    write_soundings()
    write_csv()
    write_netcdf()
    write_grib()
    print("written:", sorted(p.name for p in HERE.iterdir() if p.suffix != ".py"))
