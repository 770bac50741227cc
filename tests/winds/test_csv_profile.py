"""CSV profiles: units in the header, the height reference said, u/v or speed/direction."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from app.winds import ImportOptions, WindImportError, import_bytes, import_file


def test_the_same_sounding_in_feet_above_ground_and_knots_matches_the_uwyo_page(data_dir: Path) -> None:
    page = import_file(data_dir / "uwyo_53068_2020121612.html").to_dict()
    table = import_file(data_dir / "profile_agl_ft_kt.csv").to_dict()
    # Same levels (geopotential AGL in feet -> geometric ASL), same winds, same density.
    # HGHT is whole metres on the page: 0.5 m of rounding, and 0.3 m of gravity correction at 1 km.
    assert table["wind"]["altitudes_m"] == pytest.approx(page["wind"]["altitudes_m"], abs=1.0)
    assert table["wind"]["speed_mps"] == pytest.approx(page["wind"]["speed_mps"], abs=1e-3)
    assert table["wind"]["direction_from_deg"] == page["wind"]["direction_from_deg"]
    rho_csv = np.interp(
        page["atmosphere"]["altitudes_m"], table["atmosphere"]["altitudes_m"], table["atmosphere"]["density_kg_m3"]
    )
    assert rho_csv == pytest.approx(page["atmosphere"]["density_kg_m3"], rel=2e-3)
    prov = table["provenance"]
    assert prov["heights"]["in_file"] == "geopotential above ground"
    assert prov["heights"]["ground_m"] == "966"
    assert prov["time_utc"] == "2020-12-16T12:00:00Z"
    assert any("remark" in w for w in prov["warnings"])  # an unknown column is named, not silently used


def test_components_calm_and_no_thermodynamics(data_dir: Path) -> None:
    result = import_file(data_dir / "profile_uv.csv").to_dict()
    wind = result["wind"]
    assert wind["altitudes_m"] == [1000.0, 3000.0, 6000.0, 9000.0]
    # u=3, v=-4 blows towards the south-south-east, FROM 323.13 deg; u=10 FROM the west; calm; FROM 135.
    assert wind["speed_mps"] == pytest.approx([5.0, 10.0, 0.0, 20.0 * 2**0.5], abs=1e-3)
    assert wind["direction_from_deg"] == pytest.approx([323.13, 270.0, 0.0, 135.0], abs=0.01)
    assert result["atmosphere"] == {"model": "ussa1976", "density_scale": 1.0}
    assert any("stays USSA76" in w for w in result["provenance"]["warnings"])


def test_ussa76_tables_come_back_and_the_blend_above_is_the_standard(data_dir: Path) -> None:
    """Density from the published tables' p and T equals the tables' density; above the top, USSA76."""
    path = data_dir / "ussa76_table.csv"
    with open(path) as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    atm = import_file(path).to_dict()["atmosphere"]
    z = np.array(atm["altitudes_m"])
    rho = np.array(atm["density_kg_m3"])
    for row in rows:
        k = int(np.argmin(np.abs(z - float(row["altitude_m"]))))
        assert z[k] == float(row["altitude_m"])
        assert rho[k] == pytest.approx(float(row["density_table_kg_m3"]), rel=1e-4)
    # USSA76 Table I at 15 and 20 km geometric: 0.19476 and 0.088910 kg/m3 (the CSV stops at 12 km).
    assert np.interp(15_000.0, z, rho) == pytest.approx(0.19476, rel=5e-4)
    assert np.interp(20_000.0, z, rho) == pytest.approx(0.088910, rel=5e-4)


_HEADER = "# reference: {ref}\naltitude_m,speed_mps,direction_deg\n"


def test_above_ground_heights_need_the_ground() -> None:
    body = (_HEADER.format(ref="AGL geometric") + "0,3,270\n500,6,280\n").encode()
    with pytest.raises(WindImportError, match="--ground-m") as err:
        import_bytes(body, "agl.csv")
    assert err.value.where == "line 1"
    result = import_bytes(body, "agl.csv", ImportOptions(ground_m=1000.0)).to_dict()
    assert result["wind"]["altitudes_m"] == [1000.0, 1500.0]


def test_geopotential_asl_is_converted() -> None:
    body = (_HEADER.format(ref="ASL, geopotential") + "11000,3,270\n20000,6,280\n").encode()
    alt = import_bytes(body, "gp.csv").to_dict()["wind"]["altitudes_m"]
    assert alt == pytest.approx([11_019.0, 20_063.0], abs=1.0)  # USSA76's own table, no latitude given


@pytest.mark.parametrize(
    ("text", "where", "words"),
    [
        ("altitude_m,speed_mps,direction_deg\n0,1,2\n", "header", "reference"),
        ("# reference: above ground\naltitude_m,speed_mps,direction_deg\n0,1,2\n", "line 1", "ASL|AGL"),
        (_HEADER.format(ref="ASL geometric") + "0,1,2\n100,abc,2\n", "line 4, column speed_mps", "not a number"),
        (_HEADER.format(ref="ASL geometric") + "0,1,2\n100,2\n", "line 4", "2 fields; expected 3"),
        (_HEADER.format(ref="ASL geometric") + "0,1,400\n100,2,3\n", "line 3, column direction_deg", "outside"),
        (_HEADER.format(ref="ASL geometric") + "0,1,2\n", "levels", "1 usable wind level"),
        ("# reference: ASL geometric\naltitude_m,speed_mps\n0,1\n100,2\n", "line 2", "one wind pair"),
        ("# reference: ASL geometric\naltitude_m,speed_mps,direction_deg,u_mps,v_mps\n", "line 2", "both"),
        ("# reference: ASL geometric\naltitude_m,height_ft,u_mps,v_mps\n", "line 2", "same quantity"),
    ],
)
def test_bad_csv_names_the_place_and_what_was_expected(text: str, where: str, words: str) -> None:
    with pytest.raises(WindImportError) as err:
        import_bytes(text.encode(), "bad.csv", ImportOptions(format="csv"))
    assert err.value.source == "bad.csv"
    assert err.value.where == where
    assert words in err.value.message


def test_unknown_format_and_unknown_format_name() -> None:
    with pytest.raises(WindImportError, match="not a known format") as err:
        import_bytes(b"hello,world\n1,2\n", "notes.txt")
    assert "University of Wyoming" in err.value.message
    with pytest.raises(WindImportError, match="expected one of uwyo, csv, netcdf, grib"):
        import_bytes(b"x", "f", ImportOptions(format="bufr"))
