"""University of Wyoming TEXT:LIST soundings, including the awkward rows real ones have."""

from __future__ import annotations

import hashlib
import math
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.engine.atmosphere import G0_MPS2
from app.winds import ImportOptions, WindImportError, import_bytes, import_file
from app.winds.heights import geopotential_from_geometric_m

KT = 1852.0 / 3600.0


def _rows(path: Path) -> list[list[str]]:
    """The table's rows as fixed 7-character fields (the test's own reading of the format)."""
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip().startswith("PRES")) + 3
    out = []
    for line in lines[start:]:
        if not line.strip() or "Station information" in line:
            break
        out.append([line[k : k + 7].strip() for k in range(0, 77, 7)])
    return out


def _dropped(result: dict[str, Any], word: str) -> list[str]:
    return [lvl for d in result["provenance"].get("dropped", []) if word in d["reason"] for lvl in d["levels"]]


def test_sounding_imports_with_units_heights_and_provenance(data_dir: Path) -> None:
    path = data_dir / "uwyo_53068_2020121612.html"
    result = import_file(path).to_dict()
    wind, prov = result["wind"], result["provenance"]
    rows = [r for r in _rows(path) if r[6] and r[7]]  # rows with a direction and a speed
    rows = [r for r in rows if float(r[1]) >= 966.0]
    assert len(wind["altitudes_m"]) == len(rows)
    assert wind["speed_mps"] == pytest.approx([int(r[7]) * KT for r in rows], abs=1e-3)
    assert wind["direction_from_deg"] == pytest.approx([float(r[6]) for r in rows])
    # HGHT is geopotential: converted to geometric with the station latitude, so each altitude is
    # above its HGHT by the gravity and sphere correction, and converts back exactly.
    hght = np.array([float(r[1]) for r in rows])
    alt = np.array(wind["altitudes_m"])
    assert np.all(np.diff(alt) > 0)
    assert geopotential_from_geometric_m(alt, 43.65) == pytest.approx(hght, abs=0.01)
    assert alt[-1] - hght[-1] > 30.0  # 25.6 km: about 100 m of difference
    assert prov["station"] == {
        "number": "53068",
        "identifier": "ZBER",
        "name": "Erenhot",
        "latitude_deg": 43.65,
        "longitude_deg": 112.0,
        "elevation_m": 966.0,
    }
    assert prov["time_utc"] == "2020-12-16T12:00:00Z"
    assert prov["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert prov["heights"]["in_file"].startswith("HGHT: geopotential")
    # The mandatory levels below the station (1000 and 925 hPa) are not measurements.
    assert len(_dropped(result, "below the station elevation")) == 2
    assert len(_dropped(result, "no wind")) == 2  # 225 and 25 hPa carry no wind
    assert result["atmosphere"]["model"] == "profile"


def test_density_is_hydrostatic_with_the_soundings_own_pressures(data_dir: Path) -> None:
    """dp = -rho g0 dH layer by layer: the density agrees with the pressures and heights it came with."""
    path = data_dir / "uwyo_53068_2020121612.html"
    atm = import_file(path).to_dict()["atmosphere"]
    rows = [r for r in _rows(path) if r[2] and float(r[1]) >= 966.0]
    hght = np.array([float(r[1]) for r in rows])
    p = np.array([float(r[0]) for r in rows]) * 100.0
    z = np.array(atm["altitudes_m"])
    rho = np.array(atm["density_kg_m3"])
    h_table = geopotential_from_geometric_m(z, 43.65)
    idx = [int(np.argmin(np.abs(h_table - h))) for h in hght]
    assert h_table[idx] == pytest.approx(hght, abs=0.01)  # every measured row is in the table
    rho_levels = rho[idx]
    # Layer by layer: (p1 - p2) / (g0 (H2 - H1)) equals the log-mean density within 0.5 %.
    dp = -np.diff(p)
    dh = np.diff(hght)
    rho_layer = dp / (G0_MPS2 * dh)
    rho_mean = np.sqrt(rho_levels[:-1] * rho_levels[1:])
    thick = dh > 50.0  # integer metres: thin layers cannot resolve 0.5 %
    assert np.max(np.abs(rho_layer[thick] / rho_mean[thick] - 1.0)) < 0.005


def test_a_page_of_two_soundings_needs_a_time(data_dir: Path) -> None:
    path = data_dir / "uwyo_53068_two_soundings.html"
    with pytest.raises(WindImportError, match="2 soundings") as err:
        import_file(path)
    assert "--time" in err.value.message
    at_12 = import_file(path, ImportOptions(time_utc=datetime(2020, 12, 16, 11, tzinfo=UTC))).to_dict()
    at_00 = import_file(path, ImportOptions(time_utc=datetime(2020, 12, 16, 1, tzinfo=UTC))).to_dict()
    assert at_12["provenance"]["time_utc"] == "2020-12-16T12:00:00Z"
    assert at_00["provenance"]["time_utc"] == "2020-12-16T00:00:00Z"
    # The 00Z sounding is 2 K colder, so denser at the same pressure.
    assert at_00["atmosphere"]["temperature_k"][3] == pytest.approx(
        at_12["atmosphere"]["temperature_k"][3] - 2.0, abs=0.05
    )
    single = import_file(data_dir / "uwyo_53068_2020121612.html").to_dict()
    assert at_12["wind"] == single["wind"]


def test_top_down_listing_gives_the_same_profile(data_dir: Path) -> None:
    up = import_file(data_dir / "uwyo_53068_2020121612.html").to_dict()
    down = import_file(data_dir / "uwyo_descending.txt").to_dict()
    assert down["wind"] == up["wind"]
    assert down["atmosphere"] == up["atmosphere"]
    assert any("top down" in w for w in down["provenance"]["warnings"])


def test_a_sounding_that_stops_below_the_deployment_is_held_and_flagged(data_dir: Path) -> None:
    result = import_file(data_dir / "uwyo_stops_at_500hpa.txt", ImportOptions(deployment_altitude_m=11_000.0)).to_dict()
    top = result["wind"]["altitudes_m"][-1]
    assert 5_000.0 < top < 5_600.0
    warning = next(w for w in result["provenance"]["warnings"] if "below the deployment" in w)
    assert f"{top:.0f} m" in warning and "11000 m" in warning
    # The atmosphere still covers the whole descent: blended into USSA76 above the top.
    atm = result["atmosphere"]
    assert atm["altitudes_m"][-1] >= 40_000.0
    assert any("USSA76 scaled" in e for e in result["provenance"]["extrapolated"])


def test_superadiabatic_junk_rows_lose_their_temperature_not_their_wind(data_dir: Path) -> None:
    path = data_dir / "uwyo_superadiabatic.txt"
    result = import_file(path).to_dict()
    junk = _dropped(result, "superadiabatic")
    lines = path.read_text().splitlines()
    assert sorted(lines[int(j.split()[1]) - 1][:7].strip() for j in junk) == ["550.0", "907.0"]
    # Their winds are still there: same wind as the clean sounding.
    clean = import_file(data_dir / "uwyo_53068_2020121612.html").to_dict()
    assert result["wind"]["speed_mps"] == clean["wind"]["speed_mps"]
    # The surface row's density is gone: the table's first measured level is the 900 hPa one.
    atm = result["atmosphere"]
    surface = result["wind"]["altitudes_m"][0]
    assert surface not in atm["altitudes_m"]
    t = np.array(atm["temperature_k"])
    z = np.array(atm["altitudes_m"])
    lapse = -np.diff(t) / np.diff(z)
    assert lapse.max() < 0.0342  # nothing left steeper than the autoconvective lapse rate


def test_calms_and_duplicate_heights(data_dir: Path) -> None:
    result = import_file(data_dir / "uwyo_calm_and_duplicates.txt").to_dict()
    wind = result["wind"]
    # A calm with no direction, and a WMO calm: speed 0, direction 0.
    assert wind["speed_mps"][:2] == [0.0, 0.0]
    assert wind["direction_from_deg"][:2] == [0.0, 0.0]
    assert len(_dropped(result, "calm with no direction")) == 1
    # 700 hPa appears three times (twice 290/31, once 292/35): one level, the component mean.
    merged = _dropped(result, "duplicate height")
    assert len(merged) == 1 and merged[0].count("+") == 2
    east = np.mean([-s * KT * math.sin(math.radians(d)) for d, s in ((290, 31), (290, 31), (292, 35))])
    north = np.mean([-s * KT * math.cos(math.radians(d)) for d, s in ((290, 31), (290, 31), (292, 35))])
    k = int(np.argmin(np.abs(np.array(wind["altitudes_m"]) - 2_917.0)))
    assert wind["speed_mps"][k] == pytest.approx(math.hypot(east, north), abs=1e-3)
    assert wind["direction_from_deg"][k] == pytest.approx(math.degrees(math.atan2(-east, -north)) % 360.0, abs=0.01)
    assert np.all(np.diff(wind["altitudes_m"]) > 0)


def _page(data_dir: Path) -> str:
    return (data_dir / "uwyo_53068_2020121612.html").read_text()


def test_a_row_that_cannot_be_parsed_names_its_line_and_column(data_dir: Path) -> None:
    text = _page(data_dir)
    lines = text.splitlines()
    k = next(i for i, line in enumerate(lines) if line.startswith("  700.0"))
    lines[k] = lines[k][:49] + "   x12" + lines[k][55:]
    with pytest.raises(WindImportError) as err:
        import_bytes("\n".join(lines).encode(), "bad.html")
    assert err.value.source == "bad.html"
    assert err.value.where == f"line {k + 1}, column SKNT"
    assert "not a number" in err.value.message


def test_out_of_range_and_wrong_units_are_refused(data_dir: Path) -> None:
    lines = _page(data_dir).splitlines()
    k = next(i for i, line in enumerate(lines) if line.startswith("  700.0"))
    lines[k] = lines[k][:42] + "    400" + lines[k][49:]
    with pytest.raises(WindImportError, match=r"column DRCT: 400 is outside"):
        import_bytes("\n".join(lines).encode(), "bad.html")
    units = _page(data_dir).replace("   knot     K", "    m/s     K")
    with pytest.raises(WindImportError, match="column SKNT") as err:
        import_bytes(units.encode(), "units.html")
    assert "expected 'knot'" in err.value.message


def test_fewer_than_two_usable_levels(data_dir: Path) -> None:
    lines = _page(data_dir).splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("  907.0"))
    end = next(i for i, line in enumerate(lines) if "Station information" in line)
    # Keep one row with a wind, and one without.
    lines[start:end] = [lines[start], lines[start + 4][:42]]
    with pytest.raises(WindImportError, match="1 usable wind level"):
        import_bytes("\n".join(lines).encode(), "short.html")
