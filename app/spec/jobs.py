"""Job kinds, the ``job`` object of a spec, the request body, and each kind's resolved settings.

A spec is a Case plus an optional ``job`` object (:class:`JobSettings`): one object for every kind,
so that one spec file runs with every command; each field says which kinds read it. Resolving a
request (``app.preflight``) turns it into one kind's settings (:class:`SimulateSettings`,
:class:`MonteCarloSettings`, :class:`SensitivitySettings`, or the tube's
``app.engine.reach.TubeSettings``) with every default filled in from the constants below, defined
here once.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated, Any, Literal, Self

from pydantic import Field, Strict, model_validator

from app.spec.base import ResolvedModel, SpecModel, described, raise_problems, require
from app.spec.case import Case
from app.spec.errors import Problem
from app.spec.limits import LIMITS, WEBHOOK_URL_MAX_CHARS
from app.spec.parameters import PARAMETER_NAMES, STATE_PARAMETERS
from app.spec.zones import ZoneCollection

#: Seed of every job that names none.
DEFAULT_SEED = 0
#: Monte Carlo runs of a montecarlo job, and of a tube's Monte Carlo check (the paper gives no count).
DEFAULT_MONTECARLO_N = 2000
#: Sobol' base count N of a sensitivity job (N (k + 2) + 1 simulations; docs/sensitivity.md uses 1024).
DEFAULT_SOBOL_N = 1024
#: MOEA/D population and generations of the paper (section 5.1).
PAPER_POPULATION = 200
PAPER_GENERATIONS = 100
#: Budget of a tube job that names no budget, population or generations (what the map's form submits).
#: The paper's run is 784,534 simulations (about 50 minutes on two cores); 20,000 gives at least
#: 99.58 % of its ring area at every CE-5 altitude (docs/tube.md) in seconds. The paper's run is
#: asked for by naming its population and generations (200 and 100).
DEFAULT_TUBE_BUDGET = 20_000

#: Budget of a faces tube that names none: the CE-5 tube at the paper's five altitudes converges to
#: its default tolerance in about 1,200 simulations plus the interior and Monte Carlo checks
#: (BENCHMARKS.md, "Tube accuracy"); 10,000 leaves room for wider boxes and more altitudes.
DEFAULT_FACES_BUDGET = 10_000
#: Boundary accuracy the faces method refines to, metres: a fifth of the 10 m the accuracy bench
#: judges by (a piece's error is estimated, not bounded, so the margin is kept).
DEFAULT_TOLERANCE_M = 2.0
#: Random points inside the decision box that check the faces method's region (docs/tube.md).
DEFAULT_INTERIOR_CHECK_N = 256

#: Tube boundary methods, by the name `job.method` takes. A second method is one more entry here
#: (and its solver in app.engine.reach); every check, schema and document reads this table.
TUBE_METHODS: dict[str, str] = {
    "faces": "exact for any shape: the region traced from the images of the decision box's 2-faces, refined "
    "where the boundary is uncertain until tolerance_m (Polygon or MultiPolygon with holes; docs/tube.md)",
    "moead": "the paper's: eight bi-objective quadrant problems per altitude solved by MOEA/D (pymoo, "
    "Tchebycheff), rings from the union of their boundary candidates (star-shaped about the nominal point)",
}

MontecarloDesign = Literal["random", "sobol"]
InitialPopulation = Literal["random", "corners", "edges"]
TubeMethod = Literal["faces", "moead"]
DEFAULT_TUBE_METHOD: TubeMethod = "faces"
#: Job fields only the paper's method reads: naming one without a method asks for it.
MOEAD_FIELDS = ("population", "generations", "initial")
JobAltitude = Annotated[float, Strict(), LIMITS["job.altitudes_m[]"]]
ParameterName = Annotated[str, Strict(), Field(max_length=64, json_schema_extra={"enum": list(PARAMETER_NAMES)})]


class JobKind(StrEnum):
    """What a job computes."""

    simulate = "simulate"
    montecarlo = "montecarlo"
    sensitivity = "sensitivity"
    tube = "tube"


class SobolSelection(SpecModel):
    """A Sobol' result (sobol.json) whose screened ``selected`` list the tube optimises.

    The rest of the document (indices, confidence intervals, ...) is carried but not read.
    """

    model_config = SpecModel.model_config | {"extra": "ignore"}

    selected: Annotated[tuple[ParameterName, ...], Strict(False)] = described(
        "Parameters kept by the Sobol' screening.", min_length=1, max_length=len(PARAMETER_NAMES)
    )


_ALTITUDES = (
    "Altitudes to report, m above sea level (montecarlo, sensitivity, tube; simulate prints crossings). Each must "
    "satisfy ground <= h < lowest deployment; default: the paper's 9, 7, 5, 3, 1 km within that."
)
_PARAMETERS = (
    "Uncertain parameters to vary, names from the case's uncertainty list (montecarlo, sensitivity: default all; "
    "tube: default the paper's six that the case has)."
)


WebhookEvent = Literal["started", "succeeded", "failed", "cancelled"]
#: What a webhook is told when it names no events: the job's end, whichever it is.
DEFAULT_WEBHOOK_EVENTS: tuple[WebhookEvent, ...] = ("succeeded", "failed", "cancelled")


class Webhook(SpecModel):
    """Where the service POSTs the job's status when it reaches one of ``events`` (all kinds).

    The body is the job as ``GET /api/v1/jobs/{id}`` returns it, under ``job``, signed with the
    team's secret (``X-Tubes-Signature``, see the README); the host must be on the server's
    allow-list (``TUBES_WEBHOOK_ALLOWED_HOSTS``).
    """

    url: Annotated[str, Strict(), Field(pattern=r"^[hH][tT][tT][pP][sS]?://[^\s]+$")] = described(
        "Callback URL, http:// or https://, on a host the server allows; redirects are not followed.",
        max_length=WEBHOOK_URL_MAX_CHARS,
    )
    events: Annotated[tuple[WebhookEvent, ...], Strict(False)] = described(
        "When to call: started (a worker took the job, again after a lost worker), succeeded, failed, "
        "cancelled; default the three ends.",
        default=DEFAULT_WEBHOOK_EVENTS,
        min_length=1,
        max_length=4,
    )

    @model_validator(mode="after")
    def _events_once(self) -> Self:
        raise_problems(
            "Webhook",
            [
                Problem(("events", j), f"{e!r} appears twice: events must not repeat a value")
                for j, e in enumerate(self.events)
                if e in self.events[:j]
            ],
        )
        return self


class JobSettings(SpecModel):
    """The optional ``job`` object of a spec; every field is optional (the service fills defaults)."""

    seed: Annotated[int, LIMITS["job.seed"]] | None = described(
        f"Random seed (all kinds; default {DEFAULT_SEED}): same spec + same seed = same result.", default=None
    )
    altitudes_m: Annotated[tuple[JobAltitude, ...], Strict(False)] | None = described(
        _ALTITUDES, default=None, min_length=1, max_length=50
    )
    n: Annotated[int, LIMITS["job.n"]] | None = described(
        f"montecarlo: runs, >= 1 (default {DEFAULT_MONTECARLO_N}); sensitivity: Sobol' base count, a power of "
        f"two (default {DEFAULT_SOBOL_N}); tube: runs of the Monte Carlo check, 0 = none "
        f"(default {DEFAULT_MONTECARLO_N}).",
        default=None,
    )
    budget: Annotated[int, LIMITS["job.budget"]] | None = described(
        "Most simulations this job may run (all kinds); a tube reduces its run to fit (default for a tube that "
        f"names no budget, population or generations: {DEFAULT_TUBE_BUDGET}; POST /api/v1/jobs/estimate gives "
        "its time).",
        default=None,
    )
    method: TubeMethod | None = described(
        "tube: how the boundary is found; "
        + "; ".join(f"{name} = {what}" for name, what in TUBE_METHODS.items())
        + f" (default {DEFAULT_TUBE_METHOD}; moead when population, generations or initial is given).",
        default=None,
    )
    tolerance_m: Annotated[float, Strict(False), LIMITS["job.tolerance_m"]] | None = described(
        f"tube, faces method: boundary accuracy to refine to, m (default {DEFAULT_TOLERANCE_M:g}); the budget "
        f"caps the refinement (default {DEFAULT_FACES_BUDGET}).",
        default=None,
    )
    population: Annotated[int, LIMITS["job.population"]] | None = described(
        f"tube: MOEA/D population per subproblem (default {PAPER_POPULATION}, the paper's).", default=None
    )
    generations: Annotated[int, LIMITS["job.generations"]] | None = described(
        f"tube: MOEA/D generations per subproblem (default {PAPER_GENERATIONS}, the paper's).", default=None
    )
    parameters: Annotated[tuple[ParameterName, ...], Strict(False)] | None = described(
        _PARAMETERS, default=None, min_length=1, max_length=len(PARAMETER_NAMES)
    )
    initial: InitialPopulation | None = described(
        "tube: initial populations, uniform in the box (random, the paper's) or seeded with the box's corners "
        "(and edge midpoints); default random, seeded when the budget reduces the run.",
        default=None,
    )
    mc_seed: Annotated[int, LIMITS["job.mc_seed"]] | None = described(
        "tube: seed of the Monte Carlo check (default derived from seed).", default=None
    )
    n_angles: Annotated[int, LIMITS["job.n_angles"]] | None = described(
        "tube: vertices of the rings' common angular grid (default 360).", default=None
    )
    sensitivity: SobolSelection | None = described(
        "tube: a sensitivity result whose `selected` parameters are optimised (when `parameters` is not given).",
        default=None,
    )
    design: MontecarloDesign | None = described(
        "montecarlo, tube: the Monte Carlo sample's points, pseudo-random or scrambled Sobol'. Default random for "
        "a montecarlo job and a moead tube (the paper's target shooting), sobol for a faces tube: its probability "
        "regions and zone probabilities, about half the spread for the same runs (docs/live.md).",
        default=None,
    )
    second_order: bool = described("sensitivity: also estimate S2 (2N (k + 1) + 1 runs).", default=False)
    zones: ZoneCollection | None = described(
        "tube, montecarlo: hazard zones (GeoJSON FeatureCollection of named Polygons): reachability, landing "
        "probability with its 95 % interval, closest approach (docs/live.md).",
        default=None,
    )
    webhook: Webhook | None = described(
        "All kinds: a URL the service POSTs the job's status to when it starts or ends (signed; see the README).",
        default=None,
    )

    @model_validator(mode="after")
    def _no_repeats(self) -> Self:
        problems = []
        for key in ("altitudes_m", "parameters"):
            values = getattr(self, key) or ()
            problems += [
                Problem((key, j), f"{v!r} appears twice: {key} must not repeat a value")
                for j, v in enumerate(values)
                if v in values[:j]
            ]
        raise_problems("JobSettings", problems)
        return self


class Spec(Case):
    """A Case plus the optional job settings: the ``spec`` of a request, and a spec file of the CLI."""

    job: JobSettings | None = described("Job settings (see each field for the kinds that read it).", default=None)

    @model_validator(mode="after")
    def _job_names_case_parameters(self) -> Self:
        if self.job is None:
            return self
        # With a tracked state its measurement parameters replace the deployment's (app.spec.state).
        known = self.parameter_names + (tuple(STATE_PARAMETERS) if self.state is not None else ())
        raise_problems(
            "Spec",
            [
                Problem(("job", "parameters", j), f"{name!r} is not in this case's uncertainty list {list(known)}")
                for j, name in enumerate(self.job.parameters or ())
                if name not in known
            ],
        )
        return self

    def case(self) -> Case:
        """The Case alone (no second validation: every value was checked when this Spec was built)."""
        values = {name: getattr(self, name) for name in Case.model_fields}
        return Case.model_construct(_fields_set=self.model_fields_set - {"job"}, **values)

    def settings(self) -> JobSettings:
        """The job settings (an empty object when the spec has none)."""
        return self.job if self.job is not None else JobSettings()


class JobCreate(SpecModel):
    """A job to run: its kind and the spec (a Case, optionally with job settings under `job`)."""

    # strict=False here only: strict mode would want a JobKind instance, but JSON carries a string.
    kind: JobKind = Field(strict=False, description="simulate | montecarlo | sensitivity | tube")
    spec: Spec = described("The case and its optional job settings.")


# -- resolved settings of each kind (built by app.preflight, stored with the job) ------------------
class SimulateSettings(ResolvedModel):
    """A nominal descent."""

    kind: Literal["simulate"] = "simulate"
    altitudes_m: tuple[float, ...] = described("Altitudes whose crossings are reported, highest first, m.")


class _Sampling(ResolvedModel):
    """What a job that samples the box (Monte Carlo, Sobol') is told besides its size."""

    seed: int = described("Random seed.")
    altitudes_m: tuple[float, ...] = described("Altitudes recorded, highest first, m (the ground is added).")
    parameters: tuple[str, ...] = described("Parameters sampled, in case order (the others stay nominal).")


class MonteCarloSettings(_Sampling):
    """Monte Carlo target shooting."""

    kind: Literal["montecarlo"] = "montecarlo"
    n: Annotated[int, LIMITS["job.n@montecarlo"]] = described("Sampled runs (the nominal run is added).")
    design: MontecarloDesign = described("Sample design.")
    zones: ZoneCollection | None = described("Hazard zones whose landing probability is reported.", default=None)


class SensitivitySettings(_Sampling):
    """Sobol' indices."""

    kind: Literal["sensitivity"] = "sensitivity"
    n: Annotated[int, LIMITS["job.n@sensitivity"]] = described("Sobol' base count N, a power of two.")
    second_order: bool = described("Also estimate S2.")

    @model_validator(mode="after")
    def _power_of_two(self) -> Self:
        n, lower = self.n, 1 << (self.n.bit_length() - 1)
        return require(
            self, n == lower, ("n",), f"{n} must be a power of two for Sobol' sampling (e.g. {lower} or {2 * lower})"
        )

    @property
    def runs_per_base(self) -> int:
        """Simulations per base row: k + 2, or 2k + 2 with second-order indices."""
        k = len(self.parameters)
        return 2 * k + 2 if self.second_order else k + 2


def example_jobs() -> dict[str, tuple[str, dict[str, Any]]]:
    """One example ``job`` object per kind (OpenAPI examples, docs): kind -> (summary, job)."""
    return {
        JobKind.simulate.value: ("The nominal descent of CE-5", {}),
        JobKind.montecarlo.value: (
            "Monte Carlo, 500 runs, two altitudes",
            {"n": 500, "seed": 1, "altitudes_m": [5000, 3000]},
        ),
        JobKind.sensitivity.value: ("Sobol' indices, N = 64", {"n": 64, "seed": 2}),
        JobKind.tube.value: (
            "A reachable tube at 3 km and the ground, exact for any shape (the faces method, 1 m tolerance)",
            {"altitudes_m": [3000, 1000], "method": "faces", "tolerance_m": 1.0, "n": 200, "seed": 3},
        ),
    }
