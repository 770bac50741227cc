"""`tubes case`, `tubes simulate` and `tubes validate`: the built-in case, one descent, a check against data."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console

from app.commands.spec_input import WindOpt, refuse, resolve_spec
from app.engine import Case, CaseError, Trajectory, simulate
from app.engine.day import with_day
from app.engine.geo import feature_collection, linestring_feature, point_feature
from app.spec import JobKind, SimulateSettings, Spec


def _parse_altitudes(text: str | None) -> list[float] | None:
    if not text:
        return None
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise CaseError("--altitudes", f"must be comma-separated metres, got {text!r}") from None


def case_command(
    name: Annotated[str, typer.Argument(help="built-in case name or JSON file")] = "ce5",
    schema: Annotated[bool, typer.Option("--schema", help="Print the JSON Schema of a spec instead.")] = False,
) -> None:
    """Print a case (with every value's source) as JSON: the spec other commands and the API take."""
    if schema:
        typer.echo(json.dumps(Spec.model_json_schema(by_alias=True), indent=2))
        return
    from app.commands.spec_input import read_spec

    try:
        case = read_spec(name).case()
    except CaseError as exc:
        raise refuse(Console(stderr=True), exc) from None
    typer.echo(json.dumps(case.to_dict(), indent=2))


def simulate_command(
    spec: Annotated[str, typer.Argument(help="case JSON file or built-in name")],
    altitudes: Annotated[str | None, typer.Option(help="comma-separated altitudes (m) to report")] = None,
    out: Annotated[Path | None, typer.Option(help="directory for trajectory.csv and trajectory.geojson")] = None,
    wind: WindOpt = None,
) -> None:
    """Simulate the nominal descent and print landing point, descent time and speeds at altitudes."""
    try:
        job = resolve_spec(JobKind.simulate, spec, wind, altitudes_m=_parse_altitudes(altitudes))
    except CaseError as exc:
        raise refuse(Console(stderr=True), exc) from None
    case, settings = job.case, job.settings
    assert isinstance(settings, SimulateSettings)
    tr = simulate(case)
    summary: dict[str, Any] = {"case": case.name, "status": tr.status, "steps": tr.steps, "landing": tr.landing}
    crossings: list[dict[str, Any]] = []
    for h in settings.altitudes_m:
        try:
            crossings.append(tr.at_altitude(h))
        except CaseError as exc:
            crossings.append({"altitude_m": h, "error": exc.message})
    summary["at_altitudes"] = crossings
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        write_trajectory(case, tr, out)
        summary["files"] = [str(out / "trajectory.csv"), str(out / "trajectory.geojson")]
    typer.echo(json.dumps(with_day(case, summary), indent=2))
    if not tr.landed:
        raise typer.Exit(code=1)


def trajectory_geojson(case: Case, tr: Trajectory) -> dict[str, Any]:
    """The nominal trajectory as a LineString (lon, lat, altitude) and its landing Point."""
    times = [round(float(t), 3) for t in tr.time_s]
    feats = [
        linestring_feature(
            tr.lon_deg, tr.lat_deg, {"kind": "nominal", "case": case.name, "times_s": times}, tr.altitude_m
        )
    ]
    if tr.landed:
        feats.append(
            point_feature(
                tr.landing["lon_deg"],
                tr.landing["lat_deg"],
                {"kind": "landing", "time_s": tr.landing["time_s"], "v_up_mps": tr.landing["v_up_mps"]},
            )
        )
    return with_day(case, feature_collection(feats))


def write_trajectory(case: Case, tr: Trajectory, out: Path) -> None:
    """Write trajectory.csv (one row per integration step) and trajectory.geojson."""
    with open(out / "trajectory.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            ["time_s", "stage", "drag_area_m2", "east_m", "north_m", "altitude_m", "lon_deg", "lat_deg",
             "v_east_mps", "v_north_mps", "v_up_mps", "speed_mps"]
        )  # fmt: skip
        speed = tr.speed_mps
        for i in range(len(tr.time_s)):
            w.writerow(
                [f"{tr.time_s[i]:.4f}", int(tr.stage[i]), f"{tr.drag_area_m2[i]:.3f}", f"{tr.east_m[i]:.3f}",
                 f"{tr.north_m[i]:.3f}", f"{tr.altitude_m[i]:.3f}", f"{tr.lon_deg[i]:.7f}", f"{tr.lat_deg[i]:.7f}",
                 f"{tr.v_east_mps[i]:.4f}", f"{tr.v_north_mps[i]:.4f}", f"{tr.v_up_mps[i]:.4f}", f"{speed[i]:.4f}"]
            )  # fmt: skip
    (out / "trajectory.geojson").write_text(json.dumps(trajectory_geojson(case, tr)))


def validate_command(
    trace: Annotated[Path, typer.Argument(help="CSV with columns time_s, altitude_m, speed_mps")],
    case: Annotated[str, typer.Option(help="case JSON file or built-in name")] = "ce5",
    flight_path_angle: Annotated[
        float | None, typer.Option(help="initial flight-path angle (deg below horizontal); default: the case's")
    ] = None,
    out: Annotated[Path | None, typer.Option(help="directory for validation.json and validation.png")] = None,
) -> None:
    """Fly the model from a measured trace's first sample and report altitude and speed errors."""
    from app.commands.spec_input import read_spec
    from app.engine.validation import read_trace, validate_against_trace

    console = Console(stderr=True)
    try:
        c = read_spec(case).case()
    except CaseError as exc:
        raise refuse(console, exc) from None
    try:
        tr = read_trace(trace)
    except CaseError as exc:
        raise refuse(console, exc, under="") from None  # the trace names its own fields
    except FileNotFoundError:
        raise typer.BadParameter(f"no such file: {trace}") from None
    report = validate_against_trace(c, tr, flight_path_angle)
    metrics = report.metrics()
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "validation.json").write_text(json.dumps(metrics, indent=2))
        _plot_validation(report, out / "validation.png")
    typer.echo(json.dumps(metrics, indent=2))


def _plot_validation(report: Any, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = report.trace.time_s
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    a1.plot(t, report.trace.altitude_m, "k.", ms=3, label="measured")
    a1.plot(t, report.model_altitude_m, "C0-", label="9-DOF model")
    a1.set_ylabel("altitude (m)")
    a1.legend()
    a2.plot(t, report.trace.speed_mps, "k.", ms=3, label="measured")
    a2.plot(t, report.model_speed_mps, "C1-", label="9-DOF model")
    a2.set_ylabel("speed (m/s)")
    a2.set_xlabel("time (s)")
    a2.legend()
    m = report.metrics()
    fig.suptitle(f"altitude RMSE {m['altitude_rmse_m']:.1f} m, speed RMSE {m['speed_rmse_mps']:.2f} m/s")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def register(app: typer.Typer) -> None:
    """Add this module's commands to the `tubes` CLI."""
    app.command("case")(case_command)
    app.command("simulate")(simulate_command)
    app.command("validate")(validate_command)
