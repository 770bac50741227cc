"""Settings come from the environment, by a function; importing the modules reads nothing."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from app.config import ensure_api_keys, get_settings


def test_environment_names(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("DATABASE_URL", "postgresql+psycopg://u@h/db")
    monkeypatch.setenv("REDIS_URL", "redis://h:6379/2")
    monkeypatch.setenv("TUBES_API_KEYS", " one, two ,,three")
    monkeypatch.setenv("TUBES_CORS_ORIGINS", "https://a.org,https://b.org")
    monkeypatch.setenv("TUBES_MAX_BUDGET", "1234")
    monkeypatch.setenv("TUBES_READ_REQUIRES_KEY", "true")
    s = get_settings()
    assert s.store_url == "postgresql+psycopg://u@h/db"
    assert s.broker_url == s.result_backend == "redis://h:6379/2"
    assert s.api_keys == ["one", "two", "three"]
    assert s.cors_origins == ["https://a.org", "https://b.org"]
    assert s.max_budget == 1234 and s.read_requires_key
    assert not s.embedded and not s.run_embedded_worker


def test_defaults_need_no_server(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    for name in ("DATABASE_URL", "REDIS_URL", "TUBES_API_KEYS"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.chdir(tmp_path)
    s = get_settings()
    assert s.embedded and s.run_embedded_worker
    assert s.store_url == f"sqlite:///{tmp_path / 'var' / 'tubes.sqlite'}"
    assert s.broker_url.startswith("sqlite:///") and s.result_backend.startswith("db+sqlite:///")
    keyed, key = ensure_api_keys(s)
    assert key is not None and keyed.api_keys == [key]
    assert ensure_api_keys(keyed) == (keyed, None)


def test_bad_settings_are_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TUBES_MAX_BUDGET", "0")
    with pytest.raises(ValueError, match="max_budget"):
        get_settings()


def test_importing_the_service_reads_no_settings(tmp_path: Path) -> None:
    # A broken environment only fails when settings are built, never at import.
    code = "import app.config, app.store, app.jobs, app.server, app.api.main, worker.celery_app, worker.tasks"
    res = subprocess.run(
        [sys.executable, "-c", code],
        env={"TUBES_MAX_BUDGET": "not-a-number", "PATH": "/usr/bin:/bin"},
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr
    assert not (tmp_path / "var").exists()


def test_the_access_log_leaves_out_successful_status_polls_unless_asked() -> None:
    import logging
    import logging.config

    from app.server import uvicorn_log_config

    def record(method: str, path: str, status: int) -> logging.LogRecord:
        # The shape of uvicorn's access record (httptools_impl: client, method, path, version, status).
        return logging.LogRecord(
            "uvicorn.access", logging.INFO, __file__, 1, '%s - "%s %s HTTP/%s" %d',
            ("127.0.0.1:5000", method, path, "1.1", status), None,
        )  # fmt: skip

    cases = [
        (record("GET", "/api/v1/jobs/abc", 200), False),
        (record("GET", "/api/v1/jobs/abc", 404), True),
        (record("GET", "/api/v1/jobs/abc/result", 200), True),
        (record("GET", "/api/v1/jobs", 200), True),
        (record("POST", "/api/v1/jobs", 202), True),
        (record("DELETE", "/api/v1/jobs/abc", 200), True),
    ]
    logger = logging.getLogger("uvicorn.access")
    try:
        logging.config.dictConfig(uvicorn_log_config(log_status_polls=False))
        assert [logger.filter(r) for r, _ in cases] == [kept for _, kept in cases]
        logger.filters.clear()  # dictConfig adds filters, never removes them (one call per server)
        logging.config.dictConfig(uvicorn_log_config(log_status_polls=True))
        assert all(logger.filter(r) for r, _ in cases)
    finally:
        logger.filters.clear()


def test_status_poll_access_records_are_dropped_before_they_are_made() -> None:
    import logging

    from app.server import skip_status_poll_records

    logger = logging.getLogger("tests.access.quiet")
    seen: list[str] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            seen.append(record.getMessage())

    logger.addHandler(Keep())
    logger.setLevel(logging.INFO)
    logger.propagate = False
    made = 0
    real_make = logger.makeRecord

    def counting_make(*args: object, **kwargs: object) -> logging.LogRecord:
        nonlocal made
        made += 1
        return real_make(*args, **kwargs)  # type: ignore[arg-type]

    logger.makeRecord = counting_make  # type: ignore[method-assign]
    skip_status_poll_records(logger)
    skip_status_poll_records(logger)  # idempotent: one wrapper
    fmt = '%s - "%s %s HTTP/%s" %d'
    logger.info(fmt, "127.0.0.1:5000", "GET", "/api/v1/jobs/abc", "1.1", 200)
    logger.info(fmt, "127.0.0.1:5000", "GET", "/api/v1/jobs/abc", "1.1", 404)
    logger.info(fmt, "127.0.0.1:5000", "POST", "/api/v1/jobs", "1.1", 202)
    logger.info("plain %s", "line")
    assert seen == [
        '127.0.0.1:5000 - "GET /api/v1/jobs/abc HTTP/1.1" 404',
        '127.0.0.1:5000 - "POST /api/v1/jobs HTTP/1.1" 202',
        "plain line",
    ]
    assert made == 3  # no record for the successful poll


def test_writes_of_one_loop_turn_reach_the_socket_as_one_send() -> None:
    import asyncio

    from app.server import CoalescedWrites, http_protocol

    class Transport:
        def __init__(self) -> None:
            self.sent: list[bytes] = []
            self.closed = self.aborted = False

        def write(self, data: bytes) -> None:
            self.sent.append(data)

        def is_closing(self) -> bool:
            return self.closed

        def close(self) -> None:
            self.closed = True

        def abort(self) -> None:
            self.aborted = True

        def get_extra_info(self, name: str) -> str:
            return f"info:{name}"

    async def main() -> None:
        raw = Transport()
        out = CoalescedWrites(raw)  # type: ignore[arg-type]
        out.write(b"HTTP/1.1 200 OK\r\n\r\n")
        out.write(b"{}")
        assert raw.sent == []  # held until the loop's next turn
        await asyncio.sleep(0)
        assert raw.sent == [b"HTTP/1.1 200 OK\r\n\r\n{}"]
        out.write(b"last")
        out.close()  # what is pending goes out first
        assert raw.sent[-1] == b"last" and raw.closed
        assert out.get_extra_info("peername") == "info:peername"  # the rest is the transport's
        big = Transport()
        streamed = CoalescedWrites(big)  # type: ignore[arg-type]
        streamed.write(b"head")
        streamed.write(b"x" * CoalescedWrites.LARGE)
        assert big.sent == [b"head", b"x" * CoalescedWrites.LARGE]  # at once, in order, not joined
        other = Transport()
        dropped = CoalescedWrites(other)  # type: ignore[arg-type]
        dropped.write(b"never")
        dropped.abort()
        await asyncio.sleep(0)
        assert other.sent == [] and other.aborted

    asyncio.run(main())
    assert http_protocol().__name__ == "CoalescingHttpToolsProtocol"
