"""Per-process worker state: settings and the job store, built lazily in each pool process.

SQLAlchemy engines must not cross a fork, so nothing is built in the parent: the first task in a
child builds the context, and ``worker_process_init`` clears anything inherited.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from app.config import Settings, get_settings
from app.store import JobStore


@dataclass(frozen=True)
class WorkerContext:
    settings: Settings
    store: JobStore


_context: WorkerContext | None = None


def context() -> WorkerContext:
    """The context of this process (built on first use)."""
    global _context
    if _context is None:
        settings = get_settings()
        # Patient: a database outage makes the worker's calls wait (with back-off) instead of
        # failing the claim or losing a result; the task is handed back after that (B2).
        store = JobStore(settings.store_url, outage_retry_s=settings.worker_db_retry_s)
        store.create_schema(wait_s=max(settings.worker_db_retry_s, 60.0))
        _context = WorkerContext(settings, store)
    return _context


def reset_context(concurrency: int | None = None) -> None:
    """Forget state inherited from the parent, and share the cores between the pool processes."""
    global _context
    _context = None
    if concurrency:
        try:
            import numba

            # Each pool process already runs on a core; numba threads per process beyond the share
            # would only oversubscribe them.
            numba.set_num_threads(max(1, min(numba.config.NUMBA_NUM_THREADS, (os.cpu_count() or 1) // concurrency)))  # type: ignore[attr-defined]
        except Exception:  # numba missing or its threading layer refusing: run as is
            pass
