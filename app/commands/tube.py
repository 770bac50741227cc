"""`tubes tube`: the reachable tube of a spec by MOEA/D, compared with Monte Carlo."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from app.commands.progress import progress_bar
from app.commands.spec_input import DryRunOpt, OutOpt, SeedOpt, SpecArg, WindOpt, dry_run, refuse, resolve_spec
from app.spec import DEFAULT_TUBE_BUDGET, CaseError, JobKind

if TYPE_CHECKING:
    from app.engine.descent_model import DescentModel
    from app.engine.reach import TubeResult


def parse_altitudes(text: str) -> list[float]:
    """``"9000,7000"`` -> [9000.0, 7000.0]; CaseError naming ``--altitudes`` otherwise."""
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise CaseError("--altitudes", f"must be comma-separated metres, got {text!r}") from None
    if not values:
        raise CaseError("--altitudes", "must name at least one altitude")
    return values


def write_outputs(case: DescentModel, result: TubeResult, out: Path, tile_url: str | None) -> list[Path]:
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
    spec: SpecArg,
    out: OutOpt,
    budget: Annotated[
        int | None,
        typer.Option(
            "--budget",
            help=f"Max simulations of the whole job; reduces population/generations (default {DEFAULT_TUBE_BUDGET} "
            "when the spec's job names no budget, population or generations).",
        ),
    ] = None,
    seed: SeedOpt = None,
    altitudes: Annotated[
        str | None, typer.Option("--altitudes", help="Comma-separated ring altitudes, m (default 9000,...,1000).")
    ] = None,
    workers: Annotated[int | None, typer.Option("--workers", help="Processes (default: one per core).")] = None,
    tiles: Annotated[
        str | None, typer.Option("--tiles", help="Basemap URL template for tube.html (default: none, offline).")
    ] = None,
    dry: DryRunOpt = False,
    wind: WindOpt = None,
) -> None:
    """Reachable tube by MOEA/D (8 subproblems per altitude): tube.geojson, rings.csv, metrics.json, PNGs, map."""
    from app.engine.reach import TubeSettings, compute_tube

    console = Console(stderr=True)
    try:
        if workers is not None and workers < 1:
            raise CaseError("--workers", f"must be >= 1, got {workers}")
        levels = None if altitudes is None else parse_altitudes(altitudes)
        job = resolve_spec(JobKind.tube, spec, wind, budget=budget, seed=seed, altitudes_m=levels)
        if dry:
            dry_run(job, workers)
            return
        settings = job.settings
        assert isinstance(settings, TubeSettings)
        console.print(
            f"{settings.n_subproblems} subproblems, population {settings.population}, "
            f"{settings.generations} generations" + (f" ({settings.budget_note})" if settings.budget_note else "")
        )
        with progress_bar(console, "tube") as update:
            result = compute_tube(job.case, settings, update, workers)
        written = write_outputs(job.case, result, out, tiles)
    except CaseError as exc:
        raise refuse(console, exc) from None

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
