"""`tubes tube`: the reachable tube of a spec by MOEA/D, compared with Monte Carlo."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from app.engine.errors import CaseError


def read_spec(spec: str) -> tuple[Any, dict[str, Any]]:
    """A case and the spec's ``job`` object from a JSON file (what ``tubes case ce5`` prints) or a built-in name."""
    from app.engine import load_case

    path = Path(spec)
    if not path.exists():
        return load_case(spec), {}
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise CaseError("spec", f"{path} is not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise CaseError("spec", "must be a JSON object (a case dictionary)")
    job = data.get("job") or {}
    if not isinstance(job, dict):
        raise CaseError("job", "must be an object")
    return load_case(data), dict(job)


def parse_altitudes(text: str) -> list[float]:
    """``"9000,7000"`` -> [9000.0, 7000.0]; CaseError naming ``--altitudes`` otherwise."""
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise CaseError("--altitudes", f"must be comma-separated metres, got {text!r}") from None
    if not values:
        raise CaseError("--altitudes", "must name at least one altitude")
    return values


def write_outputs(case: Any, result: Any, out: Path, tile_url: str | None) -> list[Path]:
    """tube.geojson, rings.csv, metrics.json, the PNGs and tube.html into ``out``."""
    from app.engine.plots_tube import write_plots

    out.mkdir(parents=True, exist_ok=True)
    geojson = result.to_geojson(case)
    written = [out / "tube.geojson", out / "rings.csv", out / "metrics.json"]
    written[0].write_text(json.dumps(geojson))
    written[1].write_text(result.rings_csv(case))
    written[2].write_text(json.dumps(result.metrics(), indent=1))
    written += write_plots(result, out)
    html = out / "tube.html"
    html.write_text(_map_html(geojson, tile_url))
    written.append(html)
    return written


def _map_html(geojson: dict[str, Any], tile_url: str | None) -> str:
    # The shared exporter inlines the vendored Leaflet (web/vendor/leaflet), so the page is offline.
    from app.mapexport import build_map_html

    return build_map_html(geojson, tile_url, title="Reachable tube")


def tube(
    spec: Annotated[str, typer.Argument(help="JSON file of a case dict (optionally with a 'job'), or 'ce5'.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output directory (created if missing).")],
    budget: Annotated[
        int | None, typer.Option("--budget", help="Max simulations of the whole job; reduces population/generations.")
    ] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="Random seed (default: job.seed, else 0).")] = None,
    altitudes: Annotated[
        str | None, typer.Option("--altitudes", help="Comma-separated ring altitudes, m (default 9000,...,1000).")
    ] = None,
    workers: Annotated[int | None, typer.Option("--workers", help="Processes (default: one per core).")] = None,
    tiles: Annotated[
        str | None, typer.Option("--tiles", help="Basemap URL template for tube.html (default: none, offline).")
    ] = None,
) -> None:
    """Reachable tube by MOEA/D (8 subproblems per altitude): tube.geojson, rings.csv, metrics.json, PNGs, map."""
    from app.engine.reach import TubeSettings, compute_tube

    console = Console(stderr=True)
    try:
        case, job = read_spec(spec)
        if budget is not None:
            job["budget"] = budget
        if seed is not None:
            job["seed"] = seed
        if altitudes is not None:
            job["altitudes_m"] = parse_altitudes(altitudes)
        if workers is not None and workers < 1:
            raise CaseError("--workers", f"must be >= 1, got {workers}")
        settings = TubeSettings.from_job(case, job)
        console.print(
            f"{settings.n_subproblems} subproblems, population {settings.population}, "
            f"{settings.generations} generations"
            + (f" ({settings.budget_note})" if settings.budget_note else "")
        )
        columns = (
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            TextColumn("{task.percentage:>5.1f} %"),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
        )
        with Progress(*columns, console=console) as bar:
            task = bar.add_task("tube", total=1.0)

            def update(fraction: float, stage: str) -> None:
                bar.update(task, completed=max(0.0, min(1.0, fraction)), description=stage)

            result = compute_tube(case, settings, update, workers)
        written = write_outputs(case, result, out, tiles)
    except CaseError as exc:
        console.print(f"[red]error[/red] in [bold]{exc.field}[/bold]: {exc.message}")
        raise typer.Exit(code=2) from None

    metrics = result.metrics()
    table = Table(title=f"Reachable tube: {metrics['simulations']} simulations, {metrics['wall_time_s']:.0f} s")
    for col in ("altitude m", "ring km2", "MC inside %", "ring / MC hull", "candidates"):
        table.add_column(col, justify="right")
    for a in metrics["altitudes"]:
        share = a["mc_inside_share"]
        ratio = a["area_over_mc_hull"]
        table.add_row(
            f"{a['altitude_m']:g}",
            f"{a['ring_area_m2'] / 1e6:.2f}",
            "-" if share is None else f"{100 * share:.2f}",
            "-" if ratio is None else f"{ratio:.2f}",
            str(a["n_candidates"]),
        )
    console.print(table)
    console.print("wrote " + ", ".join(str(p) for p in written))


def register(app: typer.Typer) -> None:
    """Add ``tubes tube`` to the CLI."""
    app.command("tube")(tube)
