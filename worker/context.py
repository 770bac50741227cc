"""Per-process worker state: settings and the job store, built lazily in each pool process.

SQLAlchemy engines must not cross a fork, so nothing is built in the parent: the first task in a
child builds the context, and ``worker_process_init`` clears anything inherited.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

from app.changes import ChangePublisher, channel_name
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
        # Every status change this worker writes is announced, so the API shows it at once (app.changes).
        notices = ChangePublisher(settings.redis_url, channel_name(settings.queue, settings.store_url))
        store = JobStore(settings.store_url, outage_retry_s=settings.worker_db_retry_s, on_status_change=notices)
        store.create_schema(wait_s=max(settings.worker_db_retry_s, 60.0))
        _context = WorkerContext(settings, store)
    return _context


def reset_context(concurrency: int | None = None) -> None:
    """Forget state inherited from the parent, and share the cores between the pool processes."""
    global _context
    _context = None
    if concurrency:
        # Each pool process already runs on a core; numba threads per process beyond the share
        # would only oversubscribe them: processes x threads = cores.
        _set_numba_threads((os.cpu_count() or 1) // concurrency)


def _set_numba_threads(threads: int) -> int | None:
    """Set this process's numba threads (within numba's pool); returns the previous count, None if refused."""
    try:
        import numba

        before = int(numba.get_num_threads())
        numba.set_num_threads(max(1, min(numba.config.NUMBA_NUM_THREADS, threads)))  # type: ignore[attr-defined]
        return before
    except Exception:  # numba missing or its threading layer refusing: run as is
        return None


@contextmanager
def all_cores() -> Iterator[None]:
    """Let this pool process's numba threads use every core of the machine for a while.

    For the steps of a tube job that no other process shares (the plan's nominal and seed batch,
    the assembly's Monte Carlo check): the job's other parts are done or not yet started, so the
    other pool processes are idle unless another job keeps them busy, and then the cores are
    oversubscribed for those seconds only.
    """
    before = _set_numba_threads(os.cpu_count() or 1)
    try:
        yield
    finally:
        if before is not None:
            _set_numba_threads(before)
