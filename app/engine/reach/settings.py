"""What determines a tube job: the paper's constants, :class:`TubeSettings` and the job-field checks,
the seed designs of seeded initial populations, and the budget arithmetic."""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from app.engine.errors import CaseError
from app.engine.reach.model import FloatArray
from app.engine.tube import DEFAULT_N_ANGLES, FRAMES_DEG

#: The six parameters the paper optimises (section 3, after the Sobol screening).
PAPER_PARAMETERS: tuple[str, ...] = (
    "wind_direction_deg",
    "wind_speed_pct",
    "density_pct",
    "deployment_altitude_m",
    "drag_area_m2",
    "east_offset_m",
)
#: The paper's five altitudes (section 5.1), metres above sea level.
PAPER_ALTITUDES_M: tuple[float, ...] = (9000.0, 7000.0, 5000.0, 3000.0, 1000.0)
PAPER_POPULATION = 200
PAPER_GENERATIONS = 100
#: Allowed ranges (inclusive). Below 10 the weight vectors are too few for a front; above 1000 a
#: single subproblem alone would cost more than a whole paper-settings tube.
POPULATION_RANGE = (10, 1000)
GENERATIONS_RANGE = (1, 1000)
MC_N_DEFAULT = 2000
MC_N_RANGE = (0, 200_000)
BUDGET_MAX = 100_000_000
#: Neighbourhood size and neighbour-mating probability of the original MOEA/D settings.
N_NEIGHBORS = 20
PROB_NEIGHBOR_MATING = 0.9
#: Distribution indices of SBX and polynomial mutation (Deb's and MOEA/D's usual 20).
SBX_ETA = 20.0
PM_ETA = 20.0
#: Initial populations: "random" (the paper: uniform in the box), "corners" (the 2^d corners of the
#: box) or "edges" (the corners and the midpoints of the box's edges, 2^(d-1) (d + 2) points). Seeds
#: are simulated once in the plan and handed to each weight vector by Tchebycheff value (docs/tube.md).
INITIAL_KINDS = ("random", "corners", "edges")
#: Largest seed design: beyond it the seeds would cost more than they save.
MAX_SEEDS = 4096
#: A reduced run seeds its populations when the design costs at most this share of the budget.
SEED_BUDGET_SHARE = 0.05
# Budget mode: generations per population member. Measured on CE-5 at 20,000 simulations
# (docs/tube.md): population 30 for 14 generations gave larger 9 km rings than 21 for 21 or 14 for 31,
# the seeds already standing where a random start needs generations to go.
_BUDGET_GENERATIONS_PER_MEMBER = 0.5


def _int_field(job: Mapping[str, Any], key: str, default: int | None, lo: int, hi: int) -> int | None:
    value = job.get(key, default)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise CaseError(f"job.{key}", f"must be an integer, got {value!r}")
    if not lo <= int(value) <= hi:
        raise CaseError(f"job.{key}", f"must lie in [{lo}, {hi}], got {value!r}")
    return int(value)


def _altitude_limits(case: Any, parameters: Sequence[str]) -> tuple[float, float]:
    """Lowest and highest altitude every descent in the box crosses, metres."""
    ground = float(case.ground_altitude_m)
    top = float(case.deployment.altitude_m)
    # A lower deployment in the box must still start above the altitude, or its crossing is missing.
    for p in case.uncertainty:
        if p.name == "deployment_altitude_m" and p.name in parameters:
            top -= float(p.half_width)
    return ground, top


def _check_altitudes(case: Any, raw: Any, parameters: Sequence[str]) -> tuple[float, ...]:
    ground, top = _altitude_limits(case, parameters)
    if raw is None:
        picked = [h for h in PAPER_ALTITUDES_M if ground <= h < top]
        if not picked:
            raise CaseError("job.altitudes_m", f"none of the paper's altitudes lies in [{ground:g}, {top:g}) m")
        return tuple(sorted(picked, reverse=True))
    if isinstance(raw, str) or not isinstance(raw, Sequence) or len(raw) == 0:
        raise CaseError("job.altitudes_m", f"must be a non-empty list of altitudes in metres, got {raw!r}")
    values: list[float] = []
    for i, h in enumerate(raw):
        if isinstance(h, bool) or not isinstance(h, int | float | np.integer | np.floating):
            raise CaseError(f"job.altitudes_m[{i}]", f"must be a number, got {h!r}")
        v = float(h)
        if not math.isfinite(v) or v < ground or v >= top:
            raise CaseError(
                f"job.altitudes_m[{i}]",
                f"{h!r} m is outside the flight: every descent in the box crosses only [{ground:g}, {top:g}) m "
                "(ground up to the lowest deployment altitude)",
            )
        if v in values:
            raise CaseError(f"job.altitudes_m[{i}]", f"{h!r} m appears twice")
        values.append(v)
    return tuple(sorted(values, reverse=True))


def _check_parameters(case: Any, job: Mapping[str, Any]) -> tuple[str, ...]:
    known = [p.name for p in case.uncertainty]
    raw = job.get("parameters")
    if raw is None and isinstance(job.get("sensitivity"), Mapping):
        # A Sobol result (sobol.json) carries the screened parameter list the tube should optimise.
        raw = job["sensitivity"].get("selected")
        if raw is None:
            raise CaseError("job.sensitivity.selected", "the sensitivity result has no 'selected' list")
    if raw is None:
        # The paper's six where the case has them; a case with none of them (a test map) varies all.
        chosen = [n for n in PAPER_PARAMETERS if n in known] or known
        return tuple(n for n in known if n in chosen)
    if isinstance(raw, str) or not isinstance(raw, Sequence):
        raise CaseError("job.parameters", f"must be a list of parameter names, got {raw!r}")
    if len(raw) == 0:
        raise CaseError("job.parameters", "the decision vector is empty: name at least one parameter")
    seen: list[str] = []
    for j, name in enumerate(raw):
        if name not in known:
            raise CaseError(f"job.parameters[{j}]", f"unknown parameter {name!r}; known: {', '.join(known)}")
        if name in seen:
            raise CaseError(f"job.parameters[{j}]", f"parameter {name!r} appears twice")
        seen.append(name)
    for p in case.uncertainty:
        if p.name in seen and not float(p.half_width) > 0:
            raise CaseError(
                "job.parameters", f"parameter {p.name!r} has half width {p.half_width}: nothing to optimise"
            )
    # Case order, so that decision-vector columns never get permuted.
    return tuple(n for n in known if n in seen)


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


def _subproblem_cost(population: int, generations: int, n_seeds: int) -> int:
    """Most simulations one subproblem is charged: its population x (generations + 1) evaluations.

    Seeded initial members are charged too although the plan simulated them already (``n_seeds`` is
    kept for the record): the charge then equals ``planned_evaluations``, the figure the service's
    preflight compares with the budget, and the saving shows as actual simulations below the budget.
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
        return budget is None or overhead + n_subproblems * _subproblem_cost(p, g, n_seeds) <= budget

    def most_generations(p: int, cap: int) -> int:
        g = 0
        while g < cap and fits(p, g + 1):
            g += 1
        return g

    if fits(pop0, gen0):
        return pop0, gen0, "" if budget is None or n_seeds == 0 else f"budget {budget}: seeded initial populations"
    assert budget is not None
    p_min = POPULATION_RANGE[0]
    if not fits(p_min, 1):
        minimum = overhead + n_subproblems * _subproblem_cost(p_min, 1, n_seeds)
        raise CaseError(
            "job.budget",
            f"{budget} simulations cannot run {n_subproblems} subproblems: at least {minimum} are needed "
            f"({overhead} for the nominal runs, seeds and the Monte Carlo check, population {p_min} for one "
            "generation per subproblem)",
        )
    if population is not None:
        gen = most_generations(population, gen0)
        if gen < 1:
            raise CaseError(
                "job.budget",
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


@dataclass(frozen=True)
class TubeSettings:
    """Everything that determines a tube job's result (frozen; build it with :meth:`from_job`).

    Attributes
    ----------
    altitudes_m : tuple of float
        Ring altitudes above sea level, highest first, metres.
    parameters : tuple of str
        Decision vector: the uncertain parameters optimised, in case order; the others stay nominal.
    population, generations : int
        MOEA/D population (= number of weight vectors) and generations per subproblem, after any
        reduction for the budget.
    budget : int or None
        Maximum simulations of the whole job (nominal runs, every subproblem, Monte Carlo check).
    seed : int
        Seed of the optimiser; subproblem i uses a stream derived from (seed, i).
    mc_n : int
        Monte Carlo samples of the comparison (0 skips it).
    mc_seed : int
        Seed of the Monte Carlo comparison, independent of the optimiser's streams.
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

    altitudes_m: tuple[float, ...]
    parameters: tuple[str, ...]
    population: int = PAPER_POPULATION
    generations: int = PAPER_GENERATIONS
    budget: int | None = None
    seed: int = 0
    mc_n: int = MC_N_DEFAULT
    mc_seed: int = 1
    n_neighbors: int = N_NEIGHBORS
    prob_neighbor_mating: float = PROB_NEIGHBOR_MATING
    sbx_eta: float = SBX_ETA
    pm_eta: float = PM_ETA
    n_angles: int = DEFAULT_N_ANGLES
    frames_deg: tuple[float, ...] = FRAMES_DEG
    initial: str = "random"
    requested_population: int | None = None
    requested_generations: int | None = None
    budget_note: str = ""

    @property
    def n_subproblems(self) -> int:
        """Subproblems of the job: 4 quadrants x frames x altitudes."""
        return 4 * len(self.frames_deg) * len(self.altitudes_m)

    @property
    def n_seeds(self) -> int:
        """Seed vectors simulated in the plan (0 for random initial populations)."""
        return seed_count(self.initial, len(self.parameters))

    @property
    def overhead_simulations(self) -> int:
        """Simulations outside the subproblems: nominal crossings and trajectory, seeds, Monte Carlo + its nominal."""
        return 2 + self.n_seeds + (self.mc_n + 1 if self.mc_n > 0 else 0)

    @property
    def max_simulations(self) -> int:
        """Upper bound of the job's simulations (what the budget is checked against).

        Equal to ``overhead_simulations + planned_evaluations``."""
        return self.overhead_simulations + self.n_subproblems * _subproblem_cost(
            self.population, self.generations, self.n_seeds
        )

    @property
    def planned_evaluations(self) -> int:
        """Objective evaluations of all subproblems: population x (generations + 1) each."""
        return self.n_subproblems * self.population * (self.generations + 1)

    @staticmethod
    def from_job(case: Any, job: Mapping[str, Any] | None = None) -> TubeSettings:
        """Validate a spec's ``job`` object against the case and derive the run.

        Parameters
        ----------
        case : app.engine.Case or a stand-in map
            Gives the uncertain parameters, the ground and the deployment altitude.
        job : dict, optional
            Keys used: ``altitudes_m``, ``parameters`` (or ``sensitivity``: a sobol.json document whose
            ``selected`` list is taken), ``population``, ``generations``, ``budget``, ``seed``,
            ``n`` (Monte Carlo samples of the comparison), ``mc_seed``, ``n_angles``, ``initial``
            ("random", "corners" or "edges"; default random, seeded when the budget reduces the run). Other keys
            belong to other job kinds and are ignored.

        Raises
        ------
        CaseError
            Naming the field: ``job.altitudes_m[i]`` outside the flight, ``job.parameters[j]``
            unknown, ``job.parameters`` empty, ``job.population`` / ``job.generations`` out of range,
            ``job.budget`` too small for the smallest run, ...
        """
        if job is not None and not isinstance(job, Mapping):
            raise CaseError("job", f"must be an object, got {job!r}")
        job = dict(job or {})
        parameters = _check_parameters(case, job)
        altitudes = _check_altitudes(case, job.get("altitudes_m"), parameters)
        population = _int_field(job, "population", None, *POPULATION_RANGE)
        generations = _int_field(job, "generations", None, *GENERATIONS_RANGE)
        budget = _int_field(job, "budget", None, 1, BUDGET_MAX)
        seed = _int_field(job, "seed", 0, 0, 2**63 - 1)
        mc_n = _int_field(job, "n", MC_N_DEFAULT, *MC_N_RANGE)
        assert seed is not None and mc_n is not None
        default_mc_seed = int(np.random.SeedSequence([seed, 0x4D43]).generate_state(1)[0])
        mc_seed = _int_field(job, "mc_seed", default_mc_seed, 0, 2**63 - 1)
        n_angles = _int_field(job, "n_angles", DEFAULT_N_ANGLES, 8, 100_000)
        assert mc_seed is not None and n_angles is not None
        n_sub = 4 * len(FRAMES_DEG) * len(altitudes)
        overhead = 2 + (mc_n + 1 if mc_n > 0 else 0)
        d = len(parameters)
        initial = job.get("initial")
        if initial is not None and initial not in INITIAL_KINDS:
            raise CaseError("job.initial", f"must be one of {list(INITIAL_KINDS)}, got {initial!r}")
        if initial is not None and seed_count(initial, d) > MAX_SEEDS:
            raise CaseError(
                "job.initial",
                f"{d} parameters give {seed_count(initial, d)} {initial} seeds (at most {MAX_SEEDS}); use 'random'",
            )
        if initial is None:
            # The paper's random start unless the budget forces a reduced run; there, seeding the box's
            # corners and edge midpoints buys most of the area for a few simulations.
            _, _, note = _derive_run(budget, n_sub, overhead, population, generations)
            initial = "random"
            if note and budget is not None:
                for kind in ("edges", "corners"):
                    if seed_count(kind, d) <= min(MAX_SEEDS, SEED_BUDGET_SHARE * budget):
                        initial = kind
                        break
        n_seeds = seed_count(initial, d)
        overhead += n_seeds
        pop, gen, note = _derive_run(budget, n_sub, overhead, population, generations, n_seeds)
        return TubeSettings(
            altitudes_m=altitudes,
            parameters=parameters,
            population=pop,
            generations=gen,
            budget=budget,
            seed=seed,
            mc_n=mc_n,
            mc_seed=mc_seed,
            n_angles=n_angles,
            initial=initial,
            requested_population=population,
            requested_generations=generations,
            budget_note=note,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary that :meth:`from_dict` reads back."""
        d = asdict(self)
        d["altitudes_m"] = list(self.altitudes_m)
        d["parameters"] = list(self.parameters)
        d["frames_deg"] = list(self.frames_deg)
        return d

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> TubeSettings:
        """Inverse of :meth:`to_dict` (no re-validation: the dictionary came from :meth:`to_dict`)."""
        d = dict(data)
        d["altitudes_m"] = tuple(float(h) for h in d["altitudes_m"])
        d["parameters"] = tuple(d["parameters"])
        d["frames_deg"] = tuple(float(f) for f in d.get("frames_deg", FRAMES_DEG))
        return TubeSettings(**d)
