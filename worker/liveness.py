"""A worker's main process says it is alive and which job messages it has taken (B1).

A message taken by a worker's consumer sits in the broker's unacknowledged set until the task
ends; if the whole worker dies before a pool process claims the job, Redis hands the message out
again only after its visibility timeout (hours, longer than the longest task). So the main process
records a receipt per message (job id, or job id and part) and a heartbeat of its own instance;
the API's sweeper re-sends a still-queued job whose receiving instance has gone silent for
``TUBES_WORKER_TIMEOUT_S``. A duplicate delivery is harmless: :meth:`app.store.JobStore.claim`
lets one runner win.

Writes happen on a thread of their own, so the consumer never waits for the database (which
may be down: then receipts wait in memory, bounded, and heartbeats resume when it is back). The
engine is not pooled: pool processes are forked from this process while it runs, and must not
inherit a connection.
"""

from __future__ import annotations

import logging
import os
import threading
import time
import uuid
from collections import deque

from app.store import JobStore, is_outage

log = logging.getLogger(__name__)

Receipt = tuple[str, int | None, str]
MAX_PENDING_RECEIPTS = 10_000


class WorkerLiveness:
    """Heartbeat of one worker instance plus its message receipts, written by a daemon thread."""

    def __init__(self, store_url: str, hostname: str, interval_s: float, processes: int | None = None) -> None:
        self.hostname = hostname
        self.processes = processes
        self.instance = f"{hostname}#{uuid.uuid4().hex[:12]}"
        self.interval_s = interval_s
        self.store = JobStore(store_url, pooled=False)
        self._pending: deque[Receipt] = deque(maxlen=MAX_PENDING_RECEIPTS)
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._loop, name="tubes-worker-liveness", daemon=True)
        self._thread.start()

    def received(self, job_id: str, part: int | None = None) -> None:
        """Note that this worker's consumer took the message of ``job_id`` (or of one of its parts)."""
        with self._lock:
            self._pending.append((job_id, part, self.instance))
        self._wake.set()

    def _loop(self) -> None:
        next_beat = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            try:
                if now >= next_beat:
                    self.store.worker_beat(self.instance, self.hostname, os.getpid(), self.processes)
                    next_beat = now + self.interval_s
                with self._lock:
                    batch = list(self._pending)
                    self._pending.clear()
                if batch:
                    try:
                        self.store.record_receipts(batch)
                    except Exception:
                        with self._lock:
                            self._pending.extendleft(reversed(batch))  # keep order; retried next round
                        raise
            except Exception as exc:
                if is_outage(exc):
                    log.warning("worker liveness: job store unavailable (%s)", type(exc).__name__)
                else:
                    log.exception("worker liveness write failed")
                next_beat = now + min(self.interval_s, 1.0)
            self._wake.wait(timeout=max(next_beat - time.monotonic(), 0.05))
            self._wake.clear()

    def stop(self) -> None:
        """Stop beating and drop this instance's row (a warm shutdown handed back what it had not run)."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        try:
            self.store.worker_gone(self.instance)
        except Exception as exc:  # its heartbeat simply goes stale instead
            log.warning("worker liveness: could not deregister %s: %s", self.instance, type(exc).__name__)
        self.store.dispose()
