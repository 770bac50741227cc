"""Server-sent events of a job's status: one store read per watched job and interval, per process.

Each API process keeps a :class:`JobWatcher`. The first subscriber to a job starts a poll of the
store every ``TUBES_EVENTS_INTERVAL_S`` (0.25 s) in a thread; every subscriber of that job in this
process shares it, and so do status polls, since each read also refreshes the status cache. With
several API processes each watches for its own subscribers: no broker is needed (the embedded
deployment has none), and a store read per job per interval is cheap beside a hundred polls.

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
    task: asyncio.Task[None] | None = None


class JobWatcher:
    """Polls the store for the jobs that have subscribers in this process and wakes them on a change."""

    def __init__(self, store: JobStore, cache: StatusCache, interval_s: float) -> None:
        self.store = store
        self.cache = cache
        self.interval_s = interval_s
        self._watches: dict[str, _Watch] = {}
        self.reads = 0

    def subscribe(self, job_id: str, first: JobRecord | None = None) -> Subscriber:
        """Join the watch of ``job_id`` (starting it); ``first`` is a record the caller just read."""
        watch = self._watches.get(job_id)
        if watch is None:
            watch = self._watches[job_id] = _Watch(last=first)
            watch.task = asyncio.get_running_loop().create_task(self._poll(job_id, watch))
        elif first is not None and (watch.last is None or first.version > watch.last.version):
            watch.last = first
        sub = Subscriber(job_id)
        watch.subscribers.add(sub)
        if watch.last is not None:
            sub.changed.set()
        return sub

    def unsubscribe(self, sub: Subscriber) -> None:
        watch = self._watches.get(sub.job_id)
        if watch is None:
            return
        watch.subscribers.discard(sub)
        if not watch.subscribers:
            del self._watches[sub.job_id]
            if watch.task is not None:
                watch.task.cancel()

    def latest(self, job_id: str) -> JobRecord | None:
        watch = self._watches.get(job_id)
        return watch.last if watch else None

    async def _poll(self, job_id: str, watch: _Watch) -> None:
        while watch.subscribers:
            read_at = time.monotonic()
            try:
                record = await run_in_threadpool(self.store.get_job, job_id, full=False)
                self.reads += 1
            except Exception as exc:  # an outage: keep the streams open and try again
                if not is_outage(exc):
                    log.exception("event watch of job %s failed", job_id)
                record = None
            if record is not None and (watch.last is None or record.version != watch.last.version
                                       or record.status != watch.last.status):  # fmt: skip
                watch.last = record
                body = JobPublic.from_record(record).model_dump_json().encode()
                self.cache.put(job_id, body, read_at, record.team)
                for sub in watch.subscribers:
                    sub.changed.set()
            if record is not None and record.status in FINAL:
                return  # nothing changes any more; subscribers end on this state
            await asyncio.sleep(max(0.0, self.interval_s - (time.monotonic() - read_at)))

    async def close(self) -> None:
        tasks = [w.task for w in self._watches.values() if w.task is not None]
        self._watches.clear()
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task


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
