"""The Celery tasks, registered by name (the API sends them by name and never imports this module).

Tasks are thin: they hand the job id to :mod:`worker.execution` with this process's context.
``acks_late`` + ``reject_on_worker_lost`` come from the app configuration (``app.jobs.celery_config``).
"""

from __future__ import annotations

import os
import signal
from typing import Any

from celery import Task, shared_task
from celery.signals import worker_process_init

from app.jobs import TASK_RUN_JOB, TASK_TUBE_ASSEMBLE, TASK_TUBE_PART
from app.server import set_parent_death_signal
from worker import execution
from worker.context import context, reset_context


@worker_process_init.connect
def _fresh_process(**_: Any) -> None:
    from celery import current_app

    # A pool process must not outlive its worker: an orphan would go on computing a job whose
    # heartbeat the sweeper is about to declare dead (and hand to another worker).
    set_parent_death_signal(signal.SIGKILL)
    reset_context(current_app.conf.worker_concurrency)


@shared_task(name=TASK_RUN_JOB, bind=True)
def run_job(self: Task, job_id: str) -> str:
    """Run one job (a tube job is planned here and fanned out)."""
    return execution.execute_job(context(), self.app, job_id, self.request.hostname or "worker")


@shared_task(name=TASK_TUBE_PART, bind=True)
def tube_part(self: Task, job_id: str, idx: int, standalone: bool = False) -> int | str:
    """Solve one group of a tube job's MOEA/D subproblems."""
    worker = f"{self.request.hostname or 'worker'}:{os.getpid()}"
    return execution.execute_part(context(), self.app, job_id, idx, standalone, worker)


@shared_task(name=TASK_TUBE_ASSEMBLE, bind=True)
def tube_assemble(self: Task, _part_results: Any, job_id: str) -> str:
    """Assemble a tube job's rings once all its parts are done (the chord body)."""
    return execution.execute_assembly(context(), job_id)
