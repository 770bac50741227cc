"""`tubes serve`: the API under uvicorn, plus an embedded Celery worker when no broker is configured.

With no settings at all this is the whole service on one machine: a SQLite job store, a SQLite
broker file (no Redis) and a worker subprocess sharing them. With REDIS_URL set only the API runs
here; workers started anywhere with the same REDIS_URL and DATABASE_URL share the queue.
"""

from __future__ import annotations

import asyncio
import contextlib
import copy
import logging
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from app.config import Settings, ensure_api_keys, get_settings
from app.engine._process import set_parent_death_signal

__all__ = ["EmbeddedWorker", "run", "set_parent_death_signal", "worker_command"]

log = logging.getLogger(__name__)

WORKER_NICENESS = 10
_STATUS_POLL_PATH = re.compile(r"/api/v1/jobs/[^/?]+")


def _is_status_poll(args: object) -> bool:
    """Whether uvicorn's access record arguments are a successful status poll (``GET /api/v1/jobs/{id}``, 2xx)."""
    # uvicorn's access record: (client address, method, path with query, HTTP version, status)
    if isinstance(args, tuple) and len(args) == 5:
        method, path, status = args[1], args[2], args[4]
        if method == "GET" and isinstance(status, int) and 200 <= status < 300:
            return isinstance(path, str) and _STATUS_POLL_PATH.fullmatch(path) is not None
    return False


class QuietStatusPolls(logging.Filter):
    """Leaves successful status polls (``GET /api/v1/jobs/{id}``, 2xx) out of the access log.

    A hundred dashboards polling would be nearly every line of the log, hiding the submissions,
    cancels and errors someone reads it for, and formatting and writing those lines cost about
    40 % of the API's throughput (measured: 11,500 against 20,000 polls/s).
    """

    def filter(self, record: logging.LogRecord) -> bool:
        return not _is_status_poll(record.args)


def uvicorn_log_config(log_status_polls: bool) -> dict[str, Any]:
    """uvicorn's own logging set-up, with :class:`QuietStatusPolls` on its access log unless asked."""
    import uvicorn.config

    config: dict[str, Any] = copy.deepcopy(uvicorn.config.LOGGING_CONFIG)
    if not log_status_polls:
        config.setdefault("filters", {})["quiet_status_polls"] = {"()": QuietStatusPolls}
        config["loggers"]["uvicorn.access"]["filters"] = ["quiet_status_polls"]
    return config


def skip_status_poll_records(logger: logging.Logger) -> None:
    """Drop successful status polls at ``logger.info``, before a record is made for the filter to drop.

    uvicorn calls ``access_logger.info(...)`` for every response; making the LogRecord (the
    caller's frame lookup, the record itself) only for :class:`QuietStatusPolls` to throw it away
    was about 12 % of the API process's time under 100 polling clients (py-spy). The filter stays
    for records that come another way; what is written is the same.
    """
    if getattr(logger, "_tubes_quiet_polls", False):
        return
    info = logger.info

    def quiet_info(msg: object, *args: object, **kwargs: Any) -> None:
        if not _is_status_poll(args):
            info(msg, *args, **kwargs)

    logger.info = quiet_info  # type: ignore[method-assign]
    logger._tubes_quiet_polls = True  # type: ignore[attr-defined]


class CoalescedWrites:
    """A transport whose writes within one turn of the event loop go to the socket as one send.

    uvicorn writes a response's status line and headers when the app starts it and the body
    when it sends it: two ``send`` system calls per status poll, 35 % of the API process's
    samples under 100 polling clients (py-spy; on loopback the kernel delivers to the reader
    inside the sender's call). Held until the loop's next turn they go out together, in the
    same order; nothing is held longer than the callback that wrote it, and a large write is not
    held at all. ``close`` and ``abort`` act on what is pending first; everything else is the
    wrapped transport's.
    """

    __slots__ = ("_loop", "_pending", "_transport")

    def __init__(self, transport: asyncio.Transport) -> None:
        self._transport = transport
        self._pending: list[bytes] = []
        self._loop = asyncio.get_running_loop()

    LARGE = 64 * 1024  # a write this big goes out at once, after what is pending (not copied into a join)

    def write(self, data: bytes) -> None:
        if len(data) >= self.LARGE:
            self.flush()
            self._transport.write(data)
            return
        if not self._pending:
            self._loop.call_soon(self.flush)
        self._pending.append(data)

    def flush(self) -> None:
        if not self._pending:
            return
        data = self._pending[0] if len(self._pending) == 1 else b"".join(self._pending)
        self._pending.clear()
        if not self._transport.is_closing():
            self._transport.write(data)

    def close(self) -> None:
        self.flush()
        self._transport.close()

    def abort(self) -> None:
        self._pending.clear()
        self._transport.abort()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._transport, name)


def http_protocol() -> Any:
    """uvicorn's httptools protocol with :class:`CoalescedWrites` (``"auto"`` when httptools is missing)."""
    try:
        from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol
    except ImportError:
        return "auto"

    class CoalescingHttpToolsProtocol(HttpToolsProtocol):
        def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
            super().connection_made(CoalescedWrites(transport))  # type: ignore[arg-type]

    return CoalescingHttpToolsProtocol


def worker_command(settings: Settings) -> list[str]:
    """The Celery worker command line for this machine."""
    concurrency = settings.worker_concurrency or os.cpu_count() or 1
    return [
        sys.executable, "-m", "celery", "-A", "worker.celery_app", "worker",
        "--pool", "prefork", "--concurrency", str(concurrency), "--queues", settings.queue,
        # The embedded broker has no fanout exchange: remote control, gossip and mingle cannot work.
        "--without-gossip", "--without-mingle", "--without-heartbeat",
        "--loglevel", "INFO",
    ]  # fmt: skip


def _worker_preexec() -> None:
    # uvicorn re-raises SIGTERM after its shutdown, so the server can end without running `finally`.
    # SIGKILL, not SIGTERM: a warm shutdown would wait for a task that may run for hours. The
    # job's heartbeat stops and the next `tubes serve` re-queues it.
    set_parent_death_signal(signal.SIGKILL)
    # The embedded worker shares the machine with the API: batch numerics yield to requests, so
    # that status polls stay fast while a tube is computing (the pool inherits the niceness).
    os.nice(WORKER_NICENESS)


class EmbeddedWorker:
    """A Celery worker subprocess that is restarted if it dies, and stopped with the server."""

    def __init__(self, settings: Settings, log_path: Path | None = None) -> None:
        self.settings = settings
        self.log_path = log_path
        self._proc: subprocess.Popen[bytes] | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _spawn(self) -> subprocess.Popen[bytes]:
        env = {**os.environ, "TUBES_DATA_DIR": str(self.settings.data_dir.resolve())}
        out = self.log_path.open("ab") if self.log_path else None
        try:
            return subprocess.Popen(
                worker_command(self.settings),
                env=env,
                stdout=out,
                stderr=subprocess.STDOUT if out else None,
                preexec_fn=_worker_preexec,
                start_new_session=True,  # its own process group, so that stop() can end the pool too
            )
        finally:
            if out is not None:
                out.close()

    def start(self) -> None:
        self._proc = self._spawn()
        self._thread = threading.Thread(target=self._watch, name="tubes-worker-watch", daemon=True)
        self._thread.start()

    def _watch(self) -> None:
        # A job whose worker died is re-queued by the sweeper; this brings a worker back to run it.
        while not self._stop.wait(2.0):
            if self._proc is not None and self._proc.poll() is not None:
                log.warning("embedded worker exited with %s; restarting it", self._proc.returncode)
                time.sleep(1.0)
                self._proc = self._spawn()

    def stop(self, timeout_s: float = 10.0) -> None:
        """Warm shutdown, then the whole process group: a long task must not hold the server's exit."""
        self._stop.set()
        proc = self._proc
        if proc is None or proc.poll() is not None:
            return
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _prune_embedded_broker(settings: Settings) -> None:
    # kombu's SQLAlchemy transport marks delivered messages invisible instead of deleting them.
    path = settings.data_dir / "broker.sqlite"
    if not path.exists():
        return
    import sqlite3

    try:
        with sqlite3.connect(path, timeout=5) as conn:
            conn.execute("DELETE FROM kombu_message WHERE visible = 0")
    except sqlite3.Error as exc:
        log.warning("could not prune the embedded broker: %s", exc)


def run(host: str, port: int) -> None:
    """Serve the API on host:port (and run an embedded worker when no broker server is configured)."""
    import uvicorn

    from app.api.main import create_app

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    settings, generated = ensure_api_keys(get_settings())
    if generated:
        print(
            "tubes: TUBES_API_KEYS is not set. Writes need this key, valid until the server stops:\n"
            f"tubes: Authorization: Bearer {generated}",
            flush=True,
        )
    worker: EmbeddedWorker | None = None
    if settings.run_embedded_worker:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        _prune_embedded_broker(settings)
        worker = EmbeddedWorker(settings)
        worker.start()
        print(f"tubes: embedded worker started (store and broker in {settings.data_dir.resolve()})", flush=True)
    print(f"tubes: API on http://{host}:{port}/api/v1  (docs: http://{host}:{port}/docs)", flush=True)
    if not settings.log_status_polls:
        skip_status_poll_records(logging.getLogger("uvicorn.access"))
    try:
        uvicorn.run(
            create_app(settings),
            host=host,
            port=port,
            log_level="info",
            log_config=uvicorn_log_config(settings.log_status_polls),
            timeout_graceful_shutdown=10,
            http=http_protocol(),
        )
    finally:
        if worker is not None:
            worker.stop()
