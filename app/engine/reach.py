"""The reachable tube by MOEA/D: eight bi-objective subproblems per altitude (paper sections 4.2-5).

Three steps, each a pure function whose inputs and outputs pickle and round-trip through JSON, so a
service can fan the middle one out over workers:

* :func:`plan_tube` simulates the nominal descent once (u = 0) to get O^H at every altitude (and,
  for a seeded start, the seed design in the same batch) and returns one :class:`Subproblem` per
  (altitude, frame, quadrant): the four quadrant problems of equations (17)-(20) in S_O^H and the four
  in the frame rotated by 45 degrees.
* :func:`solve_subproblem` / :func:`solve_subproblems` run pymoo's MOEA/D (Tchebycheff, neighbourhood
  20, neighbour-mating probability 0.9, SBX + polynomial mutation) on subproblems. Several
  subproblems given together run in lock step: each round every MOEA/D asks for its next offspring
  and all of them are simulated in one ``simulate_batch`` call. Lock step changes nothing in any
  single run (each has its own seed and sees only its own evaluations), it only batches the
  simulations. Every simulation records the crossing of *every* job altitude, and a vector already
  simulated in this process is never simulated again (cache by vector).
* :func:`assemble_tube` builds the ring at each altitude from the boundary candidates of *all*
  subproblems (a point found by a 9 km subproblem can be on the 1 km boundary), resamples the rings to
  one angular grid, and compares them with an independent Monte Carlo cloud of the same case.

:func:`compute_tube` does the three locally, one process per core (:func:`solve_local`).

The model is either an :class:`app.engine.Case` (simulated by ``app.engine.simulate_batch``) or any
object with the same ``uncertainty``, ``ground_altitude_m`` and ``deployment.altitude_m`` plus its own
``simulate_batch(U, altitudes_m)``, ``nominal_track()`` and ``enu_to_lonlat(east_m, north_m)``
methods; :class:`LinearMap` is one, used to check the optimiser against a known image.
"""

from __future__ import annotations

import itertools
import math
import multiprocessing
import os
import queue as queue_module
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.engine.errors import CaseError
from app.engine.tube import (
    DEFAULT_N_ANGLES,
    FRAMES_DEG,
    QUADRANT_SIGNS,
    Ring,
    Tube,
    boundary_candidates,
    frame_objectives,
    hull_area_m2,
    inside_share,
    ring_from_points,
)

FloatArray = NDArray[np.float64]
Progress = Callable[[float, str], None]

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

__all__ = [
    "PAPER_ALTITUDES_M",
    "PAPER_PARAMETERS",
    "AltitudeMetrics",
    "LinearMap",
    "Subproblem",
    "SubproblemResult",
    "TubeResult",
    "TubeSettings",
    "assemble_tube",
    "compute_tube",
    "plan_tube",
    "seed_count",
    "seed_design",
    "solve_local",
    "solve_subproblem",
    "solve_subproblems",
]


# =====================================================================================================
# Model access: a Case through the engine, or a stand-in map with its own methods
# =====================================================================================================


def _simulate(
    case: Any, U: FloatArray, altitudes_m: Sequence[float]
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Crossings (east, north) of shape (N, A) in metres and failed (N,) for deviation rows U."""
    own = getattr(case, "simulate_batch", None)
    if callable(own):
        res = own(U, list(altitudes_m))
    else:
        import app.engine as engine

        res = engine.simulate_batch(case, U, list(altitudes_m))
    east = np.asarray(res.east_m, dtype=np.float64).reshape(len(U), len(altitudes_m))
    north = np.asarray(res.north_m, dtype=np.float64).reshape(len(U), len(altitudes_m))
    failed = np.asarray(res.failed, dtype=bool).reshape(len(U))
    # A failed run may carry partial crossings; they are not data.
    east = np.where(failed[:, None], np.nan, east)
    north = np.where(failed[:, None], np.nan, north)
    return east, north, failed


def _nominal_track(case: Any) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Nominal trajectory (u = 0): east, north, altitude arrays in metres."""
    own = getattr(case, "nominal_track", None)
    if callable(own):
        e, n, h = own()
    else:
        import app.engine as engine

        traj = engine.simulate(case)
        e, n, h = traj.east_m, traj.north_m, traj.altitude_m
    return (np.asarray(e, dtype=np.float64), np.asarray(n, dtype=np.float64), np.asarray(h, dtype=np.float64))


def _to_lonlat(case: Any, east_m: FloatArray, north_m: FloatArray) -> tuple[FloatArray, FloatArray]:
    own = getattr(case, "enu_to_lonlat", None)
    if callable(own):
        lon, lat = own(east_m, north_m)
    else:
        from app.engine.geo import enu_to_lonlat

        lon, lat = enu_to_lonlat(case, east_m, north_m)
    return np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)


# =====================================================================================================
# Settings
# =====================================================================================================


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
        job = dict(job or {})
        if not isinstance(job, Mapping):
            raise CaseError("job", f"must be an object, got {job!r}")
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


# =====================================================================================================
# Subproblems
# =====================================================================================================


def _floats(a: Any) -> list[Any]:
    """Nested list with NaN as None (strict JSON has no NaN)."""
    arr = np.asarray(a, dtype=np.float64)
    out = arr.astype(object)
    out[~np.isfinite(arr)] = None
    return list(out.tolist())


def _array(a: Any, ncols: int) -> FloatArray:
    arr = np.array([[np.nan if v is None else v for v in row] for row in a], dtype=np.float64)
    return arr.reshape(-1, ncols)


@dataclass(frozen=True)
class Subproblem:
    """One quadrant problem at one altitude, with everything a worker needs to solve it.

    Attributes
    ----------
    index : int
        Position in the plan (also picks the random stream).
    altitude_index : int
        Which of ``altitudes_m`` the objectives are measured at.
    altitudes_m : tuple of float
        Every job altitude; each simulation records the crossing of all of them.
    frame_deg : float
        Clockwise rotation of S_O^H (0 or 45 degrees).
    quadrant : int
        1-4, equations (17)-(20): maximise (+-x', +-y') in the (rotated) frame.
    columns : tuple of int
        Columns of u (case order) that form the decision vector; the others stay at 0.
    n_parameters : int
        Length of u (all uncertain parameters of the case).
    lower, upper : tuple of float
        Bounds of the decision vector (minus / plus the half widths), parameter units.
    origins_east_m, origins_north_m : tuple of float
        Nominal crossing O^H at every job altitude, metres.
    population, generations : int
        MOEA/D population and generations.
    seed : int
        Seed of this run's random stream.
    n_neighbors, prob_neighbor_mating, sbx_eta, pm_eta :
        MOEA/D settings.
    frames_deg : tuple of float
        All frames of the job, used to keep the boundary candidates among this run's evaluations.
    seed_u : tuple of tuple of float
        Decision vectors already simulated by the plan (box corners, edge midpoints) to seed the initial
        population; empty for the paper's random start.
    seed_east_m, seed_north_m : tuple of tuple of float
        Their crossings at every job altitude, metres (NaN where not crossed).
    """

    index: int
    altitude_index: int
    altitudes_m: tuple[float, ...]
    frame_deg: float
    quadrant: int
    columns: tuple[int, ...]
    n_parameters: int
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    origins_east_m: tuple[float, ...]
    origins_north_m: tuple[float, ...]
    population: int
    generations: int
    seed: int
    n_neighbors: int = N_NEIGHBORS
    prob_neighbor_mating: float = PROB_NEIGHBOR_MATING
    sbx_eta: float = SBX_ETA
    pm_eta: float = PM_ETA
    frames_deg: tuple[float, ...] = FRAMES_DEG
    seed_u: tuple[tuple[float, ...], ...] = ()
    seed_east_m: tuple[tuple[float, ...], ...] = ()
    seed_north_m: tuple[tuple[float, ...], ...] = ()

    @property
    def altitude_m(self) -> float:
        """Altitude of this subproblem's objectives, metres."""
        return self.altitudes_m[self.altitude_index]

    @property
    def evaluations(self) -> int:
        """Planned objective evaluations: initial population plus one offspring per member per generation."""
        return self.population * (self.generations + 1)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        d = asdict(self)
        for key in ("altitudes_m", "columns", "lower", "upper", "origins_east_m", "origins_north_m", "frames_deg"):
            d[key] = list(d[key])
        for key in ("seed_u", "seed_east_m", "seed_north_m"):
            d[key] = _floats(d[key]) if d[key] else []
        return d

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> Subproblem:
        """Inverse of :meth:`to_dict`."""
        d = dict(data)
        for key in ("altitudes_m", "lower", "upper", "origins_east_m", "origins_north_m", "frames_deg"):
            d[key] = tuple(float(v) for v in d[key])
        d["columns"] = tuple(int(c) for c in d["columns"])
        for key in ("seed_u", "seed_east_m", "seed_north_m"):
            d[key] = tuple(tuple(math.nan if v is None else float(v) for v in row) for row in d.get(key, ()))
        return Subproblem(**d)


@dataclass(frozen=True)
class SubproblemResult:
    """What a solved subproblem hands to the assembly.

    Only the boundary candidates are kept: the points that are non-dominated, among this run's
    evaluations, in one of the eight quadrant problems at one of the altitudes. A point dominated
    within its own run is dominated in the union of all runs too, so the assembly loses nothing.

    Attributes
    ----------
    subproblem : Subproblem
    evaluations : int
        Objective evaluations made (initial population + offspring).
    simulations : int
        Simulations this run caused (evaluations minus cache hits in its process).
    n_failed : int
        Evaluations whose simulation failed or missed the subproblem's altitude (scored as O^H).
    candidates_u : (m, d) array
        Decision vectors of the boundary candidates, parameter units.
    candidates_east_m, candidates_north_m : (m, A) arrays
        Their crossings at every job altitude, metres (NaN where not crossed).
    front_u : (P, d) array
        Final MOEA/D population.
    front_objectives_m : (P, 2) array
        Its objectives (maximised), metres.
    """

    subproblem: Subproblem
    evaluations: int
    simulations: int
    n_failed: int
    candidates_u: FloatArray = field(repr=False)
    candidates_east_m: FloatArray = field(repr=False)
    candidates_north_m: FloatArray = field(repr=False)
    front_u: FloatArray = field(repr=False)
    front_objectives_m: FloatArray = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (NaN written as null)."""
        return {
            "subproblem": self.subproblem.to_dict(),
            "evaluations": self.evaluations,
            "simulations": self.simulations,
            "n_failed": self.n_failed,
            "candidates_u": _floats(self.candidates_u),
            "candidates_east_m": _floats(self.candidates_east_m),
            "candidates_north_m": _floats(self.candidates_north_m),
            "front_u": _floats(self.front_u),
            "front_objectives_m": _floats(self.front_objectives_m),
        }

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> SubproblemResult:
        """Inverse of :meth:`to_dict`."""
        sub = Subproblem.from_dict(data["subproblem"])
        d, a = len(sub.columns), len(sub.altitudes_m)
        return SubproblemResult(
            subproblem=sub,
            evaluations=int(data["evaluations"]),
            simulations=int(data["simulations"]),
            n_failed=int(data["n_failed"]),
            candidates_u=_array(data["candidates_u"], d),
            candidates_east_m=_array(data["candidates_east_m"], a),
            candidates_north_m=_array(data["candidates_north_m"], a),
            front_u=_array(data["front_u"], d),
            front_objectives_m=_array(data["front_objectives_m"], 2),
        )


def plan_tube(case: Any, settings: TubeSettings) -> list[Subproblem]:
    """The nominal point at every altitude and the 8 subproblems per altitude.

    Simulates the nominal descent (u = 0) and the seed design of ``settings.initial`` (none for the
    paper's random start), all in one batch; the seeds travel with every subproblem so no worker
    simulates them again.

    Raises
    ------
    CaseError
        ``case`` if the nominal descent fails or misses an altitude.
    """
    names = [p.name for p in case.uncertainty]
    columns = tuple(names.index(n) for n in settings.parameters)
    hw = np.array([float(case.uncertainty[c].half_width) for c in columns])
    alts = settings.altitudes_m
    seeds = seed_design(settings.initial, len(columns)) * hw
    U = np.zeros((1 + len(seeds), len(names)))
    U[1:, list(columns)] = seeds
    # The nominal and the seeds in one batch: each crosses every job altitude once.
    east, north, failed = _simulate(case, U, alts)
    if failed[0] or not (np.all(np.isfinite(east[0])) and np.all(np.isfinite(north[0]))):
        raise CaseError("case", "the nominal descent (u = 0) failed or did not cross every job altitude")
    seed_u = tuple(tuple(float(v) for v in row) for row in U[1:, list(columns)])
    seed_e = tuple(tuple(float(v) for v in row) for row in east[1:])
    seed_n = tuple(tuple(float(v) for v in row) for row in north[1:])
    subs: list[Subproblem] = []
    for ai in range(len(alts)):
        for frame in settings.frames_deg:
            for quadrant in QUADRANT_SIGNS:
                index = len(subs)
                seed = int(np.random.SeedSequence([settings.seed, index]).generate_state(1)[0])
                subs.append(
                    Subproblem(
                        index=index,
                        altitude_index=ai,
                        altitudes_m=tuple(alts),
                        frame_deg=float(frame),
                        quadrant=quadrant,
                        columns=columns,
                        n_parameters=len(names),
                        lower=tuple(float(v) for v in -hw),
                        upper=tuple(float(v) for v in hw),
                        origins_east_m=tuple(float(v) for v in east[0]),
                        origins_north_m=tuple(float(v) for v in north[0]),
                        population=settings.population,
                        generations=settings.generations,
                        seed=seed,
                        n_neighbors=min(settings.n_neighbors, settings.population),
                        prob_neighbor_mating=settings.prob_neighbor_mating,
                        sbx_eta=settings.sbx_eta,
                        pm_eta=settings.pm_eta,
                        frames_deg=tuple(settings.frames_deg),
                        seed_u=seed_u,
                        seed_east_m=seed_e,
                        seed_north_m=seed_n,
                    )
                )
    return subs


class _Archive:
    """Every parameter vector simulated in this process, with its crossings at every job altitude."""

    def __init__(self, case: Any, altitudes_m: Sequence[float], n_parameters: int) -> None:
        self.case = case
        self.altitudes_m = tuple(altitudes_m)
        self.n_parameters = n_parameters
        self.index: dict[bytes, int] = {}
        self.size = 0
        self.u = np.empty((1024, n_parameters))
        self.east = np.empty((1024, len(self.altitudes_m)))
        self.north = np.empty((1024, len(self.altitudes_m)))
        self.failed = np.empty(1024, dtype=bool)
        self.simulations = 0

    def _grow(self, need: int) -> None:
        cap = self.east.shape[0]
        if need <= cap:
            return
        new = max(need, 2 * cap)
        self.u = np.resize(self.u, (new, self.u.shape[1]))
        self.east = np.resize(self.east, (new, self.east.shape[1]))
        self.north = np.resize(self.north, (new, self.north.shape[1]))
        self.failed = np.resize(self.failed, new)

    def rows(self, U: FloatArray) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Archive rows of the vectors U (simulating, in one batch, those never seen), and which were new."""
        U = np.ascontiguousarray(U, dtype=np.float64)
        # -0.0 and 0.0 are the same vector.
        U = U + 0.0
        keys = [row.tobytes() for row in U]
        rows = np.empty(len(keys), dtype=np.int64)
        new = np.zeros(len(keys), dtype=bool)
        todo: list[int] = []
        pending: dict[bytes, int] = {}
        for i, k in enumerate(keys):
            r = self.index.get(k)
            if r is None:
                r = pending.get(k)
                if r is None:
                    r = self.size + len(todo)
                    pending[k] = r
                    todo.append(i)
                    new[i] = True
            rows[i] = r
        if todo:
            east, north, failed = _simulate(self.case, U[todo], self.altitudes_m)
            self._grow(self.size + len(todo))
            sl = slice(self.size, self.size + len(todo))
            self.u[sl], self.east[sl], self.north[sl], self.failed[sl] = U[todo], east, north, failed
            for i in todo:
                self.index[keys[i]] = self.size
                self.size += 1
            self.simulations += len(todo)
        return rows, new

    def preload(self, U: FloatArray, east_m: FloatArray, north_m: FloatArray) -> NDArray[np.int64]:
        """Add vectors simulated elsewhere (the plan's seeds) without simulating; returns their rows."""
        U = np.ascontiguousarray(U, dtype=np.float64) + 0.0
        rows = np.empty(len(U), dtype=np.int64)
        for i, row in enumerate(U):
            key = row.tobytes()
            r = self.index.get(key)
            if r is None:
                self._grow(self.size + 1)
                r = self.size
                self.u[r], self.east[r], self.north[r] = row, east_m[i], north_m[i]
                self.failed[r] = not (np.all(np.isfinite(east_m[i])) and np.all(np.isfinite(north_m[i])))
                self.index[key] = r
                self.size += 1
            rows[i] = r
        return rows


class _Run:
    """One MOEA/D run (a subproblem) driven by ask/tell, its evaluations looked up in the archive."""

    def __init__(self, sub: Subproblem, archive: _Archive) -> None:
        from pymoo.algorithms.moo.moead import MOEAD
        from pymoo.core.evaluator import Evaluator
        from pymoo.core.problem import Problem
        from pymoo.decomposition.tchebicheff import Tchebicheff
        from pymoo.operators.crossover.sbx import SBX
        from pymoo.operators.mutation.pm import PM
        from pymoo.operators.sampling.rnd import FloatRandomSampling
        from pymoo.util.ref_dirs import get_reference_directions

        self.sub = sub
        self.archive = archive
        self.rows: list[NDArray[np.int64]] = []
        self.evaluations = 0
        self.simulations = 0
        self.n_failed = 0
        self.seed_rows = np.zeros(0, dtype=np.int64)
        run = self

        class QuadrantProblem(Problem):
            def _evaluate(self, X: FloatArray, out: dict[str, Any], *args: Any, **kwargs: Any) -> None:
                out["F"] = run.objectives(X)

        self.problem = QuadrantProblem(n_var=len(sub.columns), n_obj=2, xl=np.array(sub.lower), xu=np.array(sub.upper))
        ref_dirs = get_reference_directions("uniform", 2, n_partitions=sub.population - 1)
        initial: Any = FloatRandomSampling()
        if sub.seed_u:
            seeds = np.array(sub.seed_u, dtype=np.float64)
            self.seed_rows = archive.preload(
                self.full_u(seeds), np.array(sub.seed_east_m, dtype=np.float64), np.array(sub.seed_north_m)
            )
            initial = self._seeded_population(seeds, ref_dirs)
        self.algorithm = MOEAD(
            ref_dirs,
            n_neighbors=sub.n_neighbors,
            decomposition=Tchebicheff(),
            prob_neighbor_mating=sub.prob_neighbor_mating,
            crossover=SBX(prob=1.0, eta=sub.sbx_eta),
            mutation=PM(eta=sub.pm_eta),
            sampling=initial,
            seed=sub.seed,
        )
        # The run ends by our evaluation count; pymoo's own termination must never stop it first.
        self.algorithm.setup(self.problem, termination=("n_gen", 10**9))
        self.evaluator = Evaluator()
        self.pending: Any = None

    @property
    def done(self) -> bool:
        return self.evaluations >= self.sub.evaluations

    def full_u(self, X: FloatArray) -> FloatArray:
        U = np.zeros((len(X), self.sub.n_parameters))
        U[:, list(self.sub.columns)] = X
        return U

    def _seeded_population(self, seeds: FloatArray, ref_dirs: FloatArray) -> FloatArray:
        """Initial decision vectors from the seeds, each seed used once, by Tchebycheff value.

        First every weight vector takes its best seed if no earlier weight took it; then the weights
        left over take their best seed among those still unused; only when the seeds run out do
        uniform random vectors fill the rest.
        """
        F, _ = self._objectives_of_rows(self.seed_rows)
        ideal = F.min(axis=0)
        # Tchebycheff g(x | w) = max_k w_k |F_k - z_k|; a zero weight still breaks ties on its objective.
        w = np.maximum(ref_dirs, 1e-6)
        g = np.max(w[:, None, :] * np.abs(F[None, :, :] - ideal), axis=2)
        rng = np.random.default_rng(self.sub.seed)
        lower, upper = np.array(self.sub.lower), np.array(self.sub.upper)
        X = lower + rng.random((len(ref_dirs), len(lower))) * (upper - lower)
        taken = np.zeros(len(seeds), dtype=bool)
        left: list[int] = []
        for i in range(len(ref_dirs)):
            j = int(np.argmin(g[i]))
            if taken[j]:
                left.append(i)
            else:
                taken[j] = True
                X[i] = seeds[j]
        for i in left:
            if taken.all():
                break
            j = int(np.argmin(np.where(taken, np.inf, g[i])))
            taken[j] = True
            X[i] = seeds[j]
        return X

    def _objectives_of_rows(self, rows: NDArray[np.int64]) -> tuple[FloatArray, NDArray[np.bool_]]:
        """pymoo F (minimised) = minus the quadrant objectives, and which rows failed.

        A failed run, or one that missed this altitude, scores as O^H (0, 0): never better than any
        outward point, and the Tchebycheff ideal point stays finite.
        """
        ai = self.sub.altitude_index
        de = self.archive.east[rows, ai] - self.sub.origins_east_m[ai]
        dn = self.archive.north[rows, ai] - self.sub.origins_north_m[ai]
        f1, f2 = frame_objectives(de, dn, self.sub.frame_deg, self.sub.quadrant)
        bad = ~(np.isfinite(f1) & np.isfinite(f2))
        return -np.column_stack([np.where(bad, 0.0, f1), np.where(bad, 0.0, f2)]), bad

    def objectives(self, X: FloatArray) -> FloatArray:
        """pymoo F of decision vectors already simulated (looked up in the archive)."""
        rows, _ = self.archive.rows(self.full_u(np.atleast_2d(X)))
        F, bad = self._objectives_of_rows(rows)
        self.n_failed += int(bad.sum())
        return F

    def ask(self) -> FloatArray:
        from pymoo.core.individual import Individual

        off = self.algorithm.ask()
        self.pending = off
        X = np.atleast_2d(off.X if isinstance(off, Individual) else off.get("X"))
        return np.asarray(X, dtype=np.float64)

    def tell(self, X: FloatArray, rows: NDArray[np.int64], new: NDArray[np.bool_]) -> None:
        self.evaluator.eval(self.problem, self.pending)
        self.algorithm.tell(infills=self.pending)
        self.pending = None
        self.rows.append(rows)
        self.evaluations += len(rows)
        self.simulations += int(new.sum())

    def result(self) -> SubproblemResult:
        sub = self.sub
        # The seeds count as this run's points even where the initial population did not take them.
        rows = np.unique(np.concatenate([self.seed_rows, *self.rows]))
        east, north = self.archive.east[rows], self.archive.north[rows]
        keep = np.zeros(len(rows), dtype=bool)
        for ai in range(len(sub.altitudes_m)):
            idx = boundary_candidates(
                east[:, ai], north[:, ai], sub.origins_east_m[ai], sub.origins_north_m[ai], sub.frames_deg
            )
            keep[idx] = True
        U = self.archive.u[rows[keep]]
        pop = self.algorithm.pop
        return SubproblemResult(
            subproblem=sub,
            evaluations=self.evaluations,
            simulations=self.simulations,
            n_failed=self.n_failed,
            candidates_u=U[:, list(sub.columns)],
            candidates_east_m=east[keep],
            candidates_north_m=north[keep],
            front_u=np.asarray(pop.get("X"), dtype=np.float64),
            front_objectives_m=-np.asarray(pop.get("F"), dtype=np.float64),
        )


def solve_subproblems(
    case: Any, subproblems: Sequence[Subproblem], progress: Progress | None = None
) -> list[SubproblemResult]:
    """Solve several subproblems in lock step, sharing one simulation cache.

    Each round, every unfinished MOEA/D asks for its next offspring (its whole initial population in
    the first round) and all of them are simulated in one ``simulate_batch`` call. The result of each
    run is exactly what it would be if solved alone.

    Parameters
    ----------
    case : app.engine.Case or a stand-in map
    subproblems : sequence of Subproblem
        From one :func:`plan_tube` (same altitudes and parameters).
    progress : callable, optional
        ``progress(fraction, "subproblems")``, about a hundred calls.
    """
    if not subproblems:
        return []
    first = subproblems[0]
    for sub in subproblems:
        if sub.altitudes_m != first.altitudes_m or sub.n_parameters != first.n_parameters:
            raise ValueError("subproblems solved together must come from one plan")
    archive = _Archive(case, first.altitudes_m, first.n_parameters)
    runs = [_Run(sub, archive) for sub in subproblems]
    total = sum(sub.evaluations for sub in subproblems)
    done, reported = 0, -1.0
    active = list(runs)
    while active:
        Xs = [run.ask() for run in active]
        U = np.vstack([run.full_u(X) for run, X in zip(active, Xs, strict=True)])
        rows, new = archive.rows(U)
        start = 0
        for run, X in zip(active, Xs, strict=True):
            stop = start + len(X)
            run.tell(X, rows[start:stop], new[start:stop])
            start = stop
        done += len(U)
        active = [run for run in active if not run.done]
        if progress is not None and (done / total - reported >= 0.01 or not active):
            reported = done / total
            progress(reported, "subproblems")
    return [run.result() for run in runs]


def solve_subproblem(case: Any, sub: Subproblem, progress: Progress | None = None) -> SubproblemResult:
    """Solve one subproblem with MOEA/D (see :func:`solve_subproblems` to batch several)."""
    return solve_subproblems(case, [sub], progress)[0]


# =====================================================================================================
# Assembly
# =====================================================================================================


@dataclass(frozen=True)
class AltitudeMetrics:
    """The comparison of one ring with the Monte Carlo cloud at its altitude.

    Attributes
    ----------
    altitude_m : float
    ring_area_m2 : float
        Area enclosed by the ring, m^2.
    mc_inside_share : float
        Share (0..1) of the Monte Carlo crossings inside the ring; NaN without a cloud.
    area_over_mc_hull : float
        Ring area over the area of the cloud's convex hull; NaN without a cloud.
    mc_hull_area_m2 : float
    mc_points : int
        Monte Carlo crossings at this altitude.
    n_candidates : int
        Boundary candidates the ring was assembled from.
    max_radius_m : float
        Largest distance from O^H to the ring, metres.
    nominal_east_m, nominal_north_m : float
        O^H, metres.
    """

    altitude_m: float
    ring_area_m2: float
    mc_inside_share: float
    area_over_mc_hull: float
    mc_hull_area_m2: float
    mc_points: int
    n_candidates: int
    max_radius_m: float
    nominal_east_m: float
    nominal_north_m: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary; NaN (no Monte Carlo cloud) becomes null."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()}


@dataclass(frozen=True)
class TubeResult:
    """The assembled tube with its Monte Carlo comparison.

    Attributes
    ----------
    settings : TubeSettings
    tube : Tube
        Rings at the job altitudes (increasing altitude), interpolable with ``tube.ring_at``.
    altitude_metrics : tuple of AltitudeMetrics
        Same order as ``settings.altitudes_m`` (highest first).
    nominal_east_m, nominal_north_m, nominal_altitude_m : arrays
        Nominal trajectory, metres.
    mc_east_m, mc_north_m : tuple of arrays
        Monte Carlo crossings per job altitude (same order as ``settings.altitudes_m``).
    simulations : dict of str to int
        ``nominal`` (crossings + trajectory), ``seeds`` (the plan's seed design, 0 for a random
        start), ``subproblems``, ``montecarlo`` (with its nominal), ``total``.
    evaluations : int
        Objective evaluations of all subproblems (cache hits included).
    n_failed : int
        Evaluations that failed or missed their altitude.
    subproblem_summary : tuple of dict
        Per subproblem: index, altitude, frame, quadrant, evaluations, simulations, failures.
    wall_time_s : float or None
        Set by :func:`compute_tube`.
    workers : int or None
        Processes used by :func:`compute_tube`.
    """

    settings: TubeSettings
    tube: Tube
    altitude_metrics: tuple[AltitudeMetrics, ...]
    nominal_east_m: FloatArray = field(repr=False)
    nominal_north_m: FloatArray = field(repr=False)
    nominal_altitude_m: FloatArray = field(repr=False)
    mc_east_m: tuple[FloatArray, ...] = field(repr=False)
    mc_north_m: tuple[FloatArray, ...] = field(repr=False)
    simulations: dict[str, int] = field(default_factory=dict)
    evaluations: int = 0
    n_failed: int = 0
    subproblem_summary: tuple[dict[str, Any], ...] = field(default=(), repr=False)
    wall_time_s: float | None = None
    workers: int | None = None

    def ring(self, altitude_m: float) -> Ring:
        """The ring at an altitude (a job altitude, or interpolated between them)."""
        return self.tube.ring_at(altitude_m)

    @property
    def rings(self) -> dict[float, FloatArray]:
        """Ring vertices per job altitude (see :meth:`rings_m`)."""
        return self.rings_m()

    def rings_m(self) -> dict[float, FloatArray]:
        """Ring vertices per job altitude: (n_angles, 2) east/north arrays in metres, counter-clockwise."""
        return {r.altitude_m: np.column_stack([r.east_m, r.north_m]) for r in self.tube.rings}

    def metrics(self) -> dict[str, Any]:
        """The ``metrics.json`` document."""
        s = self.settings
        return {
            "method": "MOEA/D (pymoo, Tchebycheff), 8 quadrant subproblems per altitude, rings from the "
            "union archive of all subproblems; Monte Carlo target shooting for comparison",
            "simulations": int(self.simulations.get("total", 0)),
            "simulations_breakdown": dict(self.simulations),
            "evaluations": self.evaluations,
            "cache_hits": self.evaluations - int(self.simulations.get("subproblems", 0)),
            "n_failed_evaluations": self.n_failed,
            "budget": s.budget,
            "budget_note": s.budget_note,
            "population": s.population,
            "generations": s.generations,
            "requested_population": s.requested_population,
            "requested_generations": s.requested_generations,
            "n_subproblems": s.n_subproblems,
            "parameters": list(s.parameters),
            "seed": s.seed,
            "mc_n": s.mc_n,
            "mc_seed": s.mc_seed,
            "n_angles": s.n_angles,
            "frames_deg": list(s.frames_deg),
            "initial": s.initial,
            "n_seeds": s.n_seeds,
            "wall_time_s": self.wall_time_s,
            "workers": self.workers,
            "settings": s.to_dict(),
            "altitudes": [m.to_dict() for m in self.altitude_metrics],
        }

    def _metric(self, altitude_m: float) -> AltitudeMetrics:
        for m in self.altitude_metrics:
            if m.altitude_m == altitude_m:
                return m
        raise KeyError(altitude_m)

    def rings_csv(self, case: Any) -> str:
        """``rings.csv``: one row per ring vertex (altitude, angle, east, north, lon, lat, radius)."""
        lines = ["altitude_m,angle_deg,east_m,north_m,lon_deg,lat_deg,radius_m"]
        for ring in sorted(self.tube.rings, key=lambda r: -r.altitude_m):
            lon, lat = _to_lonlat(case, ring.east_m, ring.north_m)
            for k in range(ring.angles_rad.size):
                lines.append(
                    f"{ring.altitude_m:g},{math.degrees(ring.angles_rad[k]):.4f},{ring.east_m[k]:.3f},"
                    f"{ring.north_m[k]:.3f},{lon[k]:.7f},{lat[k]:.7f},{ring.radius_m[k]:.3f}"
                )
        return "\n".join(lines) + "\n"

    def to_geojson(self, case: Any) -> dict[str, Any]:
        """RFC 7946 FeatureCollection: rings (Polygon), nominal (LineString), Monte Carlo (MultiPoint), landing.

        Rings are counter-clockwise, closed, [lon, lat], all with ``n_angles + 1`` positions on the
        common angular grid (vertex k at angle 360 k / n_angles degrees from east about O^H).
        """

        def ll(e: FloatArray, n: FloatArray) -> list[list[float]]:
            lon, lat = _to_lonlat(case, np.asarray(e, dtype=np.float64), np.asarray(n, dtype=np.float64))
            return [[round(float(a), 7), round(float(b), 7)] for a, b in zip(lon, lat, strict=True)]

        features: list[dict[str, Any]] = []
        for h in self.settings.altitudes_m:
            ring = self.tube.ring_at(h)
            m = self._metric(h)
            coords = ll(ring.east_m, ring.north_m)
            coords.append(coords[0])
            nominal = ll(np.array([ring.origin_east_m]), np.array([ring.origin_north_m]))[0]
            props = {"kind": "ring", **m.to_dict(), "nominal_lonlat": nominal, "n_vertices": ring.angles_rad.size}
            features.append(
                {"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [coords]}, "properties": props}
            )
        e, n, h_m = self.nominal_east_m, self.nominal_north_m, self.nominal_altitude_m
        step = max(1, math.ceil(len(e) / 500))
        keep = np.unique(np.r_[np.arange(0, len(e), step), len(e) - 1])
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": ll(e[keep], n[keep])},
                "properties": {"kind": "nominal", "altitudes_m": [round(float(v), 2) for v in h_m[keep]]},
            }
        )
        for h, me, mn in zip(self.settings.altitudes_m, self.mc_east_m, self.mc_north_m, strict=True):
            if len(me) == 0:
                continue
            features.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "MultiPoint", "coordinates": ll(me, mn)},
                    "properties": {"kind": "montecarlo", "altitude_m": h, "n": len(me)},
                }
            )
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": ll(e[-1:], n[-1:])[0]},
                "properties": {"kind": "landing", "altitude_m": round(float(h_m[-1]), 2)},
            }
        )
        return {"type": "FeatureCollection", "features": features}


def _montecarlo(
    case: Any, settings: TubeSettings, progress: Progress | None
) -> tuple[list[FloatArray], list[FloatArray], int]:
    """Monte Carlo crossings per job altitude (independent seed), and the simulations it used."""
    if settings.mc_n <= 0:
        empty = [np.zeros(0) for _ in settings.altitudes_m]
        return empty, list(empty), 0
    from app.engine.montecarlo import run_montecarlo

    own = getattr(case, "simulate_batch", None)
    simulate = (lambda c, U, a: own(U, a)) if callable(own) else None
    mc = run_montecarlo(case, settings.mc_n, list(settings.altitudes_m), settings.mc_seed, progress, simulate=simulate)
    east = [np.asarray(mc.cloud(h).east_m) for h in settings.altitudes_m]
    north = [np.asarray(mc.cloud(h).north_m) for h in settings.altitudes_m]
    return east, north, mc.n + 1


def assemble_tube(
    case: Any, settings: TubeSettings, results: Sequence[SubproblemResult], progress: Progress | None = None
) -> TubeResult:
    """Rings from the union of every subproblem's boundary candidates, and the Monte Carlo comparison.

    Parameters
    ----------
    case : app.engine.Case or a stand-in map
    settings : TubeSettings
        The settings the subproblems were planned with.
    results : sequence of SubproblemResult
        All subproblems of the plan, in any order.
    progress : callable, optional
        ``progress(fraction, stage)``.

    Raises
    ------
    ValueError
        If results are missing or come from another plan.
    """
    if len(results) != settings.n_subproblems:
        raise ValueError(f"expected {settings.n_subproblems} subproblem results, got {len(results)}")
    results = sorted(results, key=lambda r: r.subproblem.index)
    if [r.subproblem.index for r in results] != list(range(settings.n_subproblems)):
        raise ValueError("subproblem results must cover the plan exactly once")
    alts = settings.altitudes_m
    if any(r.subproblem.altitudes_m != alts for r in results):
        raise ValueError("subproblem results come from a plan with other altitudes")
    first = results[0].subproblem
    east = np.vstack([r.candidates_east_m for r in results])
    north = np.vstack([r.candidates_north_m for r in results])
    rings: list[Ring] = []
    for ai, h in enumerate(alts):
        rings.append(
            ring_from_points(
                h,
                east[:, ai],
                north[:, ai],
                first.origins_east_m[ai],
                first.origins_north_m[ai],
                n_angles=settings.n_angles,
                frames_deg=settings.frames_deg,
            )
        )
    tube = Tube.from_rings(rings)
    if progress is not None:
        progress(0.05, "rings")
    nom_e, nom_n, nom_h = _nominal_track(case)

    def mc_progress(f: float, stage: str) -> None:
        if progress is not None:
            progress(0.05 + 0.9 * f, stage)

    mc_e, mc_n, mc_sims = _montecarlo(case, settings, mc_progress)
    metrics: list[AltitudeMetrics] = []
    for ai, h in enumerate(alts):
        ring = tube.ring_at(h)
        hull = hull_area_m2(mc_e[ai], mc_n[ai])
        area = ring.area_m2
        metrics.append(
            AltitudeMetrics(
                altitude_m=h,
                ring_area_m2=area,
                mc_inside_share=inside_share(ring, mc_e[ai], mc_n[ai]),
                area_over_mc_hull=area / hull if hull > 0 else float("nan"),
                mc_hull_area_m2=hull,
                mc_points=len(mc_e[ai]),
                n_candidates=ring.n_candidates,
                max_radius_m=float(np.max(ring.radius_m)),
                nominal_east_m=ring.origin_east_m,
                nominal_north_m=ring.origin_north_m,
            )
        )
    sub_sims = sum(r.simulations for r in results)
    seeds = settings.n_seeds
    sims = {
        "nominal": 2,
        "seeds": seeds,
        "subproblems": sub_sims,
        "montecarlo": mc_sims,
        "total": 2 + seeds + sub_sims + mc_sims,
    }
    summary = tuple(
        {
            "index": r.subproblem.index,
            "altitude_m": r.subproblem.altitude_m,
            "frame_deg": r.subproblem.frame_deg,
            "quadrant": r.subproblem.quadrant,
            "evaluations": r.evaluations,
            "simulations": r.simulations,
            "n_failed": r.n_failed,
            "n_candidates": len(r.candidates_u),
        }
        for r in results
    )
    if progress is not None:
        progress(1.0, "assembled")
    return TubeResult(
        settings=settings,
        tube=tube,
        altitude_metrics=tuple(metrics),
        nominal_east_m=nom_e,
        nominal_north_m=nom_n,
        nominal_altitude_m=nom_h,
        mc_east_m=tuple(mc_e),
        mc_north_m=tuple(mc_n),
        simulations=sims,
        evaluations=sum(r.evaluations for r in results),
        n_failed=sum(r.n_failed for r in results),
        subproblem_summary=summary,
    )


# =====================================================================================================
# Local driver: one process per core
# =====================================================================================================

_PROGRESS_QUEUE: Any = None


def _worker_init(progress_queue: Any) -> None:
    """Worker setup: a progress channel, and one numba thread (the processes already fill the cores)."""
    global _PROGRESS_QUEUE
    _PROGRESS_QUEUE = progress_queue
    try:
        import numba

        numba.set_num_threads(1)
    except Exception:  # pragma: no cover - numba missing or threading layer refusing: run as is
        pass


def _solve_group(case: Any, subs: list[Subproblem], group: int) -> list[SubproblemResult]:
    def report(fraction: float, stage: str) -> None:
        if _PROGRESS_QUEUE is not None:
            _PROGRESS_QUEUE.put((group, fraction))

    return solve_subproblems(case, subs, report)


def _groups(subs: Sequence[Subproblem], n: int) -> list[list[Subproblem]]:
    # Round robin over the plan (altitude-major) gives every worker the same mix of altitudes.
    return [list(subs[i::n]) for i in range(n) if subs[i::n]]


def solve_local(
    case: Any, subproblems: Sequence[Subproblem], progress: Progress | None = None, workers: int | None = None
) -> list[SubproblemResult]:
    """Solve subproblems on this machine: one lock-step group per process (spawn context).

    Parameters
    ----------
    case : app.engine.Case or a stand-in map (must pickle)
    subproblems : sequence of Subproblem
    progress : callable, optional
        ``progress(fraction, "subproblems")``.
    workers : int, optional
        Processes; default one per core. 1 solves everything in this process. The results do not
        depend on it (each run has its own seed and the cache only avoids repeats).

    Returns
    -------
    list of SubproblemResult, in plan order.
    """
    report: Progress = progress if progress is not None else (lambda f, s: None)
    n_workers = max(1, min(workers if workers is not None else (os.cpu_count() or 1), len(subproblems)))
    if n_workers == 1:
        return solve_subproblems(case, subproblems, report)
    groups = _groups(subproblems, n_workers)
    weights = [sum(s.evaluations for s in g) for g in groups]
    fractions = [0.0] * len(groups)
    ctx = multiprocessing.get_context("spawn")
    progress_queue = ctx.Queue()
    by_group: dict[int, list[SubproblemResult]] = {}
    with ProcessPoolExecutor(
        max_workers=len(groups), mp_context=ctx, initializer=_worker_init, initargs=(progress_queue,)
    ) as pool:
        futures = {pool.submit(_solve_group, case, g, i): i for i, g in enumerate(groups)}
        pending = set(futures)
        while pending:
            finished, pending = wait(pending, timeout=0.25, return_when=FIRST_COMPLETED)
            for fut in finished:
                by_group[futures[fut]] = fut.result()
                fractions[futures[fut]] = 1.0
            try:
                while True:
                    g, f = progress_queue.get_nowait()
                    fractions[g] = max(fractions[g], f)
            except queue_module.Empty:
                pass
            report(sum(w * f for w, f in zip(weights, fractions, strict=True)) / sum(weights), "subproblems")
    results = [r for i in range(len(groups)) for r in by_group[i]]
    return sorted(results, key=lambda r: r.subproblem.index)


def compute_tube(
    case: Any, settings: TubeSettings, progress: Progress | None = None, workers: int | None = None
) -> TubeResult:
    """Plan, solve (one process per core) and assemble a tube locally.

    Parameters
    ----------
    case : app.engine.Case or a stand-in map
    settings : TubeSettings
    progress : callable, optional
        ``progress(fraction, stage)`` with stages "plan", "subproblems", "montecarlo: ...", "assembled".
    workers : int, optional
        Processes for the subproblems; default one per core (see :func:`solve_local`).
    """
    t0 = time.perf_counter()
    report: Progress = progress if progress is not None else (lambda f, s: None)
    report(0.0, "plan")
    subs = plan_tube(case, settings)
    n_workers = max(1, min(workers if workers is not None else (os.cpu_count() or 1), len(subs)))
    solve_share = 0.9 if settings.mc_n > 0 else 0.98
    results = solve_local(case, subs, lambda f, s: report(0.01 + solve_share * f, s), n_workers)
    base = 0.01 + solve_share
    result = assemble_tube(case, settings, results, lambda f, s: report(base + (1 - base) * f, s))
    return replace(result, wall_time_s=time.perf_counter() - t0, workers=n_workers)


# =====================================================================================================
# A test map with a known image
# =====================================================================================================


@dataclass(frozen=True)
class _Deployment:
    altitude_m: float


@dataclass(frozen=True)
class LinearMap:
    """A linear map of the uncertainty box, whose image at every altitude is a known zonotope.

    Crossing at altitude H: ``(east, north) = scale(H) * (A @ u) + offset(H)`` with
    ``scale(H) = (top - H) / (top - ground)``, so the image is the zonotope spanned by the columns of
    ``scale(H) * A * half_width`` around ``offset(H)``. Quacks like a Case for the tube code.

    Attributes
    ----------
    matrix_m : tuple of tuple of float
        2 x k matrix A, metres per parameter unit.
    uncertainty : tuple of UncertainParameter
        k parameters (names, half widths, distributions).
    ground_altitude_m, top_altitude_m : float
    drift_m : tuple of float
        (east, north) offset of the nominal crossing at the ground, metres; linear in altitude.
    fail_radius_m : float or None
        If set, runs whose crossing at the ground lies farther than this from the nominal report failure.
    """

    matrix_m: tuple[tuple[float, ...], tuple[float, ...]]
    uncertainty: tuple[Any, ...]
    ground_altitude_m: float = 0.0
    top_altitude_m: float = 10_000.0
    drift_m: tuple[float, float] = (2000.0, 500.0)
    fail_radius_m: float | None = None

    @property
    def deployment(self) -> _Deployment:
        return _Deployment(self.top_altitude_m)

    def scale(self, altitude_m: float) -> float:
        return (self.top_altitude_m - altitude_m) / (self.top_altitude_m - self.ground_altitude_m)

    def simulate_batch(self, U: FloatArray, altitudes_m: Sequence[float]) -> Any:
        from types import SimpleNamespace

        A = np.asarray(self.matrix_m, dtype=np.float64)
        # Elementwise products summed in a fixed order: bitwise the same whatever the batch size
        # (a BLAS matmul is not), as the engine's per-row integration is.
        Y = (np.asarray(U, dtype=np.float64)[:, None, :] * A[None, :, :]).sum(axis=2)
        s = np.array([self.scale(h) for h in altitudes_m])
        east = Y[:, :1] * s + self.drift_m[0] * s
        north = Y[:, 1:2] * s + self.drift_m[1] * s
        failed = np.zeros(len(U), dtype=bool)
        if self.fail_radius_m is not None:
            failed = np.hypot(Y[:, 0], Y[:, 1]) > self.fail_radius_m
        return SimpleNamespace(east_m=east, north_m=north, time_s=np.zeros_like(east), failed=failed)

    def nominal_track(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        h = np.linspace(self.top_altitude_m, self.ground_altitude_m, 50)
        s = np.array([self.scale(v) for v in h])
        return self.drift_m[0] * s, self.drift_m[1] * s, h

    def enu_to_lonlat(self, east_m: FloatArray, north_m: FloatArray) -> tuple[FloatArray, FloatArray]:
        # Equirectangular about (lon 111.7, lat 41.5): enough for a test map.
        lat0, lon0, r = 41.5, 111.7, 6_371_000.0
        lat = lat0 + np.degrees(np.asarray(north_m) / r)
        lon = lon0 + np.degrees(np.asarray(east_m) / (r * math.cos(math.radians(lat0))))
        return lon, lat

    def zonotope_m(self, altitude_m: float) -> FloatArray:
        """Vertices of the exact image at an altitude, counter-clockwise, (2k, 2) metres."""
        A = np.asarray(self.matrix_m, dtype=np.float64)
        hw = np.array([float(p.half_width) for p in self.uncertainty])
        s = self.scale(altitude_m)
        gens = (A * hw).T * s  # (k, 2) generators
        gens = gens[np.hypot(gens[:, 0], gens[:, 1]) > 0]
        # Point each generator into the upper half plane, then walk them by angle: the classic
        # zonotope boundary, starting from the lowest vertex (the sum of the flipped generators).
        flip = (gens[:, 1] < 0) | ((gens[:, 1] == 0) & (gens[:, 0] < 0))
        g = np.where(flip[:, None], -gens, gens)
        order = np.argsort(np.arctan2(g[:, 1], g[:, 0]))
        g = g[order]
        start = -g.sum(axis=0)
        steps = np.vstack([2 * g, -2 * g])
        verts = start + np.cumsum(np.vstack([np.zeros((1, 2)), steps[:-1]]), axis=0)
        centre = np.array(self.drift_m) * s
        return verts + centre
