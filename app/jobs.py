"""Glue between the API, the job store and Celery: submit, dispatch, cancel, sweep.

The API never imports ``worker``: tasks are sent by name. The Celery configuration is built here
(one function, used by the API's client app and by the worker app) so that both sides agree on the
broker, the queue and the delivery guarantees.
"""

from __future__ import annotations

import logging
import threading
import uuid
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from celery import Celery
from kombu.transport.sqlalchemy import Transport as _SQLAlchemyTransport

from app.config import Settings
from app.schemas.jobs import JobStatus
from app.store import DEFAULT_TEAM, JobRecord, JobStore, is_outage

if TYPE_CHECKING:
    from app.preflight import ResolvedJob
    from app.spec import Spec

log = logging.getLogger(__name__)

TASK_RUN_JOB = "tubes.run_job"
TASK_TUBE_PART = "tubes.tube_part"
TASK_TUBE_ASSEMBLE = "tubes.tube_assemble"


class EmbeddedTransport(_SQLAlchemyTransport):
    """kombu's SQLAlchemy transport polling a SQLite file every 0.1 s instead of every second.

    The stock transport hands transport options to ``create_engine``, so the polling interval can
    only be changed on the class.
    """

    polling_interval = 0.1


# -- Celery ---------------------------------------------------------------------------------------
def celery_config(settings: Settings) -> dict[str, Any]:
    """Celery settings shared by the API (publisher) and the workers."""
    # Longer than the longest task: Redis must not hand a message to a second worker while the first
    # one is still legitimately working on it. A dead worker's job is rescued by the sweeper instead.
    visibility_timeout_s = settings.task_time_limit_s + 3600
    conf: dict[str, Any] = {
        "broker_url": settings.broker_url,
        "result_backend": settings.result_backend,
        "task_default_queue": settings.queue,
        "task_acks_late": True,
        "task_reject_on_worker_lost": True,
        "worker_prefetch_multiplier": 1,
        "task_time_limit": settings.task_time_limit_s,
        "task_soft_time_limit": max(settings.task_time_limit_s - 60, 5),
        "task_serializer": "json",
        "result_serializer": "json",
        "accept_content": ["json"],
        "result_expires": 24 * 3600,
        "broker_connection_retry_on_startup": True,
        # Celery would terminate a running acks_late task when the broker connection drops (its
        # message may come back). Here a second delivery is harmless (JobStore.claim refuses a job
        # with a live heartbeat), while terminating throws away up to hours of a tube: keep going.
        "worker_cancel_long_running_tasks_on_connection_loss": False,
        "worker_send_task_events": False,
        "task_send_sent_event": False,
        "worker_hijack_root_logger": False,
        # A pool process loads the engine's kernels before it reports up (worker.warmup): about a
        # second, several on a loaded machine, beyond Celery's 4 s default that would kill it.
        "worker_proc_alive_timeout": 60.0,
    }
    if settings.embedded:
        conf["broker_transport"] = f"{__name__}:EmbeddedTransport"
        conf["broker_transport_options"] = {"connect_args": {"timeout": 30}}
        conf["database_engine_options"] = {"connect_args": {"timeout": 30}}
        settings.data_dir.mkdir(parents=True, exist_ok=True)
    else:
        conf["broker_transport_options"] = {"visibility_timeout": visibility_timeout_s}
        # Take a message only when a pool process is free to run it: a message held in reserve by
        # a worker that then dies sits unacknowledged for the whole visibility timeout. (What a
        # worker has received and not yet claimed is also re-sent when the worker dies: receipts.)
        conf["worker_disable_prefetch"] = True
        conf["result_backend_transport_options"] = {"visibility_timeout": visibility_timeout_s}
        conf["redis_backend_health_check_interval"] = 30
    return conf


def make_celery(settings: Settings, *, main: str = "tubes", include: Sequence[str] = ()) -> Celery:
    """A Celery app configured from settings (no connection is opened here)."""
    app = Celery(main, set_as_current=False, include=list(include))
    app.conf.update(celery_config(settings))
    return app


# -- resolution before anything is queued ---------------------------------------------------------
def preflight(kind: str, spec: Spec, settings: Settings) -> ResolvedJob:
    """Resolve a request completely (job settings, box, budget against the server's cap) before it is queued.

    Raises
    ------
    CaseError
        Every problem, located in the spec (the API answers 422 at ``body.spec.<loc>``).
    """
    from app.preflight import resolve

    return resolve(kind, spec, settings.max_budget)


# -- the service ----------------------------------------------------------------------------------
class BrokerUnavailableError(RuntimeError):
    """The task could not be handed to the broker; the job has been marked failed."""


class JobNotFoundError(LookupError):
    pass


class JobFinishedError(RuntimeError):
    """The job is already succeeded or failed and cannot be cancelled."""

    def __init__(self, job: JobRecord) -> None:
        super().__init__(f"job {job.id} is already {job.status}")
        self.job = job


class JobService:
    """Submit, dispatch, cancel and sweep jobs; owns no state besides its collaborators."""

    def __init__(self, settings: Settings, store: JobStore, celery: Celery) -> None:
        self.settings = settings
        self.store = store
        self.celery = celery
        self._sweeps = 0

    def submit(
        self,
        kind: str,
        checked: ResolvedJob,
        *,
        owner: str | None = None,
        team: str = DEFAULT_TEAM,
        idempotency_key: str | None = None,
        request_hash: str | None = None,
    ) -> tuple[JobRecord, bool]:
        """Store the job (of ``team``) and queue it; returns the record and whether it is new.

        Raises CaseError at ``job.webhook.url`` for a webhook this server will not call for ``team``.
        """
        from app.webhooks import check_webhook

        check_webhook(checked.webhook, team, self.settings)
        record, created = self.store.create_job(
            str(uuid.uuid4()), kind, checked.stored(), budget=checked.budget, owner=owner, team=team,
            idempotency_key=idempotency_key, request_hash=request_hash,
        )  # fmt: skip
        if created:
            self.dispatch(record.id, fail_job=True)
        return record, created

    def dispatch(self, job_id: str, *, fail_job: bool = False) -> bool:
        """Send the job's task. On a broker error the job is failed (``fail_job``) or left for the sweeper."""
        task_id = str(uuid.uuid4())
        try:
            self.celery.send_task(
                TASK_RUN_JOB,
                args=[job_id],
                task_id=task_id,
                queue=self.settings.queue,
                # The store holds the outcome; without this Celery subscribes to the result backend
                # and, with Redis down, retries that for 20 s before the publish even starts.
                ignore_result=True,
                retry=True,
                retry_policy={"max_retries": 2, "interval_start": 0, "interval_step": 0.5, "interval_max": 1},
            )
        except Exception as exc:
            log.warning("could not queue job %s: %s", job_id, exc)
            if fail_job:
                self.store.fail(job_id, f"could not queue the job: broker unavailable ({type(exc).__name__})")
                raise BrokerUnavailableError(str(exc)) from exc
            return False
        self.store.mark_dispatched(job_id, [task_id])
        return True

    def cancel(self, job_id: str) -> JobRecord:
        """Mark a queued or running job cancelled and revoke its tasks; idempotent for cancelled jobs."""
        record = self.store.cancel(job_id)
        if record is None:
            raise JobNotFoundError(job_id)
        if record.status != JobStatus.cancelled:
            raise JobFinishedError(record)
        self._revoke(record.task_ids)
        return record

    def _revoke(self, task_ids: Sequence[str]) -> None:
        # Remote control needs a fanout exchange (Redis has one, the embedded SQLite broker does not);
        # there the worker notices the cancel through the store at its next heartbeat instead.
        if not task_ids or self.settings.embedded:
            return
        try:
            self.celery.control.revoke(list(task_ids), terminate=True, signal="SIGTERM")
        except Exception as exc:  # a cancel must not fail because the broker hiccups
            log.warning("revoke of %s failed: %s", task_ids, exc)

    def sweep_once(self) -> list[str]:
        """Re-queue jobs whose worker died and re-send jobs whose message was lost; returns their ids."""
        requeued, lost = self.store.sweep(
            stale_after_s=self.settings.heartbeat_timeout_s,
            max_attempts=self.settings.max_attempts,
            redispatch_after_s=self.settings.redispatch_queued_after_s,
            worker_timeout_s=self.settings.worker_timeout_s,
        )
        sent = [job_id for job_id in (*requeued, *lost) if self.dispatch(job_id)]
        parts = self.store.sweep_parts(
            stale_after_s=self.settings.heartbeat_timeout_s,
            max_attempts=self.settings.max_attempts,
            redispatch_after_s=self.settings.redispatch_queued_after_s,
            worker_timeout_s=self.settings.worker_timeout_s,
        )
        for job_id, idx, task_id in parts:
            self._resend_part(job_id, idx, task_id)
        unassembled = self.store.sweep_unassembled(stale_after_s=self.settings.heartbeat_timeout_s)
        self._sweeps += 1
        if self._sweeps % 1000 == 1:
            self.store.prune_workers()  # rows of workers gone for a day
        for job_id in unassembled:
            self._resend_assembly(job_id)
        if sent or parts or unassembled:
            log.info(
                "sweeper re-sent jobs %s, parts %s and assemblies %s",
                sent, [(j, i) for j, i, _ in parts], unassembled,
            )  # fmt: skip
        return sent

    def _resend_assembly(self, job_id: str) -> None:
        try:
            self.celery.send_task(
                TASK_TUBE_ASSEMBLE,
                args=[None, job_id],  # the chord callback's signature: (parts' results, job id)
                queue=self.settings.queue,
                retry=True,
                retry_policy={"max_retries": 2, "interval_start": 0, "interval_step": 0.5, "interval_max": 1},
            )
        except Exception as exc:  # the next sweep tries again after heartbeat_timeout_s
            log.warning("could not re-send the assembly of job %s: %s", job_id, exc)

    def _resend_part(self, job_id: str, idx: int, task_id: str | None) -> None:
        # Same task id as the chord member it replaces: a result backend that polls the chord
        # (the embedded one) then sees it complete. `standalone` makes the part start the assembly
        # itself when it is the last, for brokers whose chord counter never hears of it (Redis).
        try:
            self.celery.send_task(
                TASK_TUBE_PART,
                args=[job_id, idx, True],
                task_id=task_id or str(uuid.uuid4()),
                queue=self.settings.queue,
                retry=True,
                retry_policy={"max_retries": 2, "interval_start": 0, "interval_step": 0.5, "interval_max": 1},
            )
        except Exception as exc:  # left pending: the next sweep re-sends it after redispatch_queued_after_s
            log.warning("could not re-send part %d of job %s: %s", idx, job_id, exc)

    def broker_ping(self, timeout_s: float = 2.0) -> None:
        """Raise if the broker cannot be reached."""
        if self.settings.redis_url:
            import redis

            client = redis.Redis.from_url(
                self.settings.redis_url, socket_timeout=timeout_s, socket_connect_timeout=timeout_s
            )
            try:
                client.ping()
            finally:
                client.close()
            return
        with self.celery.connection_for_write() as conn:
            conn.ensure_connection(max_retries=1, timeout=timeout_s)


class Sweeper:
    """A daemon thread that calls :meth:`JobService.sweep_once` every ``interval_s`` seconds."""

    def __init__(self, service: JobService, interval_s: float) -> None:
        self.service = service
        self.interval_s = interval_s
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self.interval_s <= 0 or self._thread is not None:
            return
        self._thread = threading.Thread(target=self._loop, name="tubes-sweeper", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.wait(self.interval_s):
            try:
                self.service.sweep_once()
            except Exception as exc:  # keep sweeping: the database may be back at the next round
                if is_outage(exc):
                    log.warning("sweep skipped: job store unavailable (%s)", type(exc).__name__)
                else:
                    log.exception("sweep failed")

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=max(self.interval_s, 1.0) + 5)
            self._thread = None
