"""The bodies of the Celery tasks: claim in the store, run the engine, store the outcome.

Every path ends with the job in a final state or deliberately left for the sweeper: a deterministic
error (bad spec, engine refusal, bug) fails the job with a message; only a dead worker leaves it
running with a stale heartbeat, which the sweeper re-queues.
"""

from __future__ import annotations

import logging
import os
import uuid

from celery import Celery, chord
from celery.exceptions import SoftTimeLimitExceeded

from app.engine.reach.settings import TubeSettings
from app.jobs import TASK_TUBE_ASSEMBLE, TASK_TUBE_PART
from app.preflight import ResolvedJob
from app.schemas.jobs import JobStatus
from app.spec import Case, CaseError
from app.store import ASSEMBLY_STAGE, FANOUT_STAGE, JobRecord, is_outage
from worker.context import WorkerContext, all_cores
from worker.pacing import paced
from worker.progress import JobCancelledError, JobMonitor
from worker.runners import run_local

log = logging.getLogger(__name__)

# Shares of a tube job's progress: planning (one nominal run), the subproblems, the assembly and
# its Monte Carlo comparison.
PLAN_SHARE = 0.02
PARTS_SHARE = 0.88
ASSEMBLY_BASE = PLAN_SHARE + PARTS_SHARE


def _describe(exc: BaseException) -> str:
    if isinstance(exc, CaseError):
        return f"{exc.field}: {exc.message}"
    if isinstance(exc, SoftTimeLimitExceeded):
        return "the job exceeded the task time limit (TUBES_TASK_TIME_LIMIT_S)"
    return f"{type(exc).__name__}: {exc}"


def execute_job(ctx: WorkerContext, app: Celery, job_id: str, hostname: str) -> str:
    """Run a job, or for a moead tube plan it and fan the subproblems out as a chord."""
    store, settings = ctx.store, ctx.settings
    job = store.claim(job_id, hostname, stale_after_s=settings.heartbeat_timeout_s, max_attempts=settings.max_attempts)
    if job is None:
        return "skipped"  # another runner has it, it is finished or cancelled, or out of attempts
    try:
        resolved = ResolvedJob.from_stored(job.spec, job.kind, job.budget)
        if isinstance(resolved.settings, TubeSettings) and resolved.settings.method == "moead":
            return _start_tube(ctx, app, job, resolved.case, resolved.settings)
        with JobMonitor(store, job_id, interval_s=settings.job_heartbeat_s) as monitor:
            if isinstance(resolved.settings, TubeSettings):
                with all_cores():  # a faces tube is one process's batches: give them every core
                    outcome = run_local(resolved, monitor.progress, settings.paced_work_s)
            else:
                outcome = run_local(resolved, monitor.progress, settings.paced_work_s)
        store.succeed(job_id, outcome.result, summary=outcome.summary, simulations_used=outcome.simulations)
        return "succeeded"
    except JobCancelledError:
        return "cancelled"
    except Exception as exc:
        if is_outage(exc):
            raise  # not the job's fault: the task goes back to the queue (worker.tasks)
        log.exception("job %s failed", job_id)
        store.fail(job_id, _describe(exc))
        return "failed"


def tube_part_count(ctx: WorkerContext, n_subproblems: int) -> int:
    """How many parts a tube job is split into: ``TUBES_TUBE_PARTS``, else the live worker processes.

    One part per pool process of every live worker (their heartbeats say their pool sizes), so that
    each process lock-steps its share of the subproblems and simulates one batch per round, as
    ``tubes tube`` does with one group per core. Without any heartbeat yet: this host's share,
    ``TUBES_WORKER_CONCURRENCY`` or one per core.
    """
    store, settings = ctx.store, ctx.settings
    parts = settings.tube_parts or store.live_worker_processes(settings.worker_timeout_s)
    if not parts:
        parts = settings.worker_concurrency or os.cpu_count() or 1
    return max(1, min(parts, n_subproblems))


def _start_tube(ctx: WorkerContext, app: Celery, job: JobRecord, case: Case, tube_settings: TubeSettings) -> str:
    from app.engine.reach import lockstep_groups, plan_tube

    store, settings = ctx.store, ctx.settings
    with JobMonitor(store, job.id, interval_s=settings.job_heartbeat_s, weight=PLAN_SHARE) as monitor:
        monitor.progress(0.0, "plan")
        with all_cores():
            subs = plan_tube(case, tube_settings)
        monitor.progress(1.0, "plan")
    if not store.part_count(job.id):
        # The same round-robin groups as `tubes tube` with as many processes; a re-run of the plan
        # (its worker died) keeps the parts made before, finished ones included.
        groups = lockstep_groups(subs, tube_part_count(ctx, len(subs)))
        store.init_parts(job.id, [[sub.to_dict() for sub in group] for group in groups])
    todo = store.parts_not_done(job.id)
    if not todo:
        app.send_task(TASK_TUBE_ASSEMBLE, args=[None, job.id], queue=settings.queue)
        return "assembling"
    task_ids = {idx: str(uuid.uuid4()) for idx in todo}
    store.set_part_tasks(job.id, task_ids)
    store.add_task_ids(job.id, list(task_ids.values()))
    store.report_progress(job.id, PLAN_SHARE, FANOUT_STAGE)
    header = [
        app.signature(TASK_TUBE_PART, args=(job.id, idx, False), queue=settings.queue, task_id=task_id)
        for idx, task_id in task_ids.items()
    ]
    chord(header)(app.signature(TASK_TUBE_ASSEMBLE, args=(job.id,), queue=settings.queue))
    return f"fanned out {len(header)} parts"


def execute_part(
    ctx: WorkerContext, app: Celery, job_id: str, idx: int, standalone: bool, worker: str = "worker"
) -> int | str:
    """Solve one group of tube subproblems; a re-sent (standalone) part triggers the assembly itself."""
    from app.engine.reach import Subproblem, solve_subproblems

    store, settings = ctx.store, ctx.settings
    if store.status(job_id) != JobStatus.running:
        return "skipped"
    payload = store.claim_part(job_id, idx, stale_after_s=settings.heartbeat_timeout_s, worker=worker)
    if payload is None:
        return "skipped"  # done already, or being solved by a live worker
    try:
        case = ResolvedJob.from_stored(store.get_spec(job_id), "tube").case
        subs = [Subproblem.from_dict(d) for d in payload]
        with JobMonitor(
            store, job_id, interval_s=settings.job_heartbeat_s, part=idx,
            base=PLAN_SHARE, weight=PARTS_SHARE, stage=FANOUT_STAGE,
        ) as monitor:  # fmt: skip
            model = paced(case, monitor.pulse, settings.paced_work_s)  # a generation in timed pieces
            results = solve_subproblems(model, subs, monitor.progress)
        store.save_part(job_id, idx, [r.to_dict() for r in results])
    except JobCancelledError:
        return "cancelled"
    except Exception as exc:
        if is_outage(exc):
            raise
        log.exception("job %s part %d failed", job_id, idx)
        store.fail(job_id, f"subproblem group {idx}: {_describe(exc)}")
        return "failed"
    if standalone and not store.parts_not_done(job_id):
        # The chord waiting for the original message of this part may never fire (its worker died).
        app.send_task(TASK_TUBE_ASSEMBLE, args=[None, job_id], queue=settings.queue)
    return idx


def execute_assembly(ctx: WorkerContext, job_id: str) -> str:
    """Build the rings from every part's candidates, compare with Monte Carlo, store the tube."""
    from app.engine.reach import SubproblemResult, assemble_tube

    store, settings = ctx.store, ctx.settings
    if not store.claim_assembly(job_id):
        return "skipped"  # finished, cancelled, or another worker is assembling
    try:
        by_part = store.part_results(job_id)
        if len(by_part) != store.part_count(job_id):
            # Fired early (a part was re-sent meanwhile): hand liveness back to the parts.
            store.report_progress(job_id, 0.0, FANOUT_STAGE)
            return "waiting for parts"
        resolved = ResolvedJob.from_stored(store.get_spec(job_id), "tube")
        case, tube_settings = resolved.case, resolved.settings
        if not isinstance(tube_settings, TubeSettings):
            raise CaseError("resolved.settings", f"a {resolved.kind.value} job has no tube to assemble")
        results = [SubproblemResult.from_dict(d) for idx in sorted(by_part) for d in by_part[idx]]
        with JobMonitor(
            store, job_id, interval_s=settings.job_heartbeat_s,
            base=ASSEMBLY_BASE, weight=1.0 - ASSEMBLY_BASE, stage_prefix=f"{ASSEMBLY_STAGE}: ",
        ) as monitor, all_cores():  # fmt: skip
            model = paced(case, monitor.pulse, settings.paced_work_s)  # its Monte Carlo check, in timed pieces
            tube = assemble_tube(model, tube_settings, results, monitor.progress)
        metrics = tube.metrics()
        store.succeed(
            job_id, tube.to_geojson(case), summary=metrics, simulations_used=int(metrics.get("simulations", 0))
        )
        return "succeeded"
    except JobCancelledError:
        return "cancelled"
    except Exception as exc:
        if is_outage(exc):
            raise
        log.exception("job %s assembly failed", job_id)
        store.fail(job_id, f"assembly: {_describe(exc)}")
        return "failed"
