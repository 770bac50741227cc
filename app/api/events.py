"""Server-sent events of a job's status, and the refresh that keeps polled jobs' status fresh.

Each API process keeps a :class:`JobWatcher`: every ``TUBES_EVENTS_INTERVAL_S`` (0.25 s) it reads,
in one query in a thread, the jobs that have subscribers in this process and the active jobs
polled lately, and puts their answers in the status cache. Every subscriber of a job in this
process shares that read, and so do status polls. With several API processes each watches for its
own subscribers: no broker is needed (the embedded deployment has none), and a few queries a
second are cheap beside a hundred polls. With Redis, the workers also announce every status change
(:mod:`app.changes`) and the watcher reads at once on a notice: a job's start and end reach polls
and streams within milliseconds instead of up to an interval later.

An event goes out when the job's ``version`` moves (a change a client can see: status, stage,
progress), with that version as its id. A subscriber who falls behind is sent the newest state,
not a backlog: the stream is a state, and its states are snapshots. ``Last-Event-ID`` resumes:
a state the client already has is not sent again, and a job that had finished then answers 204,
which tells an EventSource to stop reconnecting.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import AsyncIterator
from dataclasses import dataclass, field

from fastapi.concurrency import run_in_threadpool

from app.api.status_cache import StatusCache
from app.schemas.jobs import JobPublic
from app.store import FINAL, JobRecord, JobStore, is_outage

log = logging.getLogger(__name__)


@dataclass(eq=False)
class Subscriber:
    job_id: str
    changed: asyncio.Event = field(default_factory=asyncio.Event)


@dataclass(eq=False)
class _Watch:
    subscribers: set[Subscriber] = field(default_factory=set)
    last: JobRecord | None = None


class JobWatcher:
    """Keeps this process's view of active jobs fresh: one batched store read per interval.

    It reads, in one query, every job that has event subscribers here and every active job whose
    status was polled lately (the status cache's hot entries), puts each answer in the status
    cache, and wakes the subscribers of a job whose version moved. A hundred dashboards polling a
    hundred jobs then cost a few queries a second, not four hundred requests through the app.
    """

    def __init__(
        self,
        store: JobStore,
        cache: StatusCache,
        interval_s: float,
        hot_idle_s: float = 10.0,
        notices: tuple[str, str] | None = None,
    ) -> None:
        """``notices``: (Redis URL, channel) of the workers' status-change notices; None for none."""
        self.store = store
        self.cache = cache
        self.interval_s = interval_s
        self.hot_idle_s = hot_idle_s
        self._watches: dict[str, _Watch] = {}
        self._task: asyncio.Task[None] | None = None
        self._notices = notices
        self._listener: asyncio.Task[None] | None = None
        self._wake = asyncio.Event()
        self.reads = 0

    def start(self) -> None:
        """Start the refresh loop on the running event loop (idempotent)."""
        if self._task is None:
            self._task = asyncio.get_running_loop().create_task(self._run())
        if self._listener is None and self._notices is not None:
            self._listener = asyncio.get_running_loop().create_task(self._listen(*self._notices))

    async def _listen(self, redis_url: str, channel: str) -> None:
        from app.changes import listen

        async for job_id in listen(redis_url, channel):
            # Only a job someone here follows is worth a read; the round reads all of them at once.
            if job_id in self._watches or self.cache.is_hot(job_id, self.hot_idle_s):
                self._wake.set()

    def subscribe(self, job_id: str, first: JobRecord | None = None) -> Subscriber:
        """Join the watch of ``job_id``; ``first`` is a record the caller just read."""
        self.start()
        watch = self._watches.setdefault(job_id, _Watch())
        if first is not None and (watch.last is None or first.version > watch.last.version):
            watch.last = first
        sub = Subscriber(job_id)
        watch.subscribers.add(sub)
        if watch.last is not None:
            sub.changed.set()
        self._wake.set()
        return sub

    def unsubscribe(self, sub: Subscriber) -> None:
        watch = self._watches.get(sub.job_id)
        if watch is None:
            return
        watch.subscribers.discard(sub)
        if not watch.subscribers:
            del self._watches[sub.job_id]

    def latest(self, job_id: str) -> JobRecord | None:
        watch = self._watches.get(job_id)
        return watch.last if watch else None

    async def _run(self) -> None:
        while True:
            started = time.monotonic()
            try:
                await self.refresh()
            except Exception as exc:  # an outage: keep the streams open and try again
                if not is_outage(exc):
                    log.exception("status refresh failed")
            self._wake.clear()
            left_s = self.interval_s - (time.monotonic() - started)
            if left_s > 0:
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self._wake.wait(), timeout=left_s)

    async def refresh(self) -> None:
        """One round: read the watched and hot jobs, refresh the cache, wake who has news."""
        watched = [job_id for job_id, w in self._watches.items() if w.last is None or w.last.status not in FINAL]
        ids = list(dict.fromkeys([*watched, *self.cache.hot(self.hot_idle_s)]))
        if not ids:
            return
        read_at = time.monotonic()
        answers = await run_in_threadpool(self._read, ids)
        self.reads += 1
        for record, body in answers:
            self.cache.put(record.id, body, read_at, record.team, final=record.status in FINAL, watched=True)
            watch = self._watches.get(record.id)
            if watch is not None and (
                watch.last is None or record.version != watch.last.version or record.status != watch.last.status
            ):
                watch.last = record
                for sub in watch.subscribers:
                    sub.changed.set()

    def _read(self, ids: list[str]) -> list[tuple[JobRecord, bytes]]:
        # Serialized here, in the thread, with the read: a hundred answers built on the event loop
        # every interval held up every poll arriving meanwhile.
        return [(r, JobPublic.from_record(r).model_dump_json().encode()) for r in self.store.get_jobs(ids)]

    async def close(self) -> None:
        self._watches.clear()
        for task in (self._task, self._listener):
            if task is not None:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await task
        self._task = self._listener = None


def format_event(record: JobRecord) -> str:
    """One SSE message: ``id`` = the job's version, ``event`` = status or final, ``data`` = JobPublic JSON."""
    kind = "final" if record.status in FINAL else "status"
    data = JobPublic.from_record(record).model_dump_json()
    return f"id: {record.version}\nevent: {kind}\ndata: {data}\n\n"


async def event_stream(
    watcher: JobWatcher, first: JobRecord, last_event_id: int | None, keepalive_s: float
) -> AsyncIterator[str]:
    """The stream of one subscriber: its states as they change, keep-alive comments, then the end."""
    sub = watcher.subscribe(first.id, first)
    sent = last_event_id
    try:
        yield "retry: 3000\n\n"
        while True:
            try:
                await asyncio.wait_for(sub.changed.wait(), timeout=keepalive_s)
            except TimeoutError:
                yield ": keep-alive\n\n"
                continue
            sub.changed.clear()
            record = watcher.latest(first.id)
            if record is None:
                continue
            if sent is None or record.version > sent:
                yield format_event(record)
                sent = record.version
            if record.status in FINAL:
                return
    finally:
        watcher.unsubscribe(sub)
