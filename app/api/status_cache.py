"""A micro-cache for the status poll, ``GET /api/v1/jobs/{id}``.

A recovery dashboard polls the status of a few jobs, and a hundred of them polling back to back
make this one route most of the API's traffic. Its answer changes when a worker reports progress
(every second or so), so holding the serialized answer for a fraction of a second costs no
information but turns nearly every poll into a dictionary lookup: the same trade as a reverse
proxy's micro-cache (nginx ``proxy_cache_valid 200 1s``), inside the process.

The route stays the source of truth: it reads the store, answers, and puts its answer here. The
middleware serves only cached entries (see :class:`StatusCache` for when a stale one is served)
and passes everything else (unknown ids, a missing or wrong
key when reads need one, other methods and paths) to the app unchanged, so errors keep one
format. Writes made through this process (DELETE) drop their entry at once; a change made
elsewhere (a worker, another API process) is visible after at most ``ttl_s``.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Awaitable, Callable, MutableMapping
from dataclasses import dataclass
from typing import Any

from app.api.keys import KeyRing
from app.store import DEFAULT_TEAM

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

JSON_HEADERS = [(b"content-type", b"application/json")]
CONSULTED = "tubes.status_cache"  # scope key: this request's answer from the cache (bytes or None)


@dataclass
class _Entry:
    body: bytes | None  # None: dropped by a write (reads started before ``read_at`` are refused)
    read_at: float  # time.monotonic() when the store read that produced ``body`` started
    team: str | None = None  # the job's team: a hit is served only to a reader who sees it
    final: bool = False  # a finished job's answer never changes: served until evicted
    used_at: float = 0.0  # last hit: the refresher keeps recently polled active jobs fresh
    refreshing_since: float | None = None
    watched: bool = False  # put by the watcher's batched refresh, which renews it every interval


def _hot(e: _Entry, since: float) -> bool:
    """An active job's answer served at or after ``since`` (monotonic seconds)."""
    return e.body is not None and not e.final and e.used_at >= since


class StatusCache:
    """Serialized job status bodies by job id, each fresh for ``ttl_s`` seconds (0 disables it).

    Stale-while-revalidate: when an entry expires, the next poll goes to the store (in a thread,
    off the event loop) while the polls arriving meanwhile still get the last answer, so a slow
    read never stalls the loop and a hundred clients never start a hundred reads. A refresh that
    has not come back after ``max_refresh_s`` lets another poll try. Bounded (least recently
    stored entries go first), so a client walking many ids cannot grow it. Used from the event
    loop only, hence no lock.
    """

    def __init__(self, ttl_s: float, max_entries: int = 4096, max_refresh_s: float = 2.0) -> None:
        self.ttl_s = ttl_s
        self.max_entries = max_entries
        self.max_refresh_s = max_refresh_s
        self._entries: OrderedDict[str, _Entry] = OrderedDict()
        self.hits = 0
        self.stale_hits = 0

    @property
    def enabled(self) -> bool:
        return self.ttl_s > 0

    def get(self, job_id: str, team: str | None = None, *, any_team: bool = True) -> bytes | None:
        """The body to answer with, or None: then the caller must read the store and :meth:`put`.

        Unless ``any_team``, only an entry of ``team`` is served (the route answers the others).
        """
        entry = self._entries.get(job_id)
        if entry is None or entry.body is None:
            return None
        if not any_team and (entry.team or DEFAULT_TEAM) != team:
            return None
        now = time.monotonic()
        entry.used_at = now
        if entry.final or now < entry.read_at + self.ttl_s:
            self.hits += 1
            return entry.body
        if entry.watched and now < entry.read_at + self.max_refresh_s:
            # The watcher's next batched read renews it (it is merely late: a busy machine): a read
            # of our own per job would turn a hundred polled jobs into a hundred requests
            # through the app every interval, the per-job p99.
            self.stale_hits += 1
            return entry.body
        if entry.refreshing_since is not None and now < entry.refreshing_since + self.max_refresh_s:
            self.stale_hits += 1
            return entry.body
        entry.refreshing_since = now  # this caller refreshes it
        return None

    def put(
        self,
        job_id: str,
        body: bytes,
        read_at: float,
        team: str | None = None,
        final: bool = False,
        *,
        watched: bool = False,
    ) -> None:
        """Store a body read at ``read_at`` (``final``: of a finished job; ``watched``: by the watcher's
        refresh); an older read never replaces a newer one."""
        if not self.enabled:
            return
        entry = self._entries.get(job_id)
        if entry is not None and entry.read_at > read_at:
            return
        used_at = entry.used_at if entry is not None else time.monotonic()
        self._store(job_id, _Entry(body, read_at, team, final, used_at, watched=watched))

    def hot(self, idle_s: float) -> list[str]:
        """Active jobs whose answer was served within ``idle_s``: worth refreshing ahead of the next poll."""
        since = time.monotonic() - idle_s
        return [job_id for job_id, e in self._entries.items() if _hot(e, since)]

    def is_hot(self, job_id: str, idle_s: float) -> bool:
        """Whether ``job_id`` is one of :meth:`hot` (without listing them all)."""
        e = self._entries.get(job_id)
        return e is not None and _hot(e, time.monotonic() - idle_s)

    def invalidate(self, job_id: str) -> None:
        """Drop the job's answer after a write: the next poll reads the store, and a read that
        started before now (a poll racing the write) cannot put the old answer back."""
        self._store(job_id, _Entry(None, time.monotonic()))

    def _store(self, job_id: str, entry: _Entry) -> None:
        self._entries[job_id] = entry
        self._entries.move_to_end(job_id)
        while len(self._entries) > self.max_entries:
            self._entries.popitem(last=False)

    def __len__(self) -> int:
        return len(self._entries)


class StatusHits:
    """Which requests a :class:`StatusCache` hit answers: ``GET {prefix}{id}``, no query, and a key
    (required with ``read_requires_key``) that the ``keyring`` accepts and whose team sees the job.

    Everything else is for the app, so a 401, a 404 or another team's job keeps one format.
    """

    def __init__(self, cache: StatusCache, *, prefix: str, read_requires_key: bool, keyring: KeyRing) -> None:
        self.cache = cache
        self.prefix = prefix
        self.read_requires_key = read_requires_key
        self.keyring = keyring

    def hit(self, scope: Scope, *, decline_cross_origin: bool = False) -> bytes | None:
        """The cached body to answer ``scope`` with, or None. ``decline_cross_origin``: None for a
        request with an ``Origin`` header (the caller is outside CORS, which must answer those).

        The cache is asked once per request: a second look (the middleware after the app's fast
        path) gets the first answer, since a miss has made this request the entry's refresher.
        """
        if CONSULTED in scope:
            return scope[CONSULTED]
        if scope["type"] != "http" or not self.cache.enabled or scope["method"] != "GET" or scope.get("query_string"):
            return None
        path: str = scope["path"]
        if not path.startswith(self.prefix):
            return None
        job_id = path[len(self.prefix) :]
        if not job_id or "/" in job_id:
            return None
        header = None
        for name, value in scope["headers"]:
            if name == b"authorization":
                header = value
            elif name == b"origin" and decline_cross_origin:
                return None
        if header is None:
            if self.read_requires_key:
                return None
            body = scope[CONSULTED] = self.cache.get(job_id)
            return body
        scheme, _, token = header.decode("latin-1").partition(" ")
        if scheme.lower() != "bearer" or not token.strip():
            return None
        principal = self.keyring.lookup(token.strip())
        if principal is None:
            return None
        body = scope[CONSULTED] = self.cache.get(job_id, principal.team, any_team=principal.admin)
        return body


async def send_body(send: Send, body: bytes) -> None:
    """A cached answer: 200, JSON, the stored bytes (what the route sent when it stored them)."""
    headers = [*JSON_HEADERS, (b"content-length", str(len(body)).encode())]
    await send({"type": "http.response.start", "status": 200, "headers": headers})
    await send({"type": "http.response.body", "body": body})


class StatusCacheMiddleware:
    """Answers a :class:`StatusHits` hit from memory; anything else goes to ``app``.

    In the middleware stack (inside CORS, so cached answers carry the CORS headers); the app's
    ``__call__`` (app.api.main.TubesAPI) answers the same hits before the stack when no CORS
    header is needed.
    """

    def __init__(self, app: ASGIApp, *, hits: StatusHits) -> None:
        self.app = app
        self.hits = hits

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        body = self.hits.hit(scope)
        if body is None:
            await self.app(scope, receive, send)
            return
        await send_body(send, body)
