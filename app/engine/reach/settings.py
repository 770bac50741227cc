"""What determines a tube job: :class:`TubeSettings` (resolved from a spec's ``job`` object against the
model), the seed designs of seeded initial populations, and the budget arithmetic.

The defaults (the paper's six parameters, altitudes, population and generations, the Monte Carlo
check's size) and the limits of every job field are the spec's (``app.spec``); this module derives
what only the model and the budget decide: which altitudes every descent crosses, the decision
vector, and the population and generations that fit the budget.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from typing import Any, Literal

import numpy as np
from pydantic import ValidationError

from app.engine.descent_model import DescentModel
from app.engine.reach.model import FloatArray
from app.engine.tube import DEFAULT_N_ANGLES, FRAMES_DEG
from app.spec import (
    DEFAULT_FACES_BUDGET,
    DEFAULT_INTERIOR_CHECK_N,
    DEFAULT_MONTECARLO_N,
    DEFAULT_SEED,
    DEFAULT_TOLERANCE_M,
    DEFAULT_TUBE_BUDGET,
    DEFAULT_TUBE_METHOD,
    LIMITS,
    MOEAD_FIELDS,
    PAPER_ALTITUDES_M,
    PAPER_GENERATIONS,
    PAPER_PARAMETERS,
    PAPER_POPULATION,
    CaseError,
    InitialPopulation,
    JobSettings,
    MontecarloDesign,
    Problem,
    ResolvedModel,
    TubeMethod,
    resolve_altitudes,
)
from app.spec.parameters import STATE_PARAMETERS
from app.spec.zones import ZoneCollection

__all__ = [
    "PAPER_ALTITUDES_M",
    "PAPER_GENERATIONS",
    "PAPER_PARAMETERS",
    "PAPER_POPULATION",
    "TubeSettings",
    "seed_count",
    "seed_design",
]

_POPULATION = LIMITS["job.population"]
_MC_N = LIMITS["job.n@tube"]
#: Neighbourhood size and neighbour-mating probability of the original MOEA/D settings.
N_NEIGHBORS = 20
PROB_NEIGHBOR_MATING = 0.9
#: Distribution indices of SBX and polynomial mutation (Deb's and MOEA/D's usual 20).
SBX_ETA = 20.0
PM_ETA = 20.0
#: Largest seed design: beyond it the seeds would cost more than they save.
MAX_SEEDS = 4096
#: A reduced run seeds its populations when the design costs at most this share of the budget.
SEED_BUDGET_SHARE = 0.05
# Budget mode: generations per population member. Measured on CE-5 at 20,000 simulations
# (docs/tube.md): population 30 for 14 generations gave larger 9 km rings than 21 for 21 or 14 for 31,
# the seeds already standing where a random start needs generations to go.
_BUDGET_GENERATIONS_PER_MEMBER = 0.5


def _check_parameters(model: DescentModel, job: JobSettings) -> tuple[str, ...]:
    known = [p.name for p in model.uncertainty]
    where: tuple[str, ...] = ("parameters",)
    raw = job.parameters
    if raw is None and job.sensitivity is not None:
        # A Sobol result (sobol.json) carries the screened parameter list the tube should optimise.
        raw, where = job.sensitivity.selected, ("sensitivity", "selected")
    if raw is None:
        # The paper's six where the case has them (and a tracked state's, which replace the
        # deployment's); a case with none of them (a test map) varies all.
        chosen = [n for n in (*PAPER_PARAMETERS, *STATE_PARAMETERS) if n in known] or known
        return tuple(n for n in known if n in chosen)
    problems = [
        Problem((*where, j), f"unknown parameter {name!r}; known: {', '.join(known)}")
        for j, name in enumerate(raw)
        if name not in known
    ]
    problems += [
        Problem(where, f"parameter {p.name!r} has half width {p.half_width}: nothing to optimise")
        for p in model.uncertainty
        if p.name in raw and not float(p.half_width) > 0
    ]
    if problems:
        raise CaseError.of(problems)
    # Case order, so that decision-vector columns never get permuted.
    return tuple(n for n in known if n in raw)


def seed_count(initial: str, n_parameters: int) -> int:
    """Vectors of a seed design: 0 (random), 2^d (corners) or 2^d + d 2^(d-1) (corners and edge midpoints)."""
    d = n_parameters
    if initial == "corners":
        return 2**d
    if initial == "edges":
        return 2**d + d * 2 ** (d - 1)
    return 0


def seed_design(initial: str, n_parameters: int) -> FloatArray:
    """The seed design in units of the half widths: rows in {-1, 0, 1}^d.

    "corners": every vertex of the box. "edges": the vertices, then the midpoint of every edge (one
    coordinate 0, the others +-1). For a map close to linear the image's vertices are images of box
    vertices and its edges images of box edges, so these points lie on or near the image's boundary.
    """
    d = n_parameters
    if initial == "random" or d == 0:
        return np.zeros((0, d))
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=d)))
    if initial == "corners":
        return corners
    rows = [corners]
    for i in range(d):
        others = np.array(list(itertools.product((-1.0, 1.0), repeat=d - 1)), dtype=np.float64).reshape(
            2 ** (d - 1), d - 1
        )
        rows.append(np.insert(others, i, 0.0, axis=1))
    return np.vstack(rows)


def _seeds_and_check(job: JobSettings) -> tuple[int, int, int]:
    """The job's seed, Monte Carlo check size and the check's seed (derived from the seed when not given).

    Raises
    ------
    CaseError
        ``n`` outside the check's limit.
    """
    seed = DEFAULT_SEED if job.seed is None else job.seed
    mc_n = DEFAULT_MONTECARLO_N if job.n is None else job.n
    if not _MC_N.contains(mc_n):
        raise CaseError.of([Problem(("n",), _MC_N.problem(mc_n))])
    mc_seed = job.mc_seed
    if mc_seed is None:
        mc_seed = int(np.random.SeedSequence([seed, 0x4D43]).generate_state(1)[0])
    return seed, mc_n, mc_seed


def _common_fields(
    job: JobSettings, parameters: tuple[str, ...], altitudes: tuple[float, ...], design: MontecarloDesign
) -> dict[str, Any]:
    """The settings every method resolves alike: decision vector, altitudes, seeds, check, grid, zones.

    ``design``: the method's default design of the Monte Carlo sample, when the job names none.
    """
    seed, mc_n, mc_seed = _seeds_and_check(job)
    return {
        "altitudes_m": altitudes,
        "parameters": parameters,
        "seed": seed,
        "mc_n": mc_n,
        "mc_seed": mc_seed,
        "mc_design": job.design or design,
        "n_angles": DEFAULT_N_ANGLES if job.n_angles is None else job.n_angles,
        "zones": job.zones,
    }


def _subproblem_cost(population: int, generations: int) -> int:
    """Most simulations one subproblem is charged: its population x (generations + 1) evaluations.

    Seeded initial members are charged too although the plan simulated them already: the charge then
    equals ``planned_evaluations``, the figure the service's preflight compares with the budget, and
    the saving shows as actual simulations below the budget.
    """
    return population * (generations + 1)


def _derive_run(
    budget: int | None,
    n_subproblems: int,
    overhead: int,
    population: int | None,
    generations: int | None,
    n_seeds: int = 0,
) -> tuple[int, int, str]:
    """Population and generations that fit the budget, and a note saying what was reduced.

    Every subproblem is costed by :func:`_subproblem_cost`, as if the cache never hit: the budget is an
    upper bound that a job keeps whatever the cache saves.
    """
    pop0 = population if population is not None else PAPER_POPULATION
    gen0 = generations if generations is not None else PAPER_GENERATIONS

    def fits(p: int, g: int) -> bool:
        return budget is None or overhead + n_subproblems * _subproblem_cost(p, g) <= budget

    def most_generations(p: int, cap: int) -> int:
        g = 0
        while g < cap and fits(p, g + 1):
            g += 1
        return g

    if fits(pop0, gen0):
        return pop0, gen0, "" if budget is None or n_seeds == 0 else f"budget {budget}: seeded initial populations"
    assert budget is not None
    p_min = int(_POPULATION.low or 1)
    if not fits(p_min, 1):
        minimum = overhead + n_subproblems * _subproblem_cost(p_min, 1)
        raise CaseError(
            "budget",
            f"{budget} simulations cannot run {n_subproblems} subproblems: at least {minimum} are needed "
            f"({overhead} for the nominal runs, seeds and the Monte Carlo check, population {p_min} for one "
            "generation per subproblem)",
        )
    if population is not None:
        gen = most_generations(population, gen0)
        if gen < 1:
            raise CaseError(
                "budget",
                f"{budget} simulations cannot run population {population} for one generation on "
                f"{n_subproblems} subproblems",
            )
        return population, gen, f"budget {budget}: early stop after {gen} of {gen0} generations"
    if generations is not None:
        pop = max((p for p in range(p_min, PAPER_POPULATION + 1) if fits(p, generations)), default=0)
        if pop:
            return pop, generations, f"budget {budget}: population reduced from {PAPER_POPULATION} to {pop}"
        gen = most_generations(p_min, generations)
        return (
            p_min,
            gen,
            f"budget {budget}: population {p_min} and early stop after {gen} of {generations} generations",
        )
    # Neither given: the largest population that still runs generations ~ ratio x members.
    pop, gen = p_min, most_generations(p_min, PAPER_GENERATIONS)
    for p in range(PAPER_POPULATION, p_min - 1, -1):
        g = most_generations(p, PAPER_GENERATIONS)
        if g >= min(PAPER_GENERATIONS, int(_BUDGET_GENERATIONS_PER_MEMBER * p)):
            pop, gen = p, g
            break
    return (
        pop,
        gen,
        (
            f"budget {budget}: population {pop} (paper {PAPER_POPULATION}) and {gen} generations "
            f"(paper {PAPER_GENERATIONS}) per subproblem"
        ),
    )


class TubeSettings(ResolvedModel):
    """Everything that determines a tube job's result (frozen; build it with :meth:`resolve`).

    Attributes
    ----------
    method : str
        The boundary method (``app.spec.TUBE_METHODS``): "faces" (the default, traced from the box's
        2-faces, :mod:`app.engine.reach.faces`) or "moead", the paper's.
    tolerance_m : float
        faces: the boundary accuracy refinement aims at, metres.
    check_n : int
        faces: random points inside the box that check the traced regions.
    altitudes_m : tuple of float
        Ring altitudes above sea level, highest first, metres.
    parameters : tuple of str
        Decision vector: the uncertain parameters optimised, in case order; the others stay nominal.
    population, generations : int
        MOEA/D population (= number of weight vectors) and generations per subproblem, after any
        reduction for the budget.
    budget : int or None
        Maximum simulations of the whole job (nominal runs, every subproblem, Monte Carlo check); the
        default budget when the job names none and no population or generations either.
    seed : int
        Seed of the optimiser; subproblem i uses a stream derived from (seed, i).
    mc_n : int
        Monte Carlo samples of the comparison (0 skips it).
    mc_seed : int
        Seed of the Monte Carlo comparison, independent of the optimiser's streams.
    mc_design : {"random", "sobol"}
        Points of the Monte Carlo sample: pseudo-random (the paper's, and a moead tube's default) or
        scrambled Sobol' (a faces tube's default). A stored resolution without it was random.
    n_neighbors, prob_neighbor_mating, sbx_eta, pm_eta :
        MOEA/D neighbourhood size, probability of mating within it, SBX and PM distribution indices.
    n_angles : int
        Vertex count of the common angular grid of the rings.
    frames_deg : tuple of float
        Rotations of the frame S_O^H (0 and 45 degrees: eight subproblems per altitude).
    initial : {"random", "corners", "edges"}
        Initial populations: uniform in the box (the paper), or seeded with the box corners (and the
        midpoints of its edges).
    requested_population, requested_generations : int or None
        What the job asked for (None: the paper's defaults), before any budget reduction.
    budget_note : str
        What the budget reduced, empty if nothing.
    """

    kind: Literal["tube"] = "tube"
    method: TubeMethod = DEFAULT_TUBE_METHOD
    altitudes_m: tuple[float, ...]
    parameters: tuple[str, ...]
    population: int = PAPER_POPULATION
    generations: int = PAPER_GENERATIONS
    budget: int | None = None
    seed: int = DEFAULT_SEED
    mc_n: int = DEFAULT_MONTECARLO_N
    mc_seed: int = 1
    mc_design: MontecarloDesign = "random"
    n_neighbors: int = N_NEIGHBORS
    prob_neighbor_mating: float = PROB_NEIGHBOR_MATING
    sbx_eta: float = SBX_ETA
    pm_eta: float = PM_ETA
    n_angles: int = DEFAULT_N_ANGLES
    frames_deg: tuple[float, ...] = FRAMES_DEG
    initial: InitialPopulation = "random"
    requested_population: int | None = None
    requested_generations: int | None = None
    budget_note: str = ""
    zones: ZoneCollection | None = None
    tolerance_m: float = DEFAULT_TOLERANCE_M
    check_n: int = DEFAULT_INTERIOR_CHECK_N

    @property
    def n_subproblems(self) -> int:
        """MOEA/D subproblems of the job: 4 quadrants x frames x altitudes (0 for the faces method)."""
        if self.method == "faces":
            return 0
        return 4 * len(self.frames_deg) * len(self.altitudes_m)

    @property
    def n_seeds(self) -> int:
        """Seed vectors simulated in the plan (0 for random initial populations and for the faces method)."""
        if self.method == "faces":
            return 0
        return seed_count(self.initial, len(self.parameters))

    @property
    def overhead_simulations(self) -> int:
        """Simulations outside the boundary search: nominal crossings and trajectory, seeds (moead) or the
        additivity and interior checks (faces), Monte Carlo + its nominal."""
        if self.method == "faces":
            from app.engine.reach.faces import additivity_runs

            extra = self.check_n + additivity_runs(len(self.parameters))
        else:
            extra = self.n_seeds
        return 2 + extra + (self.mc_n + 1 if self.mc_n > 0 else 0)

    @property
    def planned_evaluations(self) -> int:
        """Objective evaluations of all MOEA/D subproblems: population x (generations + 1) each (faces: 0)."""
        return self.n_subproblems * _subproblem_cost(self.population, self.generations)

    @property
    def mesh_budget(self) -> int:
        """faces: the simulations the face mesh (base and refinement) may use."""
        return max(0, (self.budget or 0) - self.overhead_simulations)

    @property
    def max_simulations(self) -> int:
        """Upper bound of the job's simulations, what the budget is checked against: the run size.

        faces: the budget (refinement stops earlier when every boundary piece is within tolerance).
        """
        if self.method == "faces":
            return int(self.budget or 0)
        return self.overhead_simulations + self.planned_evaluations

    @staticmethod
    def resolve(
        model: DescentModel, job: JobSettings, default_budget: int | None = DEFAULT_TUBE_BUDGET
    ) -> TubeSettings:
        """Derive the run from a spec's validated ``job`` settings and the model.

        Parameters
        ----------
        model : Case or any descent model
            Gives the uncertain parameters, the ground and the deployment altitude.
        job : app.spec.JobSettings
            Fields read: ``method``, ``altitudes_m``, ``parameters`` (or ``sensitivity.selected``),
            ``population``, ``generations``, ``budget``, ``seed``, ``n`` (Monte Carlo samples of the
            comparison), ``mc_seed``, ``design`` (of that sample), ``n_angles``, ``initial``
            (default random, seeded when the budget reduces the run). The other fields belong to
            other kinds.
        default_budget : int or None
            The budget of a job that names no budget, population or generations (default
            ``app.spec.DEFAULT_TUBE_BUDGET``: a default job runs in seconds, not the paper's 50
            minutes); None runs the paper's settings then.

        Raises
        ------
        CaseError
            Every problem, located in the job object (``altitudes_m[i]`` outside the flight,
            ``parameters[j]`` unknown, ``n`` over the check's limit, ``budget`` too small for the
            smallest run, ...); :meth:`CaseError.under` puts them under ``job``.
        """
        parameters = _check_parameters(model, job)
        altitudes = resolve_altitudes(model, job.altitudes_m, parameters)
        method = job.method
        if method is None:
            method = "moead" if any(getattr(job, f) is not None for f in MOEAD_FIELDS) else DEFAULT_TUBE_METHOD
        if method == "faces":
            return TubeSettings._resolve_faces(model, job, parameters, altitudes, default_budget)
        if job.tolerance_m is not None:
            raise CaseError.of([Problem(("tolerance_m",), "only the faces method reads tolerance_m; drop it or "
                                        "set method to faces")])  # fmt: skip
        defaulted = job.budget is None and job.population is None and job.generations is None
        if defaulted and default_budget is not None:
            job = job.model_copy(update={"budget": default_budget})
        _, mc_n, _ = _seeds_and_check(job)  # the check size decides the run; _common_fields keeps the seeds
        n_sub = 4 * len(FRAMES_DEG) * len(altitudes)
        overhead = 2 + (mc_n + 1 if mc_n > 0 else 0)
        d = len(parameters)
        initial = job.initial
        if initial is not None and seed_count(initial, d) > MAX_SEEDS:
            raise CaseError.of(
                [Problem(("initial",), f"{d} parameters give {seed_count(initial, d)} {initial} seeds "
                         f"(at most {MAX_SEEDS}); use 'random'")]
            )  # fmt: skip
        if initial is None:
            # The paper's random start unless the budget forces a reduced run; there, seeding the box's
            # corners and edge midpoints buys most of the area for a few simulations.
            _, _, note = _derive_run(job.budget, n_sub, overhead, job.population, job.generations)
            initial = "random"
            if note and job.budget is not None:
                for kind in ("edges", "corners"):
                    if seed_count(kind, d) <= min(MAX_SEEDS, SEED_BUDGET_SHARE * job.budget):
                        initial = kind
                        break
        overhead += seed_count(initial, d)
        pop, gen, note = _derive_run(job.budget, n_sub, overhead, job.population, job.generations)
        if defaulted and note:
            note = f"default {note}"
        return TubeSettings(
            method="moead",
            **_common_fields(job, parameters, altitudes, "random"),  # the paper's target shooting
            population=pop,
            generations=gen,
            budget=job.budget,
            initial=initial,
            requested_population=job.population,
            requested_generations=job.generations,
            budget_note=note,
        )

    @staticmethod
    def _resolve_faces(
        model: DescentModel,
        job: JobSettings,
        parameters: tuple[str, ...],
        altitudes: tuple[float, ...],
        default_budget: int | None,
    ) -> TubeSettings:
        """The faces method's settings: budget, tolerance, checks; the MOEA/D fields are refused."""
        from app.engine.reach.faces import TRANSLATION_PARAMETERS, base_nodes

        problems = [
            Problem((f,), f"{f} is a setting of the moead method; the faces method has none (set method to moead)")
            for f in MOEAD_FIELDS
            if getattr(job, f) is not None
        ]
        if len(parameters) < 2:
            problems.append(
                Problem(("parameters",), f"the faces method needs at least 2 parameters, got {len(parameters)} "
                        "(a single parameter's image is a curve; use method moead)")
            )  # fmt: skip
        if problems:
            raise CaseError.of(problems)
        budget = job.budget
        note = ""
        if budget is None:
            budget = DEFAULT_FACES_BUDGET if default_budget is None else min(DEFAULT_FACES_BUDGET, default_budget)
            note = f"default budget {budget}"
        settings = TubeSettings(
            method="faces",
            # Scrambled Sobol' points: its probabilities' spread is about half the binomial one (docs/live.md).
            **_common_fields(job, parameters, altitudes, "sobol"),
            budget=budget,
            budget_note=note,
            tolerance_m=DEFAULT_TOLERANCE_M if job.tolerance_m is None else float(job.tolerance_m),
        )
        # Additivity is checked at run time; the minimum counts on the horizontal offsets passing (they
        # do by physics) and on every other parameter being meshed.
        meshed = max(2, sum(1 for n in parameters if n not in TRANSLATION_PARAMETERS))
        minimum = settings.overhead_simulations + base_nodes(meshed)
        if budget < minimum:
            raise CaseError(
                "budget",
                f"{budget} simulations cannot trace {len(parameters)} parameters with the faces method: at least "
                f"{minimum} are needed ({base_nodes(meshed)} for the base mesh of the box's 2-faces, "
                f"{settings.overhead_simulations} for the nominal runs, the additivity and interior checks and the "
                "Monte Carlo check)",
            )
        return settings

    @staticmethod
    def from_job(model: DescentModel, job: Mapping[str, Any] | JobSettings | None = None) -> TubeSettings:
        """:meth:`resolve` from a plain ``job`` dictionary (a notebook's or a test's).

        Raises
        ------
        CaseError
            Every problem, located under ``job`` (``job.population``, ``job.altitudes_m[1]``, ...).
        """
        if job is None:
            job = JobSettings()
        elif not isinstance(job, JobSettings):
            if not isinstance(job, Mapping):
                raise CaseError("job", f"must be an object, got {job!r}")
            try:
                job = JobSettings.model_validate(dict(job))
            except ValidationError as exc:
                raise CaseError.from_validation(exc, ("job",)) from None
        try:
            return TubeSettings.resolve(model, job)
        except CaseError as exc:
            raise exc.under(("job",)) from None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary that :meth:`from_dict` reads back."""
        return self.model_dump(mode="json")

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> TubeSettings:
        """Inverse of :meth:`to_dict` (validated)."""
        return TubeSettings.model_validate(dict(data))
