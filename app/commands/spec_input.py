"""What every command does with its SPEC argument: read it, apply the flags, resolve it, or say why not.

The CLI resolves a spec exactly as the API does (``app.preflight.resolve``, without the server's
budget cap) and names problems by the same paths the API puts in its 422 (``spec.job.n``,
``spec.capsule.mass_kg``), without ``body``. Flags (``--seed``, ``-n``, ``--altitudes`` ...) override
the spec's ``job`` object before it is checked, so a bad flag is named as the job field it sets.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer
from pydantic import ValidationError
from rich.console import Console

from app.spec import CaseError, JobKind, Problem, Spec, dotted

#: Exit code of a command refused before it ran anything (typer's usage errors are 2 too).
EXIT_BAD_INPUT = 2

# The arguments and options every job command shares.
SpecArg = Annotated[str, typer.Argument(help="JSON file of a case dict (optionally with a 'job'), or 'ce5'.")]
OutOpt = Annotated[Path, typer.Option("--out", "-o", help="Output directory (created if missing).")]
SeedOpt = Annotated[int | None, typer.Option("--seed", help="Random seed (default: job.seed, else 0).")]
DryRunOpt = Annotated[
    bool, typer.Option("--dry-run", help="Print the resolved job and its cost estimate (JSON); run nothing.")
]
WindOpt = Annotated[
    Path | None,
    typer.Option(
        "--wind",
        help="Sounding, CSV profile, NetCDF or GRIB2 file: its wind and atmosphere (with provenance) replace the "
        "spec's, imported at the spec's deployment place, time and ground (as `tubes wind import --case`).",
    ),
]


def with_day_file(data: dict[str, Any], wind_file: Path) -> dict[str, Any]:
    """The spec document with ``wind`` and ``atmosphere`` imported from a file (each carrying the import's
    provenance), at the place, time, ground and deployment altitude the document gives.

    Raises CaseError at ``--wind`` when the file cannot be imported (nothing of it is then used).
    """
    from app.winds import ImportOptions, WindImportError, import_file
    from app.winds.times import parse_utc

    dep = data.get("deployment") if isinstance(data.get("deployment"), dict) else {}
    assert isinstance(dep, dict)

    def number(value: Any) -> float | None:
        # A malformed value is left to the spec's own validation, which names it.
        return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None

    try:
        utc = dep.get("utc")
        when = parse_utc(utc, wind_file.name, "deployment.utc") if isinstance(utc, str) and utc.strip() else None
        imported = import_file(
            wind_file,
            ImportOptions(
                latitude_deg=number(dep.get("latitude_deg")),
                longitude_deg=number(dep.get("longitude_deg")),
                time_utc=when,
                ground_m=number(data.get("ground_altitude_m")),
                deployment_altitude_m=number(dep.get("altitude_m")),
            ),
            isolate=("grib",),  # ecCodes can abort the process on a damaged GRIB file
        )
    except WindImportError as exc:
        raise CaseError.of([Problem(("--wind",), str(exc))]) from None
    except OSError as exc:
        raise CaseError.of([Problem(("--wind",), f"cannot read {wind_file}: {exc.strerror or exc}")]) from None
    prov = imported.provenance
    return {
        **data,
        "wind": {**imported.wind, "provenance": prov},
        "atmosphere": {**imported.atmosphere, "provenance": prov},
    }


def read_spec(source: str, wind: Path | None = None, **flags: Any) -> Spec:
    """A spec from a JSON file (what ``tubes case ce5`` prints, optionally with ``job``) or a built-in name.

    ``wind``: a file whose wind and atmosphere replace the spec's (:func:`with_day_file`), before the
    spec is checked. ``flags`` set job fields (None leaves the spec's value).

    Raises
    ------
    CaseError
        Every problem, located in the spec (``job.seed``, ``wind.foo``, ...); ``()`` for the file itself.
    """
    from app.engine.case import read_json

    path = Path(source)
    data = read_json(path if path.exists() else source)
    if not isinstance(data, dict):
        raise CaseError.of([Problem((), "must be a JSON object (a case dictionary)")])
    if wind is not None:
        data = with_day_file(data, wind)
    given = {k: v for k, v in flags.items() if v is not None}
    if given:
        job = data.get("job")
        data = {**data, "job": {**(job if isinstance(job, dict) else {}), **given}}
    try:
        return Spec.model_validate(data)
    except ValidationError as exc:
        raise CaseError.from_validation(exc) from None


def resolve_spec(kind: JobKind, source: str, wind: Path | None = None, **flags: Any) -> Any:
    """``read_spec`` then ``app.preflight.resolve`` (no budget cap): the command's ResolvedJob."""
    from app.preflight import resolve

    return resolve(kind, read_spec(source, wind, **flags))


def problem_path(problem: Problem, under: str = "spec") -> str:
    """Where a problem is, as the CLI names it: ``spec.job.n`` (a flag's own problems: ``--altitudes``)."""
    if problem.loc and isinstance(problem.loc[0], str) and problem.loc[0].startswith("-"):
        return dotted(problem.loc)
    return dotted((under, *problem.loc))


def refuse(console: Console, exc: CaseError, under: str = "spec") -> typer.Exit:
    """Print every problem, one a line, located ``under`` the argument it is in; the exit (code 2) to raise."""
    for p in exc.problems:
        console.print(f"[red]error[/red] in [bold]{problem_path(p, under)}[/bold]: {p.message}", highlight=False)
    return typer.Exit(code=EXIT_BAD_INPUT)


def dry_run(resolved: Any, worker_processes: int | None) -> None:
    """Print what the job would run and cost, as the API's POST /jobs/estimate answers (JSON)."""
    from app.preflight import estimate

    typer.echo(json.dumps(estimate(resolved, worker_processes), indent=1))
