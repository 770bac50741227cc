"""Teams: keys name a team, jobs belong to the team that submitted them, reads and lists are scoped
to it (another team's job is a 404), an admin key sees all, a keys file rotates keys without a
restart, and a database made before teams opens and keeps its jobs."""

from __future__ import annotations

import os
import time
import uuid
from pathlib import Path
from typing import Any

import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient

from app.config import parse_key_entry
from app.store import _ADDED_COLUMNS, Base, JobStore

RED = {"Authorization": "Bearer red-key-123"}
BLUE = {"Authorization": "Bearer blue-key-456"}
ADMIN = {"Authorization": "Bearer root-key-789"}
BARE = {"Authorization": "Bearer bare-key-000"}
KEYS = ["red:red-key-123", "blue:blue-key-456", "ops:root-key-789:admin", "bare-key-000"]


def submit(client: TestClient, headers: dict[str, str], spec: dict[str, Any]) -> str:
    res = client.post("/api/v1/jobs", json={"kind": "simulate", "spec": spec}, headers=headers)
    assert res.status_code == 202, res.text
    return str(res.json()["id"])


def test_reads_lists_and_cancels_are_scoped_to_the_team(make_client: Any, ce5: dict[str, Any]) -> None:
    client = make_client(api_keys=KEYS, read_requires_key=True)
    red = submit(client, RED, ce5)
    blue = submit(client, BLUE, ce5)
    bare = submit(client, BARE, ce5)
    for _ in range(2):  # the second round is answered from the status cache: it must scope too
        assert client.get(f"/api/v1/jobs/{red}", headers=RED).status_code == 200
        assert client.get(f"/api/v1/jobs/{red}", headers=BLUE).status_code == 404
        assert client.get(f"/api/v1/jobs/{blue}", headers=RED).status_code == 404
        assert client.get(f"/api/v1/jobs/{red}", headers=ADMIN).status_code == 200
        assert client.get(f"/api/v1/jobs/{red}").status_code == 401
    for path in ("/result", "/map.html", "/events"):
        assert client.get(f"/api/v1/jobs/{red}{path}", headers=BLUE).status_code == 404, path
        assert client.get(f"/ogc/jobs/{red}", headers=BLUE).status_code == 404
    assert client.get(f"/api/v1/jobs/{red}/result", headers=RED).status_code == 409  # there, not finished

    def listed(headers: dict[str, str]) -> set[str]:
        return {j["id"] for j in client.get("/api/v1/jobs", headers=headers).json()["data"]}

    assert listed(RED) == {red} and listed(BLUE) == {blue} and listed(BARE) == {bare}
    assert listed(ADMIN) == {red, blue, bare}
    assert {j["jobID"] for j in client.get("/ogc/jobs", headers=RED).json()["jobs"]} == {red}

    assert client.delete(f"/api/v1/jobs/{red}", headers=BLUE).status_code == 404
    assert client.get(f"/api/v1/jobs/{red}", headers=RED).json()["status"] == "queued"
    assert client.delete(f"/api/v1/jobs/{red}", headers=RED).json()["status"] == "cancelled"
    assert client.delete(f"/api/v1/jobs/{blue}", headers=ADMIN).json()["status"] == "cancelled"


def test_open_reads_see_all_but_a_key_sent_is_checked_and_scopes(make_client: Any, ce5: dict[str, Any]) -> None:
    client = make_client(api_keys=KEYS)
    red = submit(client, RED, ce5)
    assert client.get(f"/api/v1/jobs/{red}").status_code == 200  # a public server: anonymous reads
    assert client.get(f"/api/v1/jobs/{red}", headers=BLUE).status_code == 404
    assert client.get(f"/api/v1/jobs/{red}", headers={"Authorization": "Bearer wrong"}).status_code == 401


def test_a_keys_file_is_reread_when_it_changes(make_client: Any, tmp_path: Path, ce5: dict[str, Any]) -> None:
    keys = tmp_path / "keys"
    keys.write_text("# team:key[:admin], one per line\nred:first-red-key\n")
    client = make_client(api_keys=[], api_keys_file=keys)
    assert client.app.state.generated_api_key is None  # type: ignore[attr-defined]
    job = submit(client, {"Authorization": "Bearer first-red-key"}, ce5)
    keys.write_text("red:second-red-key\nblue:blue-key-456\n")
    os.utime(keys, ns=(time.time_ns(), time.time_ns() + 1_000_000))
    time.sleep(1.1)  # the file is looked at no more than once a second
    assert submit(client, {"Authorization": "Bearer second-red-key"}, ce5)
    old = client.post(
        "/api/v1/jobs", json={"kind": "simulate", "spec": ce5}, headers={"Authorization": "Bearer first-red-key"}
    )
    assert old.status_code == 401  # rotated out without a restart
    # The same team under its new key still reads its job; the other team does not.
    assert client.get(f"/api/v1/jobs/{job}", headers={"Authorization": "Bearer second-red-key"}).status_code == 200
    assert client.get(f"/api/v1/jobs/{job}", headers=BLUE).status_code == 404
    keys.write_text("red:second-red-key\nthis line : has : too : many\n")
    time.sleep(1.1)
    # A file that does not parse leaves the keys in force.
    assert client.get(f"/api/v1/jobs/{job}", headers={"Authorization": "Bearer second-red-key"}).status_code == 200


@pytest.mark.parametrize(
    "entry,problem",
    [
        ("a:SECRET1:c:d", "team:key"),
        ("bad team:SECRET2", "team name"),
        ("t:SECRET3:root", "must be 'admin'"),
        ("t:", "empty key"),
    ],
)
def test_bad_key_entries_are_refused_without_echoing_the_key(entry: str, problem: str) -> None:
    with pytest.raises(ValueError, match=problem) as info:
        parse_key_entry(entry)
    assert "SECRET" not in str(info.value)


@pytest.fixture(params=["sqlite", "postgres"])
def old_store_url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    if request.param == "postgres":
        base = str(request.getfixturevalue("pg_url"))
        schema = f"tubes_old_{uuid.uuid4().hex[:8]}"
        engine = sa.create_engine(base)
        with engine.begin() as conn:
            conn.execute(sa.text(f"CREATE SCHEMA {schema}"))
        engine.dispose()
        return base.split("?")[0] + f"?options=-csearch_path%3D{schema}"
    return f"sqlite:///{tmp_path / 'old.sqlite'}"


def test_a_database_made_before_teams_opens_and_keeps_its_jobs(old_store_url: str) -> None:
    # The tables as the first release made them: today's without the columns added since.
    old = sa.MetaData()
    for table in Base.metadata.sorted_tables:
        added = _ADDED_COLUMNS.get(table.name, ())
        if table.name == "tubes_workers":
            continue
        sa.Table(table.name, old, *(c.copy() for c in table.columns if c.name not in added))
    engine = sa.create_engine(old_store_url)
    old.create_all(engine)
    job_id = str(uuid.uuid4())
    with engine.begin() as conn:
        conn.execute(
            old.tables["tubes_jobs"].insert().values(
                id=job_id, kind="simulate", status="queued", stage="queued", progress=0.0, attempts=0,
                spec={"name": "x"}, has_result=False, created_at=sa.func.now(),
            )
        )  # fmt: skip
    engine.dispose()

    store = JobStore(old_store_url)
    store.create_schema()
    store.create_schema()  # idempotent
    columns = {c["name"] for c in sa.inspect(store.engine).get_columns("tubes_jobs")}
    assert set(_ADDED_COLUMNS["tubes_jobs"]) <= columns
    record = store.get_job(job_id)
    assert record is not None and record.team is None and record.spec == {"name": "x"}
    assert [r.id for r in store.list_jobs(team="default")[0]] == [job_id]  # the default team's
    assert store.list_jobs(team="red")[0] == []
    assert store.claim(job_id, "w", stale_after_s=60, max_attempts=3) is not None
    assert store.report_progress(job_id, 0.5, "simulate")
    after = store.get_job(job_id, full=False)
    assert after is not None and after.version >= 2 and after.progress == 0.5
    store.dispose()
