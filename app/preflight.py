"""Preflight: a request (kind + spec) resolved once, at the edge, into an immutable :class:`ResolvedJob`.

The API and the CLI call :func:`resolve`; it checks everything that does not need a simulation (the
spec's models, the job's settings against the case, the uncertainty box the job samples, the budget)
and derives what the job will run: each kind's settings with every default filled in (a tube's
population and generations after the budget reduction), the budget, and the run size. The API stores
the resolution with the job (:meth:`ResolvedJob.stored`, in the job record's ``spec`` column); a
worker reads it back (:meth:`ResolvedJob.from_stored`) and runs it, deriving nothing again.
"""

from __future__ import annotations

import os
import threading
import time
from typing import Annotated, Any

from pydantic import Field, ValidationError

from app.engine.reach.settings import TubeSettings
from app.spec import (
    DEFAULT_MONTECARLO_N,
    DEFAULT_SEED,
    DEFAULT_SOBOL_N,
    DEFAULT_TUBE_BUDGET,
    SPEC_VERSION,
    Case,
    CaseError,
    JobKind,
    MonteCarloSettings,
    Problem,
    ResolvedModel,
    SensitivitySettings,
    SimulateSettings,
    Spec,
    Webhook,
    box_problems,
    migrate,
    resolve_altitudes,
)
from app.spec.state import tracked_case

JobSettingsOfKind = Annotated[
    SimulateSettings | MonteCarloSettings | SensitivitySettings | TubeSettings, Field(discriminator="kind")
]

#: The field a job too large for its budget should shrink.
_SIZE_FIELD = {JobKind.montecarlo: "n", JobKind.sensitivity: "n", JobKind.tube: "population"}


class ResolvedJob(ResolvedModel):
    """A job ready to run: what to simulate, with which settings, within which budget.

    Attributes
    ----------
    spec_version : int
        Shape of the stored document (``app.spec.migrate``).
    case : Case
        The validated case.
    settings : SimulateSettings | MonteCarloSettings | SensitivitySettings | TubeSettings
        The kind's settings, every default filled in (``settings.kind`` is the job's kind).
    budget : int or None
        Most simulations the job may run (None: no cap, a CLI run without ``--budget``).
    simulations : int
        Simulations the job runs at most (the run size the budget was checked against).
    webhook : Webhook or None
        Where to POST the job's status at its events (``job.webhook``; checked against the server's
        allow-list by ``app.webhooks.check_webhook`` when the job is submitted).
    """

    spec_version: int = SPEC_VERSION
    case: Case
    settings: JobSettingsOfKind
    budget: int | None
    simulations: int
    webhook: Webhook | None = None

    @property
    def kind(self) -> JobKind:
        """simulate, montecarlo, sensitivity or tube."""
        return JobKind(self.settings.kind)

    def stored(self) -> dict[str, Any]:
        """The JSON document stored with the job (what :meth:`from_stored` reads back)."""
        return self.model_dump(mode="json", by_alias=True)

    @staticmethod
    def from_stored(data: Any, kind: JobKind | str | None = None, budget: int | None = None) -> ResolvedJob:
        """Read a stored resolution back, validated (the case once); CaseError if it is not one.

        A job stored before resolutions were (its raw spec: a case with an optional ``job``) is
        resolved here once, as ``kind`` within ``budget``, the way its worker then did.
        """
        if isinstance(data, dict) and "settings" not in data and kind is not None:
            try:
                return resolve(kind, Spec.model_validate(data), budget)
            except ValidationError as exc:
                raise CaseError.from_validation(exc, ("spec",)) from None
        if isinstance(data, dict):
            data = migrate(data)
        try:
            return ResolvedJob.model_validate(data)
        except ValidationError as exc:
            raise CaseError.from_validation(exc, ("resolved",)) from None


def resolve(kind: JobKind | str, spec: Spec, max_budget: int | None = None) -> ResolvedJob:
    """Resolve a validated spec into the job of ``kind``.

    Parameters
    ----------
    kind : JobKind or str
    spec : app.spec.Spec
        The case and its job settings (validated by the model: limits, unknown fields, cross-field
        rules, job parameters named in the case).
    max_budget : int, optional
        The server's cap on simulations per job (``TUBES_MAX_BUDGET``); None for no cap (the CLI).

    Raises
    ------
    CaseError
        Every problem found, located in the spec (``job.n``, ``job.altitudes_m[0]``,
        ``uncertainty[7].half_width``, ...); callers prefix ``body.spec`` (API) or ``spec`` (CLI).
    """
    kind = JobKind(kind)
    job = spec.settings()
    # A tracked state's measurement uncertainty replaces the deployment's, once, here.
    case = tracked_case(spec.case())
    problems: list[Problem] = []
    requested = job.budget
    if max_budget is not None and requested is not None and requested > max_budget:
        problems.append(
            Problem(("job", "budget"), f"{requested} simulations is above this server's cap of {max_budget} "
                    "(TUBES_MAX_BUDGET)")
        )  # fmt: skip
    budget = requested if max_budget is None else min(requested or max_budget, max_budget)
    settings: SimulateSettings | MonteCarloSettings | SensitivitySettings | TubeSettings | None = None
    try:
        settings = _settings(kind, case, spec, max_budget)
    except CaseError as exc:
        problems.extend(exc.problems)
    if isinstance(settings, TubeSettings) and requested is None and settings.budget is not None:
        budget = settings.budget  # the default tube budget: what the job shows is what it may run
    if settings is not None and not isinstance(settings, SimulateSettings):
        problems.extend(box_problems(case, settings.parameters))
    if problems or settings is None:
        raise CaseError.of(problems)
    simulations = run_size(settings)
    if budget is not None and simulations > budget:
        field = _SIZE_FIELD.get(kind, "budget")
        cap = "" if requested else " (the server cap, TUBES_MAX_BUDGET)"
        problems.append(
            Problem(("job", field), f"this {kind.value} job needs about {simulations} simulations, above its "
                    f"budget of {budget}{cap}")
        )  # fmt: skip
    elif not isinstance(settings, SimulateSettings):
        problems.extend(nominal_problems(case))  # last: it flies a descent
    if problems:
        raise CaseError.of(problems)
    return ResolvedJob(case=case, settings=settings, budget=budget, simulations=simulations, webhook=job.webhook)


def nominal_problems(case: Case) -> list[Problem]:
    """The nominal descent (u = 0) must land: every sampling job measures from it (one descent).

    A simulate job reports a descent that does not land as its result; Monte Carlo, Sobol and the
    tube cannot run without the nominal, so they are refused here instead of failing in the worker.
    """
    import numpy as np

    run = case.simulate_batch(np.zeros((1, len(case.uncertainty))), [case.ground_altitude_m])
    if not run.failed[0]:
        return []
    reason = ", ".join(run.failure_counts())
    if reason == "timeout":
        return [
            Problem(("integrator", "max_time_s"), f"the nominal descent (u = 0) is still in the air after "
                    f"{case.integrator.max_time_s:g} s: raise max_time_s")
        ]  # fmt: skip
    return [Problem((), f"the nominal descent (u = 0) does not land ({reason}): this case cannot be sampled")]


def run_size(settings: SimulateSettings | MonteCarloSettings | SensitivitySettings | TubeSettings) -> int:
    """Simulations a job with these settings runs at most (the nominal runs included)."""
    if isinstance(settings, SimulateSettings):
        return 1
    if isinstance(settings, MonteCarloSettings):
        return settings.n + 1
    if isinstance(settings, SensitivitySettings):
        return settings.n * settings.runs_per_base + 1
    return settings.max_simulations


def _settings(
    kind: JobKind, case: Case, spec: Spec, max_budget: int | None = None
) -> SimulateSettings | MonteCarloSettings | SensitivitySettings | TubeSettings:
    """The kind's settings; CaseError with every problem, located in the spec."""
    job = spec.settings()
    if kind is JobKind.tube:
        default_budget = DEFAULT_TUBE_BUDGET if max_budget is None else min(DEFAULT_TUBE_BUDGET, max_budget)
        try:
            return TubeSettings.resolve(case, job, default_budget)
        except CaseError as exc:
            raise exc.under(("job",)) from None
    if kind is JobKind.simulate:
        return SimulateSettings(altitudes_m=_altitudes(case, job.altitudes_m, ()))
    if not case.uncertainty:
        raise CaseError.of([Problem(("uncertainty",), f"a {kind.value} job needs at least one uncertain parameter")])
    varied = job.parameters or case.parameter_names
    parameters = tuple(n for n in case.parameter_names if n in varied)  # case order
    values: dict[str, Any] = {
        "seed": DEFAULT_SEED if job.seed is None else job.seed,
        "altitudes_m": _altitudes(case, job.altitudes_m, parameters),
        "parameters": parameters,
    }
    try:
        if kind is JobKind.montecarlo:
            n = DEFAULT_MONTECARLO_N if job.n is None else job.n
            return MonteCarloSettings(n=n, design=job.design or "random", zones=job.zones, **values)
        n = DEFAULT_SOBOL_N if job.n is None else job.n
        return SensitivitySettings(n=n, second_order=job.second_order, **values)
    except ValidationError as exc:
        raise CaseError.from_validation(exc, ("job",)) from None


def _altitudes(case: Case, altitudes_m: Any, varied: Any) -> tuple[float, ...]:
    try:
        return resolve_altitudes(case, altitudes_m, varied)
    except CaseError as exc:
        raise exc.under(("job",)) from None


# -- cost estimate ---------------------------------------------------------------------------------
_CALIBRATION_DESCENTS = 32
_rate_lock = threading.Lock()
_rate: dict[int, float] = {}


def descents_per_s(threads: int) -> float:
    """CE-5 descents per second of one worker process with ``threads`` numba threads.

    Measured once per process (lazily, then cached): a warm-up run, then 32 dispersed CE-5 descents
    timed in one batch, as a worker simulates them.
    """
    with _rate_lock:
        if threads not in _rate:
            _rate[threads] = _calibrate(threads)
        return _rate[threads]


def _calibrate(threads: int) -> float:
    import numba
    import numpy as np

    from app.engine import load_case
    from app.engine.sampling import sample_deviations

    case = load_case("ce5")
    U = sample_deviations(case.uncertainty, _CALIBRATION_DESCENTS, seed=0)
    before = numba.get_num_threads()
    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]
    try:
        case.simulate_batch(np.zeros((1, len(case.uncertainty))), [case.ground_altitude_m])  # compile, warm up
        start = time.perf_counter()
        case.simulate_batch(U, [case.ground_altitude_m])
        elapsed = time.perf_counter() - start
    finally:
        numba.set_num_threads(before)
    return _CALIBRATION_DESCENTS / max(elapsed, 1e-9)


_optimiser_lock = threading.Lock()
_optimiser_s: list[float] = []


def optimiser_s_per_evaluation() -> float:
    """Seconds of MOEA/D's own work (pymoo's ask and tell, the archive) per objective evaluation.

    A tube's optimiser costs about as much per evaluation as a descent does (about 1 ms against
    1.2 ms), so an estimate from the descent rate alone would promise half the time. Measured once
    per process (lazily, then cached): two lock-stepped subproblems of a cost-free linear map,
    population 20 for 10 generations (440 evaluations, after a warm-up run).
    """
    with _optimiser_lock:
        if not _optimiser_s:
            _optimiser_s.append(_calibrate_optimiser())
        return _optimiser_s[0]


def _calibrate_optimiser() -> float:
    from app.engine import MapParameter
    from app.engine.reach import LinearMap, plan_tube, solve_subproblems

    model = LinearMap(
        ((1.0, 2.0, 0.5, 0.0, 1.0, 3.0), (0.0, 1.0, 2.0, 1.0, -1.0, 0.5)),
        tuple(MapParameter(name, "u", 1.0) for name in "abcdef"),
    )
    job = {"altitudes_m": [1000.0], "parameters": list("abcdef"), "n": 0, "population": 20}
    solve_subproblems(model, plan_tube(model, TubeSettings.from_job(model, {**job, "generations": 1}))[:2])
    subs = plan_tube(model, TubeSettings.from_job(model, {**job, "generations": 10}))[:2]
    start = time.perf_counter()
    results = solve_subproblems(model, subs)
    elapsed = time.perf_counter() - start
    return elapsed / max(sum(r.evaluations for r in results), 1)


def estimate(resolved: ResolvedJob, worker_processes: int | None = None) -> dict[str, Any]:
    """Cost of a resolved job before it is submitted: run size, budget and expected wall time.

    ``estimated_s`` = simulations / (rate x worker processes), where the rate is this process's
    measured descents per second with the cores one worker process gets (all cores shared evenly by
    the worker processes, default one process per core). A tube adds its optimiser's own work, the
    planned evaluations x :func:`optimiser_s_per_evaluation`, shared by the processes too (one
    lock-step part each).
    """
    cores = os.cpu_count() or 1
    processes = worker_processes or cores
    rate = descents_per_s(max(1, cores // processes))
    seconds = resolved.simulations / rate
    out: dict[str, Any] = {
        "kind": resolved.kind.value,
        "simulations": resolved.simulations,
        "budget": resolved.budget,
        "rate_descents_per_s": round(rate, 2),
        "worker_processes": processes,
        "settings": resolved.settings.model_dump(mode="json"),
    }
    if isinstance(resolved.settings, TubeSettings):
        per_evaluation = optimiser_s_per_evaluation()
        seconds += resolved.settings.planned_evaluations * per_evaluation
        out["method"] = resolved.settings.method
        out["optimiser_s_per_evaluation"] = round(per_evaluation, 6)
        if resolved.settings.method == "faces":
            # The budget bounds the run; refinement stops earlier once the boundary is within tolerance.
            out["simulations_bound"] = "at most"
    out["estimated_s"] = round(seconds / processes, 3)
    return out
