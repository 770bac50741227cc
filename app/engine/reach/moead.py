"""The MOEA/D driver: MOEA/D runs (pymoo's algorithm on plain arrays, moead_loop.py) driven by
ask/tell in lock step over one simulation archive per process (:func:`solve_subproblems`,
:func:`solve_subproblem`)."""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from app.engine.reach.model import DescentModel, FloatArray, Progress, _simulate
from app.engine.reach.moead_loop import MoeadLoop
from app.engine.reach.subproblem import Subproblem, SubproblemResult
from app.engine.tube import boundary_candidates, frame_objectives

#: Longest stretch of lock-step rounds without a progress call, seconds.
PROGRESS_INTERVAL_S = 0.5


class _Archive:
    """Every parameter vector simulated in this process, with its crossings at every job altitude."""

    def __init__(self, case: DescentModel, altitudes_m: Sequence[float], n_parameters: int) -> None:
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
        from pymoo.util.ref_dirs import get_reference_directions

        self.sub = sub
        self.archive = archive
        self.rows: list[NDArray[np.int64]] = []
        self.evaluations = 0
        self.simulations = 0
        self.n_failed = 0
        self.seed_rows = np.zeros(0, dtype=np.int64)
        ref_dirs = get_reference_directions("uniform", 2, n_partitions=sub.population - 1)
        initial: FloatArray | None = None
        if sub.seed_u:
            seeds = np.array(sub.seed_u, dtype=np.float64)
            self.seed_rows = archive.preload(
                self.full_u(seeds), np.array(sub.seed_east_m, dtype=np.float64), np.array(sub.seed_north_m)
            )
            initial = self._seeded_population(seeds, ref_dirs)
        # pymoo's MOEAD(ref_dirs, n_neighbors, Tchebicheff(), prob_neighbor_mating, SBX(prob=1.0,
        # eta), PM(eta), seed) on plain arrays: the same offspring bit for bit (moead_loop.py).
        self.algorithm = MoeadLoop(
            np.array(sub.lower),
            np.array(sub.upper),
            ref_dirs,
            n_neighbors=sub.n_neighbors,
            prob_neighbor_mating=sub.prob_neighbor_mating,
            sbx_eta=sub.sbx_eta,
            pm_eta=sub.pm_eta,
            seed=sub.seed,
            initial_x=initial,
        )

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

    def ask(self) -> FloatArray:
        return self.algorithm.ask()

    def tell(self, X: FloatArray, rows: NDArray[np.int64], new: NDArray[np.bool_]) -> None:
        F, bad = self._objectives_of_rows(rows)
        self.n_failed += int(bad.sum())
        self.algorithm.tell(F)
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
        return SubproblemResult(
            subproblem=sub,
            evaluations=self.evaluations,
            simulations=self.simulations,
            n_failed=self.n_failed,
            candidates_u=U[:, list(sub.columns)],
            candidates_east_m=east[keep],
            candidates_north_m=north[keep],
            front_u=self.algorithm.X.copy(),
            front_objectives_m=-self.algorithm.F,
        )


def solve_subproblems(
    case: DescentModel, subproblems: Sequence[Subproblem], progress: Progress | None = None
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
        ``progress(fraction, "subproblems")``: at every percent, and at least every
        ``PROGRESS_INTERVAL_S`` of work in between, so that a caller that cancels or beats a heartbeat
        in its callback is heard within a second however large the group.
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
    reported_at = time.monotonic()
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
        now = time.monotonic()
        if progress is not None and (
            done / total - reported >= 0.01 or now - reported_at >= PROGRESS_INTERVAL_S or not active
        ):
            reported, reported_at = done / total, now
            progress(reported, "subproblems")
    return [run.result() for run in runs]


def solve_subproblem(case: DescentModel, sub: Subproblem, progress: Progress | None = None) -> SubproblemResult:
    """Solve one subproblem with MOEA/D (see :func:`solve_subproblems` to batch several)."""
    return solve_subproblems(case, [sub], progress)[0]
