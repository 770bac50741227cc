"""`tubes wind import FILE`: the day's wind and atmosphere from a sounding, a CSV profile or a forecast grid."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from app.winds import FORMATS, ImportOptions, WindImportError, import_file
from app.winds.times import parse_utc

wind_app = typer.Typer(
    no_args_is_help=True,
    help="The day's inputs: wind and atmosphere profiles from soundings, CSV files and forecast grids.",
)


def _case_defaults(spec: str) -> dict[str, Any]:
    """Ground altitude and the deployment's place, altitude and time from a case (built-in name or JSON)."""
    from app.engine import CaseError, load_case

    path = Path(spec)
    try:
        case = load_case(json.loads(path.read_text()) if path.exists() else spec).to_dict()
    except (CaseError, json.JSONDecodeError) as exc:
        raise typer.BadParameter(f"--case {spec}: {exc}") from None
    deployment = case.get("deployment", {})
    return {
        "ground_m": case.get("ground_altitude_m"),
        "lat": deployment.get("latitude_deg"),
        "lon": deployment.get("longitude_deg"),
        "deployment_m": deployment.get("altitude_m"),
        "time": deployment.get("utc"),
    }


def import_command(
    file: Annotated[Path, typer.Argument(help="sounding, CSV profile, NetCDF or GRIB2 file")],
    fmt: Annotated[
        str | None, typer.Option("--format", help=f"one of {', '.join(FORMATS)}; default: detected from the content")
    ] = None,
    lat: Annotated[float | None, typer.Option("--lat", min=-90.0, max=90.0, help="deployment latitude, deg")] = None,
    lon: Annotated[float | None, typer.Option("--lon", min=-180.0, max=360.0, help="deployment longitude, deg")] = None,
    time: Annotated[str | None, typer.Option("--time", help="deployment time, ISO 8601 (no zone = UTC)")] = None,
    ground_m: Annotated[
        float | None, typer.Option("--ground-m", help="ground altitude above sea level, m (for AGL heights)")
    ] = None,
    deployment_m: Annotated[
        float | None, typer.Option("--deployment-m", help="deployment altitude, m: flags data that stop below it")
    ] = None,
    case: Annotated[
        str | None, typer.Option("--case", help="take ground, place, altitude and time from this case (name or JSON)")
    ] = None,
    out: Annotated[Path | None, typer.Option("--out", help="also write the JSON to this file")] = None,
) -> None:
    """Print {"wind", "atmosphere", "provenance"} (and suggested half widths) as JSON for a spec."""
    given: dict[str, Any] = {"lat": lat, "lon": lon, "time": time, "ground_m": ground_m, "deployment_m": deployment_m}
    if case is not None:
        given = {k: v if v is not None else _case_defaults(case)[k] for k, v in given.items()}
    try:
        when = parse_utc(str(given["time"]), file.name, "--time") if given["time"] else None
        result = import_file(
            file,
            ImportOptions(
                format=fmt,
                latitude_deg=given["lat"],
                longitude_deg=given["lon"],
                time_utc=when,
                ground_m=given["ground_m"],
                deployment_altitude_m=given["deployment_m"],
            ),
            isolate=("grib",),  # ecCodes can abort the process on a damaged GRIB file
        )
    except WindImportError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(code=2) from None
    text = json.dumps(result.to_dict(), indent=2)
    if out is not None:
        out.write_text(text + "\n")
    typer.echo(text)


wind_app.command("import")(import_command)


def register(app: typer.Typer) -> None:
    """Add `tubes wind ...` to the CLI."""
    app.add_typer(wind_app, name="wind")
