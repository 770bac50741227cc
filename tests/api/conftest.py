"""Fixtures of the API tests: the real app on a real store (SQLite file or PostgreSQL) and a real broker.

The in-process tests use the embedded broker (a SQLite file in a temp dir): every accepted job is
really published, nothing is mocked, and no worker consumes it, so accepted jobs stay queued.
"""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from api_support import API_KEY, PG_URL
from fastapi import FastAPI
from fastapi.testclient import TestClient

from app.config import Settings, get_settings


@pytest.fixture(scope="session")
def ce5() -> dict[str, Any]:
    from app.engine import load_case

    return load_case("ce5").to_dict()


@pytest.fixture()
def make_settings(tmp_path: Path) -> Callable[..., Settings]:
    def make(**overrides: Any) -> Settings:
        values: dict[str, Any] = {
            "data_dir": tmp_path / "var",
            "database_url": f"sqlite:///{tmp_path / 'tubes.sqlite'}",
            "redis_url": None,
            "api_keys": [API_KEY],
            "sweep_interval_s": 0,
            **overrides,
        }
        return get_settings(**values)

    return make


@pytest.fixture()
def make_client(make_settings: Callable[..., Settings]) -> Iterator[Callable[..., TestClient]]:
    """Factory of TestClients around `create_app(settings)`, lifespan included."""
    from app.api.main import create_app

    clients: list[TestClient] = []

    def make(**overrides: Any) -> TestClient:
        app: FastAPI = create_app(make_settings(**overrides))
        client = TestClient(app, raise_server_exceptions=False)
        client.__enter__()
        clients.append(client)
        return client

    yield make
    for client in clients:
        client.__exit__(None, None, None)


@pytest.fixture()
def client(make_client: Callable[..., TestClient]) -> TestClient:
    return make_client()


@pytest.fixture(scope="session")
def pg_url() -> Iterator[str]:
    """The PostgreSQL `test` database, in a schema of its own that is dropped afterwards."""
    import sqlalchemy as sa

    schema = f"tubes_api_{uuid.uuid4().hex[:10]}"
    admin = sa.create_engine(PG_URL)
    try:
        with admin.begin() as conn:
            conn.execute(sa.text(f"CREATE SCHEMA {schema}"))
    except sa.exc.OperationalError as exc:
        pytest.skip(f"no PostgreSQL at {PG_URL}: {exc}")
    yield f"{PG_URL}?options=-csearch_path%3D{schema}"
    with admin.begin() as conn:
        conn.execute(sa.text(f"DROP SCHEMA {schema} CASCADE"))
    admin.dispose()
