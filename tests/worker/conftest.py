"""Fixtures of the worker tests: real Redis, real PostgreSQL, stacks of real processes (see service_stack)."""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from service_stack import PG_URL, REDIS_URL, Stack


@pytest.fixture(scope="session")
def redis_url() -> Iterator[str]:
    import redis

    client = redis.Redis.from_url(REDIS_URL, socket_connect_timeout=2)
    try:
        client.ping()
    except redis.RedisError as exc:
        pytest.skip(f"no Redis at {REDIS_URL}: {exc}")
    yield REDIS_URL
    if "TUBES_TEST_REDIS_URL" not in os.environ:
        # Database 15 is this suite's own: drop what killed workers left unacknowledged, chord
        # counters and results, so that nothing is redelivered into a later run.
        client.flushdb()
    client.close()


@pytest.fixture(scope="session")
def pg_url() -> Iterator[str]:
    """The PostgreSQL `test` database, in a schema of its own that is dropped afterwards."""
    import sqlalchemy as sa

    schema = f"tubes_test_{uuid.uuid4().hex[:10]}"
    admin = sa.create_engine(PG_URL)
    try:
        with admin.begin() as conn:
            conn.execute(sa.text(f"CREATE SCHEMA {schema}"))
    except sa.exc.OperationalError as exc:
        pytest.skip(f"no PostgreSQL at {PG_URL}: {exc}")
    sep = "&" if "?" in PG_URL else "?"
    yield f"{PG_URL}{sep}options=-csearch_path%3D{schema}"
    with admin.begin() as conn:
        conn.execute(sa.text(f"DROP SCHEMA {schema} CASCADE"))
    admin.dispose()


@pytest.fixture()
def make_stack(tmp_path: Path) -> Iterator[Callable[..., Stack]]:
    """Factory of stacks; every process started is stopped at the end of the test."""
    stacks: list[Stack] = []

    def make(store_url: str | None = None, redis_url: str | None = None, **extra_env: str) -> Stack:
        name = uuid.uuid4().hex[:8]
        workdir = tmp_path / name
        workdir.mkdir()
        stack = Stack(
            name=name,
            workdir=workdir,
            store_url=store_url or f"sqlite:///{workdir / 'tubes.sqlite'}",
            redis_url=redis_url,
            extra_env=extra_env,
        )
        stacks.append(stack)
        return stack

    yield make
    for stack in stacks:
        stack.stop()


@pytest.fixture(scope="session")
def ce5() -> dict[str, Any]:
    from app.engine import load_case

    return load_case("ce5").to_dict()
