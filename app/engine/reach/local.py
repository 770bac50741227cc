"""Local driver: the subproblems over a process pool, one lock-step group per core
(:func:`solve_local`), and plan + solve + assemble in one call (:func:`compute_tube`)."""

from __future__ import annotations

import multiprocessing
import os
import queue as queue_module
import time
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import replace
from typing import Any

from app.engine._process import die_with_parent
from app.engine.reach.assembly import TubeResult, assemble_tube
from app.engine.reach.model import DescentModel, Progress
from app.engine.reach.moead import solve_subproblems
from app.engine.reach.settings import TubeSettings
from app.engine.reach.subproblem import Subproblem, SubproblemResult, plan_tube

_PROGRESS_QUEUE: Any = None


def _worker_init(progress_queue: Any, parent_pid: int) -> None:
    """Worker setup: die with the parent, a progress channel, one numba thread (the processes fill the cores)."""
    global _PROGRESS_QUEUE
    # A parent killed outright (SIGKILL, the OOM killer, a timeout) runs no clean-up: without this
    # the pool would go on computing as orphans (the resource tracker then ends once they are gone).
    die_with_parent(parent_pid)
    _PROGRESS_QUEUE = progress_queue
    try:
        import numba

        numba.set_num_threads(1)
    except Exception:  # pragma: no cover - numba missing or threading layer refusing: run as is
        pass


def _solve_group(case: DescentModel, subs: list[Subproblem], group: int) -> list[SubproblemResult]:
    def report(fraction: float, stage: str) -> None:
        if _PROGRESS_QUEUE is not None:
            _PROGRESS_QUEUE.put((group, fraction))

    return solve_subproblems(case, subs, report)


def lockstep_groups(subs: Sequence[Subproblem], n: int) -> list[list[Subproblem]]:
    """The subproblems in ``n`` groups (fewer if there are fewer subproblems), each solved in lock step.

    Round robin over the plan (altitude-major) gives every group the same mix of altitudes, so the
    groups take about the same time. ``tubes tube`` and the service's parts split alike: with as many
    processes they cache the same vectors and count the same simulations.
    """
    return [list(subs[i::n]) for i in range(n) if subs[i::n]]


def solve_local(
    case: DescentModel, subproblems: Sequence[Subproblem], progress: Progress | None = None, workers: int | None = None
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
    groups = lockstep_groups(subproblems, n_workers)
    weights = [sum(s.evaluations for s in g) for g in groups]
    fractions = [0.0] * len(groups)
    ctx = multiprocessing.get_context("spawn")
    progress_queue = ctx.Queue()
    by_group: dict[int, list[SubproblemResult]] = {}
    with ProcessPoolExecutor(
        max_workers=len(groups), mp_context=ctx, initializer=_worker_init, initargs=(progress_queue, os.getpid())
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
    case: DescentModel, settings: TubeSettings, progress: Progress | None = None, workers: int | None = None
) -> TubeResult:
    """Plan, solve (one process per core) and assemble a tube locally (faces: :func:`compute_faces_tube`).

    Parameters
    ----------
    case : app.engine.Case or a stand-in map
    settings : TubeSettings
    progress : callable, optional
        ``progress(fraction, stage)`` with stages "plan", "subproblems", "montecarlo: ...", "assembled".
    workers : int, optional
        Processes for the subproblems; default one per core (see :func:`solve_local`).
    """
    if settings.method == "faces":
        from app.engine.reach.faces import compute_faces_tube

        return compute_faces_tube(case, settings, progress, workers)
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
