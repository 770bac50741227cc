"""Progress, heartbeat and cancellation for one running job (or one part of a fanned-out job)."""

from __future__ import annotations

import threading
import time
from types import TracebackType

from app.store import JobStore


class JobCancelledError(Exception):
    """The job stopped running under us (cancelled, or failed by another part): stop working."""


class JobMonitor:
    """Heartbeat thread plus throttled progress reports that map the engine's 0..1 into a job share.

    The engine calls :meth:`progress` from its loop; the heartbeat thread keeps the job (or part)
    alive in the store between calls, and notices when the job was cancelled so that the next
    progress call raises :class:`JobCancelledError`.
    """

    def __init__(
        self,
        store: JobStore,
        job_id: str,
        *,
        interval_s: float,
        part: int | None = None,
        base: float = 0.0,
        weight: float = 1.0,
        stage: str | None = None,
        stage_prefix: str = "",
        min_report_s: float = 0.5,
    ) -> None:
        self.store = store
        self.job_id = job_id
        self.interval_s = interval_s
        self.part = part
        self.base = base
        self.weight = weight
        self.fixed_stage = stage
        self.stage_prefix = stage_prefix
        self.min_report_s = min_report_s
        self.cancelled = False
        self._fraction = 0.0
        # The stage written before the engine names one (an assembly's is its prefix: "assembling").
        self._stage = stage or stage_prefix.rstrip(": ") or "running"
        self._last_report = 0.0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> JobMonitor:
        # Beat at once: the claim's heartbeat is already as old as whatever ran since (resolving
        # the job, importing the engine), and the thread's first beat would come an interval later.
        if not self._write(self._fraction, self._stage):
            raise JobCancelledError(self.job_id)
        self._last_report = time.monotonic()
        self._thread = threading.Thread(target=self._beat, name=f"heartbeat-{self.job_id}", daemon=True)
        self._thread.start()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=self.interval_s + 5)

    def _write(self, fraction: float, stage: str) -> bool:
        if self.part is None:
            return self.store.report_progress(self.job_id, self.base + self.weight * fraction, stage)
        return self.store.report_part_progress(
            self.job_id, self.part, fraction, stage, base=self.base, weight=self.weight
        )

    def _beat(self) -> None:
        while not self._stop.wait(self.interval_s):
            try:
                with self._lock:
                    fraction, stage = self._fraction, self._stage
                if not self._write(fraction, stage):
                    self.cancelled = True
                    return
            except Exception:  # a database blip must not kill the computation; the next beat retries
                continue

    def progress(self, fraction: float, stage: str) -> None:
        """The engine's progress callback: ``fraction`` of this piece done, now in ``stage``."""
        self._report(fraction, self.fixed_stage or f"{self.stage_prefix}{stage}")

    def pulse(self, _rows_done: int = 0) -> None:
        """Between two pieces of work (``worker.pacing``): the heartbeat if due, and stop if cancelled."""
        with self._lock:
            fraction, stage = self._fraction, self._stage
        self._report(fraction, stage)

    def _report(self, fraction: float, stage: str) -> None:
        if self.cancelled:
            raise JobCancelledError(self.job_id)
        now = time.monotonic()
        with self._lock:
            changed = stage != self._stage
            self._fraction = max(self._fraction, min(max(float(fraction), 0.0), 1.0))
            self._stage = stage
            due = changed or fraction >= 1.0 or now - self._last_report >= self.min_report_s
            if due:
                self._last_report = now
        if due and not self._write(self._fraction, stage):
            self.cancelled = True
            raise JobCancelledError(self.job_id)
