"""`tubes montecarlo` and `tubes sensitivity`: Monte Carlo target shooting and Sobol' screening."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from app.engine.errors import CaseError


@dataclass(frozen=True)
class JobSettings:
    """The optional ``job`` object of a spec, as far as these commands use it."""

    seed: int | None = None
    altitudes_m: tuple[float, ...] | None = None
    n: int | None = None
    budget: int | None = None
    parameters: tuple[str, ...] | None = None


def _int_field(job: dict[str, Any], key: str) -> int | None:
    value = job.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int):
        raise CaseError(f"job.{key}", f"must be an integer, got {value!r}")
    return value


def parse_job(raw: object) -> JobSettings:
    """Validate the ``job`` object of a spec (unknown keys are left to the commands that use them)."""
    if raw is None:
        return JobSettings()
    if not isinstance(raw, dict):
        raise CaseError("job", "must be an object")
    alts = raw.get("altitudes_m")
    numbers = isinstance(alts, list) and all(isinstance(a, int | float) and not isinstance(a, bool) for a in alts)
    if alts is not None and not numbers:
        raise CaseError("job.altitudes_m", "must be a list of numbers (m above sea level)")
    params = raw.get("parameters")
    if params is not None and (not isinstance(params, list) or not all(isinstance(p, str) for p in params)):
        raise CaseError("job.parameters", "must be a list of parameter names")
    budget = _int_field(raw, "budget")
    if budget is not None and budget < 1:
        raise CaseError("job.budget", f"must be >= 1, got {budget}")
    return JobSettings(
        seed=_int_field(raw, "seed"),
        altitudes_m=None if alts is None else tuple(float(a) for a in alts),
        n=_int_field(raw, "n"),
        budget=budget,
        parameters=None if params is None else tuple(params),
    )


def read_spec(spec: str) -> tuple[Any, JobSettings]:
    """Load a spec (JSON file of a case dict with an optional ``job``; or a built-in case name)."""
    from app.engine import load_case

    path = Path(spec)
    if path.exists():
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise CaseError("spec", f"{path} is not valid JSON: {exc}") from None
        if not isinstance(data, dict):
            raise CaseError("spec", "must be a JSON object (a case dictionary)")
        return load_case(data), parse_job(data.get("job"))
    return load_case(spec), JobSettings()


@contextmanager
def _progress_bar(console: Console, label: str) -> Iterator[Callable[[float, str], None]]:
    columns = (
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>5.1f} %"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=console, transient=False) as bar:
        task = bar.add_task(label, total=1.0)

        def update(fraction: float, stage: str) -> None:
            bar.update(task, completed=max(0.0, min(1.0, fraction)), description=stage)

        yield update


def _fail(console: Console, exc: CaseError) -> typer.Exit:
    console.print(f"[red]error[/red] in [bold]{exc.field}[/bold]: {exc.message}")
    return typer.Exit(code=2)


SpecArg = Annotated[str, typer.Argument(help="JSON file of a case dict (optionally with a 'job'), or 'ce5'.")]
OutOpt = Annotated[Path, typer.Option("--out", "-o", help="Output directory (created if missing).")]
SeedOpt = Annotated[int | None, typer.Option("--seed", help="Random seed (default: job.seed, else 0).")]
AltOpt = Annotated[
    list[float] | None,
    typer.Option("--altitude", "-a", help="Altitude to record, m above sea level; repeatable; ground added."),
]


def montecarlo(
    spec: SpecArg,
    out: OutOpt,
    n: Annotated[int | None, typer.Option("-n", help="Number of runs (default: job.n, else 2000).")] = None,
    seed: SeedOpt = None,
    altitude: AltOpt = None,
    design: Annotated[str, typer.Option(help="'random' or 'sobol' (low discrepancy).")] = "random",
) -> None:
    """Monte Carlo target shooting: clouds, hulls, ellipses, CEP -> montecarlo.{json,geojson,png}."""
    from app.engine.montecarlo import DEFAULT_N, run_montecarlo
    from app.engine.plots_uncertainty import plot_montecarlo

    console = Console(stderr=True)
    try:
        case, job = read_spec(spec)
        if design not in ("random", "sobol"):
            raise CaseError("design", f"must be 'random' or 'sobol', got {design!r}")
        with _progress_bar(console, "montecarlo") as update:
            res = run_montecarlo(
                case,
                n if n is not None else (job.n if job.n is not None else DEFAULT_N),
                altitude or job.altitudes_m,
                seed if seed is not None else (job.seed if job.seed is not None else 0),
                update,
                design=design,  # type: ignore[arg-type]
                parameters=job.parameters,
                budget=job.budget,
            )
        geojson = res.to_geojson(case)
    except CaseError as exc:
        raise _fail(console, exc) from None
    out.mkdir(parents=True, exist_ok=True)
    (out / "montecarlo.json").write_text(json.dumps(res.to_json(), indent=1))
    (out / "montecarlo.geojson").write_text(json.dumps(geojson))
    plot_montecarlo(res, out / "montecarlo.png")

    table = Table(title=f"Monte Carlo, N = {res.n}, failed {res.n_failed}")
    for col in ("altitude m", "points", "mean E m", "mean N m", "CEP m", "95 % a x b m", "hull km2"):
        table.add_column(col, justify="right")
    for c in res.clouds:
        s = c.stats
        e95 = next((e for e in s.ellipses if e.probability == 0.95), None)
        table.add_row(
            f"{c.altitude_m:g}",
            str(s.n_points),
            f"{s.mean_m[0]:.0f}",
            f"{s.mean_m[1]:.0f}",
            f"{s.cep_m:.0f}",
            "-" if e95 is None else f"{e95.semi_major_m:.0f} x {e95.semi_minor_m:.0f}",
            f"{res.convex_hull_area_m2(c.altitude_m) / 1e6:.2f}",
        )
    console.print(table)
    console.print(f"wrote {out / 'montecarlo.json'}, {out / 'montecarlo.geojson'}, {out / 'montecarlo.png'}")


def sensitivity(
    spec: SpecArg,
    out: OutOpt,
    n: Annotated[int | None, typer.Option("-n", help="Sobol' base count N, power of two (default 1024).")] = None,
    seed: SeedOpt = None,
    altitude: AltOpt = None,
    second_order: Annotated[bool, typer.Option(help="Also estimate S2 (2N (k + 1) runs).")] = False,
) -> None:
    """Sobol' S1/ST of the landing distance and displacements -> sobol.json, sobol.png, sobol_map.png."""
    from app.engine.plots_uncertainty import plot_sobol_bars, plot_sobol_map
    from app.engine.sensitivity import LANDING_OUTPUT, run_sobol

    console = Console(stderr=True)
    try:
        case, job = read_spec(spec)
        with _progress_bar(console, "sobol") as update:
            res = run_sobol(
                case,
                n if n is not None else (job.n if job.n is not None else 1024),
                altitude or job.altitudes_m,
                seed if seed is not None else (job.seed if job.seed is not None else 0),
                update,
                parameters=job.parameters,
                budget=job.budget,
                second_order=second_order,
            )
    except CaseError as exc:
        raise _fail(console, exc) from None
    out.mkdir(parents=True, exist_ok=True)
    (out / "sobol.json").write_text(json.dumps(res.to_json(), indent=1))
    land = res.indices[LANDING_OUTPUT]
    title = f"Sobol' indices of {LANDING_OUTPUT} (N = {res.n_base}; * = selected for the tube, any output)"
    plot_sobol_bars(land, out / "sobol.png", title, res.selected)
    plot_sobol_map(res, out / "sobol_map.png")

    table = Table(title=f"Sobol' indices of {LANDING_OUTPUT}, N = {res.n_base}, runs {res.n_simulations}")
    for col in ("parameter", "S1", "+-", "ST", "+-", "selected (any output)"):
        table.add_column(col, justify="right")
    for i, name in enumerate(land.names):
        table.add_row(
            name,
            f"{land.S1[i]:.3f}",
            f"{land.S1_conf[i]:.3f}",
            f"{land.ST[i]:.3f}",
            f"{land.ST_conf[i]:.3f}",
            "yes" if name in res.selected else "",
        )
    console.print(table)
    console.print(f"failed runs: {res.n_failed}; selected: {', '.join(res.selected)}")
    console.print(f"wrote {out / 'sobol.json'}, {out / 'sobol.png'}, {out / 'sobol_map.png'}")


def register(app: typer.Typer) -> None:
    """Add the uncertainty commands to the `tubes` CLI."""
    app.command("montecarlo")(montecarlo)
    app.command("sensitivity")(sensitivity)
