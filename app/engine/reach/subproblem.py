"""The plan: :func:`plan_tube` turns a job into :class:`Subproblem` s, one per (altitude, frame,
quadrant), and :class:`SubproblemResult` is what a solved one hands back; both round-trip through
JSON (NaN as null)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from app.engine.errors import CaseError
from app.engine.reach.model import DescentModel, FloatArray, _simulate
from app.engine.reach.settings import (
    N_NEIGHBORS,
    PM_ETA,
    PROB_NEIGHBOR_MATING,
    SBX_ETA,
    TubeSettings,
    seed_design,
)
from app.engine.tube import FRAMES_DEG, QUADRANT_SIGNS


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


def plan_tube(case: DescentModel, settings: TubeSettings) -> list[Subproblem]:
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
