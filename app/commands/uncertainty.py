"""`tubes montecarlo` and `tubes sensitivity`: Monte Carlo target shooting and Sobol' screening."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from app.commands.progress import progress_bar
from app.commands.spec_input import DryRunOpt, OutOpt, SeedOpt, SpecArg, WindOpt, dry_run, refuse, resolve_spec
from app.spec import CaseError, JobKind, MonteCarloSettings, SensitivitySettings

if TYPE_CHECKING:
    from app.preflight import ResolvedJob

AltOpt = Annotated[
    list[float] | None,
    typer.Option("--altitude", "-a", help="Altitude to record, m above sea level; repeatable; ground added."),
]


SobolBaseOpt = Annotated[int | None, typer.Option("-n", help="Sobol' base count N, power of two (default 1024).")]
SecondOrderOpt = Annotated[
    bool | None, typer.Option("--second-order/--no-second-order", help="Also estimate S2 (2N (k + 1) runs).")
]


def _resolved(
    console: Console, kind: JobKind, spec: str, dry: bool, wind: Path | None = None, **flags: Any
) -> ResolvedJob | None:
    """The command's resolved job; None after a dry run printed it; exit 2 naming every problem."""
    try:
        job = resolve_spec(kind, spec, wind, **flags)
    except CaseError as exc:
        raise refuse(console, exc) from None
    if dry:
        # The whole run happens in this process, with all its cores: one "worker process".
        dry_run(job, 1)
        return None
    return job


def montecarlo(
    spec: SpecArg,
    out: OutOpt,
    n: Annotated[int | None, typer.Option("-n", help="Number of runs (default: job.n, else 2000).")] = None,
    seed: SeedOpt = None,
    altitude: AltOpt = None,
    design: Annotated[str | None, typer.Option(help="'random' or 'sobol' (low discrepancy).")] = None,
    dry: DryRunOpt = False,
    wind: WindOpt = None,
) -> None:
    """Monte Carlo target shooting: clouds, hulls, ellipses, CEP -> montecarlo.{json,geojson,png}."""
    from app.engine.day import with_day
    from app.engine.montecarlo import run_montecarlo
    from app.engine.plots_uncertainty import plot_montecarlo

    console = Console(stderr=True)
    job = _resolved(console, JobKind.montecarlo, spec, dry, wind, n=n, seed=seed, altitudes_m=altitude, design=design)
    if job is None:
        return
    try:
        case, mc = job.case, job.settings
        assert isinstance(mc, MonteCarloSettings)
        with progress_bar(console, "montecarlo") as update:
            res = run_montecarlo(
                case,
                mc.n,
                mc.altitudes_m,
                mc.seed,
                update,
                design=mc.design,
                parameters=mc.parameters,
                budget=job.budget,
            )
        geojson = res.to_geojson(case)
    except CaseError as exc:
        raise refuse(console, exc) from None
    out.mkdir(parents=True, exist_ok=True)
    (out / "montecarlo.json").write_text(json.dumps(with_day(case, res.to_json()), indent=1))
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
    n: SobolBaseOpt = None,
    seed: SeedOpt = None,
    altitude: AltOpt = None,
    second_order: SecondOrderOpt = None,
    dry: DryRunOpt = False,
    wind: WindOpt = None,
) -> None:
    """Sobol' S1/ST of the landing distance and displacements -> sobol.json, sobol.png, sobol_map.png."""
    from app.engine.day import with_day
    from app.engine.plots_uncertainty import plot_sobol_bars, plot_sobol_map
    from app.engine.sensitivity import LANDING_OUTPUT, run_sobol

    console = Console(stderr=True)
    flags = {"n": n, "seed": seed, "altitudes_m": altitude, "second_order": second_order}
    job = _resolved(console, JobKind.sensitivity, spec, dry, wind, **flags)
    if job is None:
        return
    try:
        s = job.settings
        assert isinstance(s, SensitivitySettings)
        with progress_bar(console, "sobol") as update:
            res = run_sobol(
                job.case, s.n, s.altitudes_m, s.seed, update,
                parameters=s.parameters, budget=job.budget, second_order=s.second_order,
            )  # fmt: skip
    except CaseError as exc:
        raise refuse(console, exc) from None
    out.mkdir(parents=True, exist_ok=True)
    (out / "sobol.json").write_text(json.dumps(with_day(job.case, res.to_json()), indent=1))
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
