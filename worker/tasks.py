"""The Celery tasks, registered by name (the API sends them by name and never imports this module).

Tasks are thin: they hand the job id to :mod:`worker.execution` with this process's context.
``acks_late`` + ``reject_on_worker_lost`` come from the app configuration (``app.jobs.celery_config``).
A task that meets a database outage (after the store's own patient retries) is handed back to the
broker, not acknowledged: a lost claim would otherwise leave its job queued with no message.
The worker's main process also reports its liveness and what it received (:mod:`worker.liveness`).
"""

from __future__ import annotations

import logging
import os
import signal
from collections.abc import Callable
from typing import Any, TypeVar

from celery import Task, shared_task
from celery.exceptions import Reject
from celery.signals import task_received, worker_init, worker_process_init, worker_ready, worker_shutdown

from app.config import get_settings
from app.engine._process import set_parent_death_signal
from app.jobs import TASK_RUN_JOB, TASK_TUBE_ASSEMBLE, TASK_TUBE_PART
from app.store import is_outage
from worker import execution
from worker.context import context, reset_context
from worker.liveness import WorkerLiveness
from worker.warmup import import_job_modules, load_kernels
from worker.webhooks import WebhookSender

log = logging.getLogger(__name__)
T = TypeVar("T")
_liveness: WorkerLiveness | None = None
_pool_processes: int | None = None
_webhooks: WebhookSender | None = None


@worker_init.connect
def _start_liveness(sender: Any = None, **_: Any) -> None:
    # In the main process, before the pool starts: the first message may come right after.
    global _liveness, _pool_processes
    settings = get_settings()
    # The pool size as the worker resolved it (--concurrency, TUBES_WORKER_CONCURRENCY or the cores);
    # app.conf does not hold a command-line --concurrency. The pool processes fork from here and
    # inherit it (their numba threads), and the heartbeat publishes it (a tube's part count).
    concurrency = getattr(sender, "concurrency", None)
    _pool_processes = concurrency if isinstance(concurrency, int) and concurrency > 0 else None
    _liveness = WorkerLiveness(settings.store_url, str(getattr(sender, "hostname", None) or "worker"),
                               settings.worker_heartbeat_s, _pool_processes)  # fmt: skip
    global _webhooks
    # The outbox of webhook calls is sent from here too: off the request path, and without holding
    # a pool process while a receiver is slow.
    _webhooks = WebhookSender(settings)
    # Before the fork: every pool process inherits the imports (worker.warmup).
    log.info("warm-up: job modules imported in %.2f s", import_job_modules())


def _background_threads() -> tuple[WorkerLiveness | WebhookSender, ...]:
    """The main process's threads that are set up (liveness first): started and stopped together."""
    return tuple(thread for thread in (_liveness, _webhooks) if thread is not None)


@worker_ready.connect
def _start_threads_once_the_pool_is_forked(**_: Any) -> None:
    # The liveness and webhook threads open SQLite connections; a pool process forked while one is
    # open inherits SQLite's per-process lock and WAL-index state and may then read a stale snapshot
    # for good (seen: a queued job that one pool process could never claim). Receipts of messages
    # taken before this wait in memory and are written on the liveness thread's first round.
    for thread in _background_threads():
        thread.start()


@task_received.connect
def _note_receipt(request: Any = None, **_: Any) -> None:
    if _liveness is None or request is None:
        return
    args = list(request.args or ())
    if request.name == TASK_RUN_JOB and args:
        _liveness.received(str(args[0]))
    elif request.name == TASK_TUBE_PART and len(args) >= 2:
        _liveness.received(str(args[0]), int(args[1]))


@worker_shutdown.connect
def _stop_liveness(**_: Any) -> None:
    for thread in _background_threads():
        thread.stop()


def _hand_back_on_outage(run: Callable[[], T]) -> T:
    try:
        return run()
    except Exception as exc:
        if not is_outage(exc):
            raise
        log.warning("job store unavailable (%s): the task goes back to the queue", type(exc).__name__)
        raise Reject(f"job store unavailable: {type(exc).__name__}", requeue=True) from exc


@worker_process_init.connect
def _fresh_process(**_: Any) -> None:
    from celery import current_app

    # A pool process must not outlive its worker: an orphan would go on computing a job whose
    # heartbeat the sweeper is about to declare dead (and hand to another worker).
    set_parent_death_signal(signal.SIGKILL)
    reset_context(_pool_processes or current_app.conf.worker_concurrency)
    # The kernels load per process, before the first job rather than inside it (worker.warmup).
    log.info("warm-up: engine kernels loaded in %.2f s", load_kernels())


@shared_task(name=TASK_RUN_JOB, bind=True)
def run_job(self: Task, job_id: str) -> str:
    """Run one job (a tube job is planned here and fanned out)."""
    hostname = self.request.hostname or "worker"
    return _hand_back_on_outage(lambda: execution.execute_job(context(), self.app, job_id, hostname))


@shared_task(name=TASK_TUBE_PART, bind=True)
def tube_part(self: Task, job_id: str, idx: int, standalone: bool = False) -> int | str:
    """Solve one group of a tube job's MOEA/D subproblems."""
    worker = f"{self.request.hostname or 'worker'}:{os.getpid()}"
    return _hand_back_on_outage(lambda: execution.execute_part(context(), self.app, job_id, idx, standalone, worker))


@shared_task(name=TASK_TUBE_ASSEMBLE, bind=True)
def tube_assemble(self: Task, _part_results: Any, job_id: str) -> str:
    """Assemble a tube job's rings once all its parts are done (the chord body)."""
    return _hand_back_on_outage(lambda: execution.execute_assembly(context(), job_id))
