"""Job status notices over Redis pub/sub: "job X changed status", so that the API reads it now.

The job store stays the record. A notice carries only the job id and is a hint: the API's watcher
(:class:`app.api.events.JobWatcher`) reads the store at once instead of at its next interval, so
a poll or an event stream sees a job finish (or start, fail, be cancelled) within milliseconds, not
up to ``events_interval_s`` later. A lost notice (no API listening, Redis restarting) costs only
that interval; a failed publish never fails the store's write. Without Redis (the embedded broker)
there are no notices and the interval alone applies.

The channel is named after the queue and a digest of the store URL: Redis pub/sub ignores the
database number, and two deployments sharing a Redis server must not wake each other (harmless,
but wasted reads).
"""

from __future__ import annotations

import asyncio
import hashlib
import logging
import threading
from collections.abc import AsyncIterator
from typing import Any

log = logging.getLogger(__name__)

RECONNECT_S = (0.5, 1.0, 2.0, 5.0)
"""Waits between the listener's attempts to reach Redis again (the last one repeats)."""


def channel_name(queue: str, store_url: str) -> str:
    """The pub/sub channel of one deployment's job changes."""
    digest = hashlib.sha256(store_url.encode()).hexdigest()[:12]
    return f"tubes:{queue}:job-changes:{digest}"


class ChangePublisher:
    """Publishes job ids on the deployment's channel; a no-op without a Redis URL.

    Thread-safe (the worker's job monitor and the task share it) and lazy: the connection is opened
    on the first publish, in the process that publishes (never across a fork).
    """

    def __init__(self, redis_url: str | None, channel: str) -> None:
        self.redis_url = redis_url
        self.channel = channel
        self._client: Any = None
        self._lock = threading.Lock()
        self._warned = False

    def __call__(self, job_id: str) -> None:
        if not self.redis_url:
            return
        try:
            with self._lock:
                if self._client is None:
                    import redis

                    self._client = redis.Redis.from_url(self.redis_url, socket_timeout=1.0, socket_connect_timeout=1.0)
                client = self._client
            client.publish(self.channel, job_id)
        except Exception as exc:  # a hint only: the store's write has happened, the interval will show it
            if not self._warned:
                log.warning("job change notice not sent (%s: %s); the API sees changes at its interval",
                            type(exc).__name__, exc)  # fmt: skip
                self._warned = True
            with self._lock:
                self._client = None


async def listen(redis_url: str, channel: str) -> AsyncIterator[str]:
    """Job ids published on ``channel``, for ever: reconnects (with back-off) after Redis is lost."""
    import redis.asyncio as aioredis

    attempt = 0
    while True:
        client = aioredis.Redis.from_url(redis_url, socket_connect_timeout=2.0)
        pubsub = client.pubsub(ignore_subscribe_messages=True)
        try:
            await pubsub.subscribe(channel)
            attempt = 0
            async for message in pubsub.listen():
                data = message.get("data")
                if isinstance(data, bytes):
                    yield data.decode(errors="replace")
        except asyncio.CancelledError:
            raise
        except Exception as exc:
            log.info("job change notices interrupted (%s); listening again", type(exc).__name__)
        finally:
            try:
                await pubsub.aclose()
                await client.aclose()
            except Exception:  # closing a dead connection may fail again
                pass
        await asyncio.sleep(RECONNECT_S[min(attempt, len(RECONNECT_S) - 1)])
        attempt += 1
