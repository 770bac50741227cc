"""The workers send the webhook calls the job store owes (its outbox, ``tubes_webhook_deliveries``).

A delivery row is written in the same transaction as the job's state change (claim, success,
failure, cancel: whichever process made it, the API or a worker). A thread in each worker's main
process takes the due rows (a lease, so two workers never send one row at once and a worker that
dies mid-call leaves it to another), POSTs the signed body (``app.webhooks``) and records the
outcome: delivered on a 2xx; retried after ``TUBES_WEBHOOK_BACKOFF_S`` x 2^(attempt - 1) on a
connection error, a timeout, 408, 429 or a 5xx, up to ``TUBES_WEBHOOK_MAX_ATTEMPTS``; failed at
once on a redirect (never followed), another 4xx, or a URL the server no longer calls.
Nothing here runs on the request path, and no pool process is held while a receiver is slow.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from datetime import timedelta
from typing import Any

from app.config import Settings
from app.schemas.jobs import JobPublic
from app.store import DEFAULT_TEAM, DeliveryRecord, JobStore, is_outage, utcnow
from app.webhooks import (
    DELIVERY_HEADER,
    EVENT_HEADER,
    SIGNATURE_HEADER,
    TIMESTAMP_HEADER,
    WebhookRefusedError,
    post,
    sign,
)

log = logging.getLogger(__name__)

RETRY_STATUS = frozenset({408, 429})


def delivery_body(store: JobStore, delivery: DeliveryRecord) -> str:
    """The JSON sent for a delivery: the event, its id, and the job as GET /api/v1/jobs/{id} shows it."""
    record = store.get_job(delivery.job_id, full=False)
    job: Any = json.loads(JobPublic.from_record(record).model_dump_json()) if record is not None else None
    return json.dumps(
        {"event": delivery.event, "delivery": delivery.id, "job_id": delivery.job_id, "job": job},
        separators=(",", ":"),
    )


def deliver(store: JobStore, settings: Settings, delivery: DeliveryRecord) -> str:
    """Make one attempt at ``delivery`` and record it; returns the delivery's new status."""
    body = delivery.body
    if body is None:
        body = delivery_body(store, delivery)
        store.set_delivery_body(delivery.id, body)
    secret = settings.webhook_secret(delivery.team or DEFAULT_TEAM)  # jobs stored before teams
    if secret is None:
        store.finish_delivery(delivery.id, delivered=False, error="the job's team has no webhook secret any more")
        return "failed"
    raw = body.encode()
    timestamp = int(time.time())
    headers = {
        "Content-Type": "application/json",
        "User-Agent": "tubes-webhooks/1",
        EVENT_HEADER: delivery.event,
        DELIVERY_HEADER: delivery.id,
        TIMESTAMP_HEADER: str(timestamp),
        SIGNATURE_HEADER: sign(secret, timestamp, raw),
    }
    import httpx

    status_code: int | None = None
    try:
        status_code = post(delivery.url, raw, headers, settings)
    except WebhookRefusedError as exc:
        store.finish_delivery(delivery.id, delivered=False, error=f"refused: {exc}")
        return "failed"
    except httpx.HTTPError as exc:
        error = f"{type(exc).__name__}: {exc}"
    else:
        if 200 <= status_code < 300:
            store.finish_delivery(delivery.id, delivered=True, status_code=status_code)
            return "delivered"
        error = f"HTTP {status_code}" + (" (redirects are not followed)" if 300 <= status_code < 400 else "")
        if status_code < 500 and status_code not in RETRY_STATUS:
            store.finish_delivery(delivery.id, delivered=False, status_code=status_code, error=error)
            return "failed"
    if delivery.attempts >= settings.webhook_max_attempts:
        store.finish_delivery(delivery.id, delivered=False, status_code=status_code, error=error)
        return "failed"
    retry_at = utcnow() + timedelta(seconds=settings.webhook_backoff_s * 2 ** (delivery.attempts - 1))
    store.finish_delivery(delivery.id, delivered=False, status_code=status_code, error=error, retry_at=retry_at)
    return "pending"


#: Longest wait between two polls of the outbox after failures, s.
MAX_BACKOFF_S = 15.0


class WebhookSender:
    """The thread of a worker's main process that sends due deliveries (poll every ``interval_s``)."""

    def __init__(self, settings: Settings, interval_s: float = 0.5) -> None:
        self.settings = settings
        self.interval_s = interval_s
        # Not pooled: pool processes are forked from this process while the thread runs.
        self.store = JobStore(settings.store_url, pooled=False)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._loop, name="tubes-webhooks", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        lease_s = self.settings.webhook_timeout_s + 30.0
        failures = 0
        while not self._stop.is_set():
            try:
                for delivery in self.store.take_deliveries(lease_s=lease_s):
                    outcome = deliver(self.store, self.settings, delivery)
                    log.info("webhook %s of job %s (%s, attempt %d): %s", delivery.id, delivery.job_id,
                             delivery.event, delivery.attempts, outcome)  # fmt: skip
                if failures:
                    log.info("webhooks: the job store answers again")
                failures = 0
            except Exception as exc:
                # Said once, then retried with back-off: a store that is down (or whose schema the API
                # has not created yet) must not flood the worker's log with a traceback twice a second.
                if failures == 0:
                    if is_outage(exc):
                        log.warning("webhooks: job store unavailable (%s); retrying", type(exc).__name__)
                    else:
                        log.exception("webhook delivery failed; retrying with back-off")
                failures += 1
            self._stop.wait(min(MAX_BACKOFF_S, self.interval_s * 2 ** min(failures, 8)))

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=self.settings.webhook_timeout_s + 5)
        self.store.dispose()
