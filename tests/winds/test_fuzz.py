"""Mangled files never raise anything but WindImportError (the API's 422), whatever the damage.

Text formats are parsed in this process. Grids go through a child process (`isolate`), as the API
reads them: ecCodes aborts the process on some damaged GRIB files, which must cost a 422, not the
server; one such file is made here on purpose.
"""

from __future__ import annotations

import itertools
import random
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from winds_mangle import mangle

from app.winds import ImportOptions, WindImportError, import_bytes

DATA = Path(__file__).parent / "data"
TEXT = [(DATA / "uwyo_53068_2020121612.html").read_bytes(), (DATA / "profile_agl_ft_kt.csv").read_bytes()]
GRIDS = [(DATA / "era5_pressure_levels.nc").read_bytes(), (DATA / "gfs_pressure_levels.grib2").read_bytes()]
OPTIONS = ImportOptions(latitude_deg=42.1, longitude_deg=111.6, ground_m=1000.0)
ISOLATE = ("netcdf", "grib")


def _imports_or_fails_cleanly(data: bytes) -> None:
    try:
        result = import_bytes(data, "mangled", OPTIONS, isolate=ISOLATE).to_dict()
    except WindImportError as exc:
        assert exc.source == "mangled" and exc.message
        return
    z = result["wind"]["altitudes_m"]
    assert len(z) >= 2 and all(b > a for a, b in itertools.pairwise(z))


@given(st.sampled_from(TEXT), st.randoms(use_true_random=False))
@settings(max_examples=80, deadline=None, suppress_health_check=list(HealthCheck), database=None)
def test_mangled_text_files_import_or_fail_cleanly(data: bytes, rng: random.Random) -> None:
    _imports_or_fails_cleanly(mangle(data, rng))


@given(st.sampled_from(GRIDS), st.randoms(use_true_random=False))
@settings(max_examples=4, deadline=None, suppress_health_check=list(HealthCheck), database=None)
def test_mangled_grids_import_or_fail_cleanly(data: bytes, rng: random.Random) -> None:
    _imports_or_fails_cleanly(mangle(data, rng))


def test_a_grib_file_that_crashes_eccodes_is_a_clean_error() -> None:
    # This damage makes ecCodes 2.50 abort ("double free detected"): the child dies, we do not.
    bad = mangle(GRIDS[1], random.Random(18))
    try:
        import_bytes(bad, "crash.grib2", OPTIONS, isolate=ISOLATE)
    except WindImportError as exc:
        assert exc.source == "crash.grib2" and exc.where == "file"
    else:
        raise AssertionError("a damaged GRIB file imported")
