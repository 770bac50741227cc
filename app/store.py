"""The durable job store: the database row of a job is the source of truth for its state.

SQLAlchemy 2; a SQLite file by default, PostgreSQL (or anything SQLAlchemy speaks) by URL. Every state
change is one conditional UPDATE (compare-and-set on the status), so API threads, worker processes on
several machines and the sweeper can race without a lock service: whoever loses the race sees
``rowcount == 0`` and backs off.
"""

from __future__ import annotations

import functools
import logging
import re
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from typing import Any

from sqlalchemy import (
    JSON,
    DateTime,
    Dialect,
    Float,
    ForeignKey,
    Integer,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
    bindparam,
    case,
    create_engine,
    delete,
    event,
    func,
    select,
    text,
    update,
)
from sqlalchemy.engine import Engine
from sqlalchemy.exc import (
    DBAPIError,
    DisconnectionError,
    IntegrityError,
    InterfaceError,
    OperationalError,
    ProgrammingError,
)
from sqlalchemy.exc import TimeoutError as PoolTimeoutError
from sqlalchemy.orm import DeclarativeBase, Mapped, Session, mapped_column, sessionmaker
from sqlalchemy.pool import NullPool

log = logging.getLogger(__name__)

ACTIVE = ("queued", "running")
FINAL = ("succeeded", "failed", "cancelled")
DEFAULT_TEAM = "default"
"""The team of bare API keys, and of jobs stored before jobs had teams."""

_JOB_ID = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")


def is_job_id(value: str) -> bool:
    """Whether ``value`` has the shape of the ids this service hands out (a lower-case UUID)."""
    return _JOB_ID.fullmatch(value) is not None


def is_outage(exc: BaseException) -> bool:
    """Whether a store error means the database is unreachable or busy (worth retrying), not a bug."""
    if isinstance(exc, OperationalError | InterfaceError | DisconnectionError | PoolTimeoutError):
        return True
    return isinstance(exc, DBAPIError) and bool(exc.connection_invalidated)


def utcnow() -> datetime:
    return datetime.now(UTC)


class UTCDateTime(TypeDecorator[datetime]):
    """Timezone-aware UTC datetimes on every backend (SQLite drops the zone otherwise)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        value = value if value.tzinfo else value.replace(tzinfo=UTC)
        return value.astimezone(UTC).replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


class Base(DeclarativeBase):
    pass


class JobRow(Base):
    __tablename__ = "tubes_jobs"
    __table_args__ = (UniqueConstraint("owner", "idempotency_key", name="uq_tubes_jobs_idempotency"),)

    id: Mapped[str] = mapped_column(String(36), primary_key=True)
    kind: Mapped[str] = mapped_column(String(16), index=True)
    status: Mapped[str] = mapped_column(String(16), index=True)
    stage: Mapped[str] = mapped_column(String(64), default="queued")
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    worker: Mapped[str | None] = mapped_column(String(200))
    owner: Mapped[str | None] = mapped_column(String(64))
    idempotency_key: Mapped[str | None] = mapped_column(String(200))
    request_hash: Mapped[str | None] = mapped_column(String(64))
    budget: Mapped[int | None] = mapped_column(Integer)
    simulations_used: Mapped[int | None] = mapped_column(Integer)
    error: Mapped[str | None] = mapped_column(Text)
    task_ids: Mapped[list[str] | None] = mapped_column(JSON)
    # Large JSON columns are deferred so that status polls never read them.
    spec: Mapped[dict[str, Any]] = mapped_column(JSON, deferred=True)
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON, deferred=True)
    summary: Mapped[dict[str, Any] | None] = mapped_column(JSON, deferred=True)
    has_result: Mapped[bool] = mapped_column(default=False)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, index=True)
    dispatched_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    heartbeat_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    # Columns added after the first release: nullable, added to old databases by create_schema.
    team: Mapped[str | None] = mapped_column(String(64), index=True)
    version: Mapped[int | None] = mapped_column(Integer, default=0)
    """Bumped by every change a client can see (not by heartbeats): the server-sent event id."""
    updated_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    progress_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    """When progress last rose: with ``start_progress`` and ``started_at`` the ETA's rate."""
    start_progress: Mapped[float | None] = mapped_column(Float)
    received_by: Mapped[str | None] = mapped_column(String(200))
    """The worker instance whose consumer took the job's message (see :class:`WorkerRow`)."""
    received_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


class JobPartRow(Base):
    """One fanned-out piece of a job (a group of tube subproblems), claimed and finished on its own.

    Parts have their own status and heartbeat so that a dead worker costs one part, not the job, and
    so that parts waiting in the queue behind other work do not make the job look dead.
    """

    __tablename__ = "tubes_job_parts"

    job_id: Mapped[str] = mapped_column(ForeignKey("tubes_jobs.id", ondelete="CASCADE"), primary_key=True)
    idx: Mapped[int] = mapped_column(Integer, primary_key=True)
    status: Mapped[str] = mapped_column(String(16), default="pending")  # pending | running | done
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    task_id: Mapped[str | None] = mapped_column(String(64))
    worker: Mapped[str | None] = mapped_column(String(200))
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    payload: Mapped[list[Any] | dict[str, Any] | None] = mapped_column(JSON)
    result: Mapped[list[Any] | dict[str, Any] | None] = mapped_column(JSON, deferred=True)
    dispatched_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    heartbeat_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime)
    received_by: Mapped[str | None] = mapped_column(String(200))
    received_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


class WorkerRow(Base):
    """One running Celery worker (main process), alive while its heartbeat is fresh.

    Keyed by an instance id made at start, not by hostname: a worker restarted under the same
    name is a new instance, and what its predecessor had received is lost with it.
    """

    __tablename__ = "tubes_workers"

    instance: Mapped[str] = mapped_column(String(200), primary_key=True)
    hostname: Mapped[str] = mapped_column(String(200))
    pid: Mapped[int] = mapped_column(Integer)
    started_at: Mapped[datetime] = mapped_column(UTCDateTime)
    heartbeat_at: Mapped[datetime] = mapped_column(UTCDateTime, index=True)
    # Added after the first release (nullable, see _ADDED_COLUMNS).
    processes: Mapped[int | None] = mapped_column(Integer)
    """Pool processes of this worker: a tube job is split into as many parts as the live workers have."""


class DeliveryRow(Base):
    """One webhook call owed for one event of a job (an outbox row): queued with the state change
    that caused it, in the same transaction, and sent by a worker (``worker.webhooks``)."""

    __tablename__ = "tubes_webhook_deliveries"

    id: Mapped[str] = mapped_column(String(36), primary_key=True)
    job_id: Mapped[str] = mapped_column(ForeignKey("tubes_jobs.id", ondelete="CASCADE"), index=True)
    event: Mapped[str] = mapped_column(String(16))
    url: Mapped[str] = mapped_column(Text)
    status: Mapped[str] = mapped_column(String(16), index=True)  # pending | sending | delivered | failed
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime)
    next_attempt_at: Mapped[datetime] = mapped_column(UTCDateTime, index=True)
    lease_until: Mapped[datetime | None] = mapped_column(UTCDateTime)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    last_attempt_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    last_status_code: Mapped[int | None] = mapped_column(Integer)
    last_error: Mapped[str | None] = mapped_column(Text)
    body: Mapped[str | None] = mapped_column(Text)
    """The JSON sent, fixed at the first attempt so that every retry carries the same body."""


#: The job status that fires each webhook event.
WEBHOOK_EVENTS = {"running": "started", "succeeded": "succeeded", "failed": "failed", "cancelled": "cancelled"}


@dataclass(frozen=True)
class DeliveryRecord:
    """A snapshot of one webhook delivery."""

    id: str
    job_id: str
    event: str
    url: str
    status: str
    attempts: int
    created_at: datetime
    next_attempt_at: datetime
    finished_at: datetime | None = None
    last_attempt_at: datetime | None = None
    last_status_code: int | None = None
    last_error: str | None = None
    body: str | None = None
    team: str | None = None


STAGE_NAMES = (
    "queued", "requeued", "starting", "running", "plan", "simulate", "montecarlo", "sobol", "subproblems",
    "assembling", "done", "failed", "cancelled",
)  # fmt: skip
"""What a job can be doing: the part of ``stage`` before its first colon (the rest is detail)."""


def split_stage(stage: str) -> tuple[str, str | None]:
    """``"assembling: montecarlo: simulate"`` -> ``("assembling", "montecarlo: simulate")``.

    A name outside :data:`STAGE_NAMES` (an engine that grew a stage) is "running" with the whole
    stage as detail, so that clients can switch on the name.
    """
    name, sep, detail = stage.partition(":")
    name = name.strip()
    if name not in STAGE_NAMES:
        return "running", stage or None
    return name, (detail.strip() or None) if sep else None


FANOUT_STAGE = "subproblems"
"""Stage of a job whose parts are out on the workers: the parts carry its liveness."""
ASSEMBLY_STAGE = "assembling"
"""Stage prefix of a fanned-out job being assembled by one worker."""


@dataclass(frozen=True)
class JobRecord:
    """A detached snapshot of one job (safe to hand across threads and processes)."""

    id: str
    kind: str
    status: str
    stage: str
    progress: float
    attempts: int
    created_at: datetime
    worker: str | None = None
    budget: int | None = None
    simulations_used: int | None = None
    error: str | None = None
    has_result: bool = False
    dispatched_at: datetime | None = None
    started_at: datetime | None = None
    heartbeat_at: datetime | None = None
    finished_at: datetime | None = None
    task_ids: list[str] = field(default_factory=list)
    idempotency_key: str | None = None
    request_hash: str | None = None
    team: str | None = None
    version: int = 0
    updated_at: datetime | None = None
    progress_at: datetime | None = None
    start_progress: float | None = None
    received_by: str | None = None
    spec: dict[str, Any] | None = None
    result: dict[str, Any] | None = None
    summary: dict[str, Any] | None = None

    def eta_s(self, now: datetime) -> float | None:
        """Seconds left, from the mean progress rate of this attempt (None: not running, or too early).

        rate = (progress - progress at the claim) / (time of the last rise - start of the attempt);
        eta = (1 - progress) / rate - time since the last rise. The mean over the attempt is steadier
        than the last interval's rate (progress arrives in uneven steps, e.g. one per tube part), and
        a re-run's inherited progress does not count as speed. Stage weights are fixed shares, so
        the estimate is as good as they are (a tube's assembly is its last 10 %).
        """
        if self.status != "running" or self.started_at is None or self.progress_at is None:
            return None
        gained = self.progress - (self.start_progress or 0.0)
        elapsed_s = (self.progress_at - self.started_at).total_seconds()
        if gained < 0.005 or elapsed_s < 0.5:
            return None
        left_s = (1.0 - self.progress) * elapsed_s / gained - (now - self.progress_at).total_seconds()
        return round(max(left_s, 0.0), 1)


_LIGHT_FIELDS = (
    "id", "kind", "status", "stage", "progress", "attempts", "created_at", "worker", "budget",
    "simulations_used", "error", "has_result", "dispatched_at", "started_at", "heartbeat_at",
    "finished_at", "idempotency_key", "request_hash", "team", "version", "updated_at", "progress_at",
    "start_progress", "received_by",
)  # fmt: skip
_LIGHT_COLUMNS = (*(getattr(JobRow, name) for name in _LIGHT_FIELDS), JobRow.task_ids)


def _record_from_light(row: Sequence[Any]) -> JobRecord:
    values = dict(zip(_LIGHT_FIELDS, row, strict=False))
    values["version"] = values["version"] or 0
    return JobRecord(**values, task_ids=list(row[len(_LIGHT_FIELDS)] or []))


def team_filter(team: str) -> Any:
    """The SQL condition "job belongs to ``team``" (jobs stored before teams belong to the default one)."""
    if team == DEFAULT_TEAM:
        return (JobRow.team == team) | JobRow.team.is_(None)
    return JobRow.team == team


class IdempotencyConflictError(Exception):
    """The idempotency key was used before with a different request body."""

    def __init__(self, job: JobRecord) -> None:
        super().__init__(f"idempotency key already used for job {job.id} with a different request")
        self.job = job


def _sqlite_pragmas(dbapi_connection: Any, _record: Any) -> None:
    # WAL lets the API read while a worker writes; busy_timeout turns lock contention into waiting.
    cursor = dbapi_connection.cursor()
    cursor.execute("PRAGMA journal_mode=WAL")
    cursor.execute("PRAGMA busy_timeout=30000")
    cursor.execute("PRAGMA synchronous=NORMAL")
    cursor.execute("PRAGMA foreign_keys=ON")
    cursor.close()


def make_engine(url: str, *, pooled: bool = True) -> Engine:
    """An engine for the store URL, with the SQLite settings that make it safe for several processes.

    ``pooled=False`` opens a connection per use: for a process that forks while it may hold one.
    """
    pool: dict[str, Any] = {} if pooled else {"poolclass": NullPool}
    if url.startswith("sqlite"):
        path = url.split("///", 1)[-1]
        if path and path != ":memory:":
            from pathlib import Path

            Path(path).parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(url, connect_args={"timeout": 30, "check_same_thread": False}, **pool)
        event.listen(engine, "connect", _sqlite_pragmas)
        return engine
    connect_args = {"connect_timeout": 5} if url.startswith("postgresql") else {}
    if pooled:
        pool = {"pool_pre_ping": True, "pool_size": 10, "max_overflow": 20, "pool_timeout": 10}
    return create_engine(url, connect_args=connect_args, **pool)


# Columns added after the first release, which create_schema adds to an older database.
_ADDED_COLUMNS: dict[str, tuple[str, ...]] = {
    "tubes_jobs": ("team", "version", "updated_at", "progress_at", "start_progress", "received_by", "received_at"),
    "tubes_job_parts": ("received_by", "received_at"),
    "tubes_workers": ("processes",),
}
# What a worker calls: with ``outage_retry_s`` these wait for a database that is down (see JobStore).
_PATIENT_METHODS = (
    "claim", "heartbeat", "status", "report_progress", "succeed", "fail", "get_job", "get_spec",
    "init_parts", "parts_not_done", "set_part_tasks", "add_task_ids", "claim_part", "part_results",
    "part_count", "report_part_progress", "save_part", "claim_assembly", "live_worker_processes",
)  # fmt: skip


def _patient(method: Any, retry_s: float) -> Any:
    @functools.wraps(method)
    def call(*args: Any, **kwargs: Any) -> Any:
        deadline = time.monotonic() + retry_s
        pause_s = 0.25
        while True:
            try:
                return method(*args, **kwargs)
            except Exception as exc:
                if not is_outage(exc) or time.monotonic() + pause_s > deadline:
                    raise
                log.warning("job store unavailable in %s (%s); retrying in %.2g s", method.__name__,
                            type(exc).__name__, pause_s)  # fmt: skip
                time.sleep(pause_s)
                pause_s = min(pause_s * 2, 5.0)

    return call


class JobStore:
    """All reads and writes of job state. Methods are short transactions; no ORM objects leak out."""

    def __init__(
        self,
        url: str,
        *,
        outage_retry_s: float = 0.0,
        pooled: bool = True,
        on_status_change: Callable[[str], None] | None = None,
    ) -> None:
        """``outage_retry_s`` > 0: the worker's calls wait that long for a database that is down
        (with back-off) instead of failing at once. A worker has nothing else to do meanwhile, and
        a failed claim or result write would otherwise cost the job; the API answers 503 instead.

        ``on_status_change(job_id)`` is called after a write that changed a job's status has been
        committed (the worker's change notices, :mod:`app.changes`); it must not raise.
        """
        self.url = url
        self._on_status_change = on_status_change
        self.engine = make_engine(url, pooled=pooled)
        self._sessions = sessionmaker(self.engine, expire_on_commit=False)
        self._light_by_id = select(*_LIGHT_COLUMNS).where(JobRow.id == bindparam("job_id"))
        if outage_retry_s > 0:
            for name in _PATIENT_METHODS:
                setattr(self, name, _patient(getattr(self, name), outage_retry_s))

    # -- plumbing ---------------------------------------------------------------------------------
    @contextmanager
    def _session(self) -> Iterator[Session]:
        with self._sessions.begin() as session:
            yield session

    def create_schema(self, wait_s: float = 60.0) -> None:
        """Create the tables if absent (idempotent; tolerates another process doing the same).

        Waits up to ``wait_s`` seconds for a database that does not accept connections yet: in a
        container stack the API may start before PostgreSQL is ready, and nothing can be queued
        before this returns.
        """
        deadline = time.monotonic() + wait_s
        races = 0
        while True:
            try:
                Base.metadata.create_all(self.engine)
                self._add_missing_columns()
                return
            except (IntegrityError, ProgrammingError):
                # Two processes creating the same table at once: the loser retries and finds it.
                races += 1
                if races == 5:
                    raise
                time.sleep(0.2 * races)
            except OperationalError as exc:
                # Not reachable yet, or (SQLite) the same race as above: both pass with time.
                if time.monotonic() > deadline:
                    raise
                log.warning("job store not ready (%s); retrying", str(exc.orig).strip().splitlines()[0][:200])
                time.sleep(1.0)

    def _add_missing_columns(self) -> None:
        """Bring a database made by an older release up to date: add the columns it lacks.

        Idempotent; two processes doing it at once make one fail with a duplicate column, which
        create_schema's retry loop absorbs.
        """
        from sqlalchemy import inspect

        inspector = inspect(self.engine)
        for table_name, names in _ADDED_COLUMNS.items():
            have = {c["name"] for c in inspector.get_columns(table_name)}
            table = Base.metadata.tables[table_name]
            for name in names:
                if name not in have:
                    column_type = table.c[name].type.compile(self.engine.dialect)
                    with self.engine.begin() as conn:
                        conn.execute(text(f"ALTER TABLE {table_name} ADD COLUMN {name} {column_type}"))
                    log.info("job store: added column %s.%s", table_name, name)
        with self.engine.begin() as conn:
            conn.execute(text("CREATE INDEX IF NOT EXISTS ix_tubes_jobs_team ON tubes_jobs (team)"))

    def dispose(self) -> None:
        self.engine.dispose()

    def ping(self) -> None:
        """Raise if the database does not answer."""
        with self.engine.connect() as conn:
            conn.execute(text("SELECT 1"))

    # -- creation and reads -----------------------------------------------------------------------
    def create_job(
        self,
        job_id: str,
        kind: str,
        spec: dict[str, Any],
        *,
        budget: int | None = None,
        owner: str | None = None,
        team: str = DEFAULT_TEAM,
        idempotency_key: str | None = None,
        request_hash: str | None = None,
    ) -> tuple[JobRecord, bool]:
        """Insert a queued job of ``team``; with an idempotency key already used by this owner, return that job.

        Returns the record and whether it was created now.
        """
        if idempotency_key is not None:
            existing = self._find_idempotent(owner, idempotency_key)
            if existing is not None:
                return self._check_same_request(existing, request_hash), False
        now = utcnow()
        row = JobRow(
            id=job_id, kind=kind, status="queued", stage="queued", progress=0.0, attempts=0,
            spec=spec, budget=budget, owner=owner, team=team, idempotency_key=idempotency_key,
            request_hash=request_hash, has_result=False, created_at=now, version=1, updated_at=now,
        )  # fmt: skip
        try:
            with self._session() as session:
                session.add(row)
        except IntegrityError:
            # A concurrent POST with the same key won the insert: answer with its job.
            existing = self._find_idempotent(owner, idempotency_key) if idempotency_key else None
            if existing is None:
                raise
            return self._check_same_request(existing, request_hash), False
        record = self.get_job(job_id, full=False)
        assert record is not None
        return record, True

    @staticmethod
    def _check_same_request(job: JobRecord, request_hash: str | None) -> JobRecord:
        if request_hash is not None and job.request_hash not in (None, request_hash):
            raise IdempotencyConflictError(job)
        return job

    def _find_idempotent(self, owner: str | None, key: str) -> JobRecord | None:
        stmt = select(*_LIGHT_COLUMNS).where(JobRow.idempotency_key == key)
        stmt = stmt.where(JobRow.owner.is_(None) if owner is None else JobRow.owner == owner)
        with self._session() as session:
            row = session.execute(stmt).first()
        return _record_from_light(row) if row else None

    def get_job(self, job_id: str, *, full: bool = True) -> JobRecord | None:
        """The job, with spec, result and summary when ``full`` (the default), else without them."""
        # A plain connection, not an ORM session: this is what every status poll runs, and the
        # session's bookkeeping cost more than the indexed SELECT itself.
        with self.engine.connect() as conn:
            row = conn.execute(self._light_by_id, {"job_id": job_id}).first()
            if row is None:
                return None
            record = _record_from_light(row)
            if not full:
                return record
            spec, result, summary = conn.execute(
                select(JobRow.spec, JobRow.result, JobRow.summary).where(JobRow.id == job_id)
            ).one()
        return JobRecord(**{**record.__dict__, "spec": spec, "result": result, "summary": summary})

    def get_jobs(self, job_ids: Sequence[str]) -> list[JobRecord]:
        """Status records (no spec, result or summary) of many jobs in one query; unknown ids are left out."""
        ids = [i for i in job_ids if is_job_id(i)]
        records: list[JobRecord] = []
        with self.engine.connect() as conn:
            for start in range(0, len(ids), 500):
                rows = conn.execute(select(*_LIGHT_COLUMNS).where(JobRow.id.in_(ids[start : start + 500]))).all()
                records.extend(_record_from_light(row) for row in rows)
        return records

    def get_spec(self, job_id: str) -> dict[str, Any] | None:
        with self._session() as session:
            return session.execute(select(JobRow.spec).where(JobRow.id == job_id)).scalar_one_or_none()

    def list_jobs(
        self,
        *,
        status: str | None = None,
        kind: str | None = None,
        team: str | None = None,
        limit: int = 50,
        offset: int = 0,
    ) -> tuple[list[JobRecord], int]:
        """A page of jobs, newest first, and the total count matching the filters (``team`` None: all teams)."""
        filters = []
        if team is not None:
            filters.append(team_filter(team))
        if status is not None:
            filters.append(JobRow.status == status)
        if kind is not None:
            filters.append(JobRow.kind == kind)
        with self._session() as session:
            total = session.execute(select(func.count()).select_from(JobRow).where(*filters)).scalar_one()
            rows = session.execute(
                select(*_LIGHT_COLUMNS)
                .where(*filters)
                .order_by(JobRow.created_at.desc(), JobRow.id)
                .limit(limit)
                .offset(offset)
            ).all()
        return [_record_from_light(r) for r in rows], int(total)

    # -- transitions ------------------------------------------------------------------------------
    def _update(self, job_id: str, where: Sequence[Any], *, visible: bool = True, **values: Any) -> bool:
        """One conditional UPDATE; ``visible`` changes (all but heartbeats) bump the version."""
        if visible:
            values.setdefault("version", func.coalesce(JobRow.version, 0) + 1)
            values.setdefault("updated_at", utcnow())
        with self._session() as session:
            res = session.execute(update(JobRow).where(JobRow.id == job_id, *where).values(**values))
            changed = bool(res.rowcount)  # type: ignore[attr-defined]
            event = WEBHOOK_EVENTS.get(str(values.get("status"))) if changed else None
            if event is not None:
                self._queue_delivery(session, job_id, event)
        if changed and "status" in values and self._on_status_change is not None:
            self._on_status_change(job_id)  # after the commit: a reader woken by it sees the change
        return changed

    @staticmethod
    def _queue_delivery(session: Session, job_id: str, event: str) -> None:
        """Owe the job's webhook a call for ``event`` if it asked for it (same transaction as the change)."""
        spec = session.execute(select(JobRow.spec).where(JobRow.id == job_id)).scalar_one_or_none()
        hook = spec.get("webhook") if isinstance(spec, dict) else None
        if not isinstance(hook, dict) or event not in (hook.get("events") or ()):
            return
        now = utcnow()
        session.add(
            DeliveryRow(
                id=str(uuid.uuid4()), job_id=job_id, event=event, url=str(hook["url"]), status="pending",
                attempts=0, created_at=now, next_attempt_at=now,
            )
        )  # fmt: skip

    def mark_dispatched(self, job_id: str, task_ids: list[str]) -> None:
        """Record that the job's task was sent now (merging ids: a worker may already have added parts)."""
        self.add_task_ids(job_id, task_ids, dispatched=True)

    def add_task_ids(self, job_id: str, task_ids: list[str], *, dispatched: bool = False) -> None:
        """Remember more Celery task ids (fanned-out parts) so that a cancel can revoke them."""
        with self._session() as session:
            row = session.get(JobRow, job_id, with_for_update=True)
            if row is not None:
                row.task_ids = [*(row.task_ids or []), *task_ids]
                if dispatched:
                    row.dispatched_at = utcnow()

    def claim(self, job_id: str, worker: str, *, stale_after_s: float, max_attempts: int) -> JobRecord | None:
        """Take a job for running, atomically: from queued, or from running whose heartbeat stopped.

        Returns the full record when this caller now owns the job, None when someone else does, the
        job is finished, or it has used up its attempts (it is then failed).
        """
        now = utcnow()
        stale_before = now - timedelta(seconds=stale_after_s)
        takeable = (JobRow.status == "queued") | ((JobRow.status == "running") & (JobRow.heartbeat_at < stale_before))
        exhausted = self._update(
            job_id,
            [takeable, JobRow.attempts >= max_attempts],
            status="failed", stage="failed", finished_at=now,
            error=f"gave up after {max_attempts} attempts (worker lost each time)",
        )  # fmt: skip
        if exhausted:
            return None
        claimed = self._update(
            job_id,
            [takeable, JobRow.attempts < max_attempts],
            status="running", stage="starting", attempts=JobRow.attempts + 1, worker=worker,
            started_at=now, heartbeat_at=now, start_progress=JobRow.progress, progress_at=now,
            received_by=None,
        )  # fmt: skip
        return self.get_job(job_id) if claimed else None

    def heartbeat(self, job_id: str) -> str | None:
        """Record that the worker is alive; returns the job's status (so a worker sees a cancel)."""
        self._update(job_id, [JobRow.status == "running"], visible=False, heartbeat_at=utcnow())
        return self.status(job_id)

    def status(self, job_id: str) -> str | None:
        with self._session() as session:
            return session.execute(select(JobRow.status).where(JobRow.id == job_id)).scalar_one_or_none()

    def report_progress(self, job_id: str, fraction: float, stage: str) -> bool:
        """Store progress; it never goes backwards, even when a re-run starts again from zero."""
        fraction = min(max(float(fraction), 0.0), 1.0)
        stage = stage[:64]
        now = utcnow()
        rises = JobRow.progress < fraction
        changed = rises | (JobRow.stage != stage)
        # SET expressions read the row as it was, so `rises` and `changed` see the old values.
        return self._update(
            job_id,
            [JobRow.status == "running"],
            visible=False,
            progress=case((rises, fraction), else_=JobRow.progress),
            progress_at=case((rises, now), else_=JobRow.progress_at),
            stage=stage,
            heartbeat_at=now,
            version=case((changed, func.coalesce(JobRow.version, 0) + 1), else_=JobRow.version),
            updated_at=case((changed, now), else_=JobRow.updated_at),
        )

    def succeed(
        self,
        job_id: str,
        result: dict[str, Any],
        *,
        summary: dict[str, Any] | None = None,
        simulations_used: int | None = None,
    ) -> bool:
        return self._update(
            job_id,
            [JobRow.status == "running"],
            status="succeeded", stage="done", progress=1.0, result=result, summary=summary,
            has_result=True, simulations_used=simulations_used, finished_at=utcnow(), error=None,
        )  # fmt: skip

    def fail(self, job_id: str, error: str) -> bool:
        return self._update(
            job_id,
            [JobRow.status.in_(ACTIVE)],
            status="failed", stage="failed", error=error[:4000], finished_at=utcnow(),
        )  # fmt: skip

    def cancel(self, job_id: str) -> JobRecord | None:
        """Mark a queued or running job cancelled; returns the record after the attempt (None: unknown)."""
        self._update(
            job_id,
            [JobRow.status.in_(ACTIVE)],
            status="cancelled", stage="cancelled", finished_at=utcnow(),
        )  # fmt: skip
        return self.get_job(job_id, full=False)

    # -- recovery ---------------------------------------------------------------------------------
    def sweep(
        self,
        *,
        stale_after_s: float,
        max_attempts: int,
        redispatch_after_s: float,
        worker_timeout_s: float | None = None,
    ) -> tuple[list[str], list[str]]:
        """Find jobs whose worker died and jobs whose message was lost.

        A running job with a stale heartbeat goes back to queued (or is failed if it has used its
        attempts); a job queued for too long is only re-sent, and so (with ``worker_timeout_s``) is a
        queued job whose message was received by a worker that has since died before claiming it
        (the message then sits in that worker's unacknowledged set). Both lists are ids the caller
        must dispatch again; a duplicate message is harmless because :meth:`claim` lets one runner win.
        A fanned-out job (stage ``subproblems``) is never re-queued here: its parts are swept by
        :meth:`sweep_parts`, and once they are all done a lost assembly by :meth:`sweep_unassembled`.
        """
        now = utcnow()
        stale_before = now - timedelta(seconds=stale_after_s)
        with self._session() as session:
            dead = session.execute(
                select(JobRow.id, JobRow.attempts).where(
                    JobRow.status == "running", JobRow.heartbeat_at < stale_before, JobRow.stage != FANOUT_STAGE
                )
            ).all()
            lost = list(
                session.execute(
                    select(JobRow.id).where(
                        JobRow.status == "queued",
                        JobRow.dispatched_at < now - timedelta(seconds=redispatch_after_s),
                    )
                ).scalars()
            )
        if worker_timeout_s is not None:
            lost.extend(job_id for job_id in self._orphaned_receipts(worker_timeout_s) if job_id not in lost)
        requeued: list[str] = []
        for job_id, attempts in dead:
            stale = [JobRow.status == "running", JobRow.heartbeat_at < stale_before]
            if attempts >= max_attempts:
                self._update(
                    job_id, stale, status="failed", stage="failed", finished_at=now,
                    error=f"gave up after {attempts} attempts (worker lost each time)",
                )  # fmt: skip
            elif self._update(job_id, stale, status="queued", stage="requeued", worker=None):
                requeued.append(job_id)
        return requeued, lost

    def _orphaned_receipts(self, worker_timeout_s: float) -> list[str]:
        """Queued jobs received by a worker instance that is gone; each is handed out once (CAS)."""
        cutoff = utcnow() - timedelta(seconds=worker_timeout_s)
        with self._session() as session:
            rows = session.execute(
                select(JobRow.id, JobRow.received_by).where(
                    JobRow.status == "queued",
                    JobRow.received_by.is_not(None),
                    JobRow.received_at < cutoff,
                    ~_live_worker(JobRow.received_by, cutoff),
                )
            ).all()
        return [
            job_id
            for job_id, receiver in rows
            if self._update(
                job_id, [JobRow.status == "queued", JobRow.received_by == receiver], visible=False, received_by=None
            )
        ]

    def sweep_unassembled(self, *, stale_after_s: float) -> list[str]:
        """Fanned-out jobs whose parts are all done but whose assembly has not started.

        Its message was lost (a broker that restarted empty), or the chord never fired because the
        broker lost its counter. The caller sends the assembly again; the job keeps its attempts
        (re-queueing it would plan the tube again for nothing). The heartbeat is moved on, so the
        next send comes ``stale_after_s`` later at the earliest and two sweepers do not both send.
        """
        now = utcnow()
        stale_before = now - timedelta(seconds=stale_after_s)
        parts_out = (
            select(JobPartRow.idx)
            .where(JobPartRow.job_id == JobRow.id, JobPartRow.status.in_(("pending", "running")))
            .exists()
        )
        with self._session() as session:
            candidates = list(
                session.execute(
                    select(JobRow.id).where(
                        JobRow.status == "running",
                        JobRow.stage == FANOUT_STAGE,
                        JobRow.heartbeat_at < stale_before,
                        ~parts_out,
                    )
                ).scalars()
            )
        stale = [JobRow.status == "running", JobRow.stage == FANOUT_STAGE, JobRow.heartbeat_at < stale_before]
        return [job_id for job_id in candidates if self._update(job_id, stale, visible=False, heartbeat_at=now)]

    def sweep_parts(
        self,
        *,
        stale_after_s: float,
        max_attempts: int,
        redispatch_after_s: float,
        worker_timeout_s: float | None = None,
    ) -> list[tuple[str, int, str | None]]:
        """Parts to send again: running with a stale heartbeat (worker died), pending for too long,
        or (with ``worker_timeout_s``) pending but received by a worker that is gone.

        Returns (job id, part index, task id). A part that has died ``max_attempts`` times fails its job.
        """
        now = utcnow()
        stale_before = now - timedelta(seconds=stale_after_s)
        resend: list[tuple[str, int, str | None]] = []
        orphaned: Any = False
        if worker_timeout_s is not None:
            cutoff = now - timedelta(seconds=worker_timeout_s)
            orphaned = (
                (JobPartRow.status == "pending")
                & JobPartRow.received_by.is_not(None)
                & (JobPartRow.received_at < cutoff)
                & ~_live_worker(JobPartRow.received_by, cutoff)
            )
        with self._session() as session:
            rows = session.execute(
                select(JobPartRow.job_id, JobPartRow.idx, JobPartRow.status, JobPartRow.attempts, JobPartRow.task_id)
                .join(JobRow, JobRow.id == JobPartRow.job_id)
                .where(
                    JobRow.status == "running",
                    ((JobPartRow.status == "running") & (JobPartRow.heartbeat_at < stale_before))
                    | (
                        (JobPartRow.status == "pending")
                        & (JobPartRow.dispatched_at < now - timedelta(seconds=redispatch_after_s))
                    )
                    | orphaned,
                )
            ).all()
        for job_id, idx, status, attempts, task_id in rows:
            if status == "running" and attempts >= max_attempts:
                self.fail(job_id, f"subproblem group {idx} lost its worker {attempts} times")
                continue
            with self._session() as session:
                res = session.execute(
                    update(JobPartRow)
                    .where(JobPartRow.job_id == job_id, JobPartRow.idx == idx, JobPartRow.status == status)
                    .values(status="pending", dispatched_at=now, updated_at=now, received_by=None)
                )
            if res.rowcount:  # type: ignore[attr-defined]
                resend.append((job_id, idx, task_id))
        return resend

    # -- fanned-out parts -------------------------------------------------------------------------
    def init_parts(self, job_id: str, payloads: Sequence[Any]) -> None:
        """Create part rows 0..n-1 that do not exist yet (a re-run keeps finished parts)."""
        with self._session() as session:
            have = set(session.execute(select(JobPartRow.idx).where(JobPartRow.job_id == job_id)).scalars())
            now = utcnow()
            session.add_all(
                JobPartRow(job_id=job_id, idx=i, status="pending", attempts=0, progress=0.0, payload=payload,
                           updated_at=now)
                for i, payload in enumerate(payloads)
                if i not in have
            )  # fmt: skip

    def parts_not_done(self, job_id: str) -> list[int]:
        with self._session() as session:
            return list(
                session.execute(
                    select(JobPartRow.idx)
                    .where(JobPartRow.job_id == job_id, JobPartRow.status != "done")
                    .order_by(JobPartRow.idx)
                ).scalars()
            )

    def set_part_tasks(self, job_id: str, task_ids: dict[int, str]) -> None:
        """Record the task id each part was sent under (a re-send reuses it) and the dispatch time."""
        now = utcnow()
        with self._session() as session:
            for idx, task_id in task_ids.items():
                session.execute(
                    update(JobPartRow)
                    .where(JobPartRow.job_id == job_id, JobPartRow.idx == idx, JobPartRow.status != "done")
                    .values(task_id=task_id, status="pending", dispatched_at=now, updated_at=now)
                )

    def claim_part(self, job_id: str, idx: int, *, stale_after_s: float, worker: str | None = None) -> Any | None:
        """Take a pending part (or a running one whose worker died); returns its payload, or None."""
        now = utcnow()
        stale_before = now - timedelta(seconds=stale_after_s)
        with self._session() as session:
            res = session.execute(
                update(JobPartRow)
                .where(
                    JobPartRow.job_id == job_id,
                    JobPartRow.idx == idx,
                    (JobPartRow.status == "pending")
                    | ((JobPartRow.status == "running") & (JobPartRow.heartbeat_at < stale_before)),
                )
                .values(
                    status="running",
                    attempts=JobPartRow.attempts + 1,
                    worker=worker,
                    heartbeat_at=now,
                    updated_at=now,
                    received_by=None,
                )
            )
            if not res.rowcount:  # type: ignore[attr-defined]
                return None
            return session.execute(
                select(JobPartRow.payload).where(JobPartRow.job_id == job_id, JobPartRow.idx == idx)
            ).scalar_one()

    def part_results(self, job_id: str) -> dict[int, Any]:
        with self._session() as session:
            rows = session.execute(
                select(JobPartRow.idx, JobPartRow.result).where(
                    JobPartRow.job_id == job_id, JobPartRow.status == "done"
                )
            ).all()
        return {int(idx): result for idx, result in rows}

    def part_workers(self, job_id: str) -> dict[int, str | None]:
        """Which worker (host and pid) last ran each part: shows how a job spread over the pool."""
        with self._session() as session:
            rows = session.execute(select(JobPartRow.idx, JobPartRow.worker).where(JobPartRow.job_id == job_id)).all()
        return {int(idx): worker for idx, worker in rows}

    def part_count(self, job_id: str) -> int:
        with self._session() as session:
            return int(
                session.execute(
                    select(func.count()).select_from(JobPartRow).where(JobPartRow.job_id == job_id)
                ).scalar_one()
            )

    def report_part_progress(
        self, job_id: str, idx: int, fraction: float, stage: str, *, base: float, weight: float
    ) -> bool:
        """Store one part's progress and heartbeat, and lift the job's to base + weight * mean(parts).

        Returns False when the job is no longer running (cancelled or failed): the part should stop.
        """
        fraction = min(max(float(fraction), 0.0), 1.0)
        now = utcnow()
        with self._session() as session:
            session.execute(
                update(JobPartRow)
                .where(JobPartRow.job_id == job_id, JobPartRow.idx == idx)
                .values(
                    progress=case((JobPartRow.progress < fraction, fraction), else_=JobPartRow.progress),
                    heartbeat_at=now,
                    updated_at=now,
                )
            )
            total, count = session.execute(
                select(func.coalesce(func.sum(JobPartRow.progress), 0.0), func.count()).where(
                    JobPartRow.job_id == job_id
                )
            ).one()
        return self.report_progress(job_id, base + weight * float(total) / max(int(count), 1), stage)

    def save_part(self, job_id: str, idx: int, result: Any) -> None:
        with self._session() as session:
            session.execute(
                update(JobPartRow)
                .where(JobPartRow.job_id == job_id, JobPartRow.idx == idx)
                .values(status="done", result=result, progress=1.0, updated_at=utcnow())
            )

    def claim_assembly(self, job_id: str) -> bool:
        """Let exactly one worker assemble a fanned-out job (a chord and a recovery may both try)."""
        return self._update(
            job_id,
            # Assembly progress reports keep the "assembling" prefix, so the stage marks the claim.
            [JobRow.status == "running", ~JobRow.stage.startswith(ASSEMBLY_STAGE)],
            stage=ASSEMBLY_STAGE,
            heartbeat_at=utcnow(),
        )

    # -- worker liveness and receipts -------------------------------------------------------------
    def worker_beat(self, instance: str, hostname: str, pid: int, processes: int | None = None) -> None:
        """Record that worker ``instance`` (its main process, with ``processes`` in its pool) is alive now."""
        now = utcnow()
        with self._session() as session:
            res = session.execute(
                update(WorkerRow).where(WorkerRow.instance == instance).values(heartbeat_at=now, processes=processes)
            )
            if not res.rowcount:  # type: ignore[attr-defined]
                session.add(WorkerRow(instance=instance, hostname=hostname, pid=pid, started_at=now, heartbeat_at=now,
                                      processes=processes))  # fmt: skip

    def worker_gone(self, instance: str) -> None:
        """A worker that stops cleanly says so (what it had received was handed back to the broker)."""
        with self._session() as session:
            session.execute(delete(WorkerRow).where(WorkerRow.instance == instance))

    def live_workers(self, timeout_s: float) -> list[tuple[str, str]]:
        """(instance, hostname) of the workers whose heartbeat is fresher than ``timeout_s``."""
        cutoff = utcnow() - timedelta(seconds=timeout_s)
        with self._session() as session:
            rows = session.execute(
                select(WorkerRow.instance, WorkerRow.hostname).where(WorkerRow.heartbeat_at >= cutoff)
            ).all()
        return [(str(i), str(h)) for i, h in rows]

    def live_worker_processes(self, timeout_s: float) -> int:
        """Pool processes of the workers whose heartbeat is fresher than ``timeout_s`` (0 if none is known).

        A worker that did not say its pool size counts as one process.
        """
        cutoff = utcnow() - timedelta(seconds=timeout_s)
        with self._session() as session:
            total = session.execute(
                select(func.coalesce(func.sum(func.coalesce(WorkerRow.processes, 1)), 0)).where(
                    WorkerRow.heartbeat_at >= cutoff
                )
            ).scalar_one()
        return int(total)

    def prune_workers(self, older_than_s: float = 86400.0) -> None:
        cutoff = utcnow() - timedelta(seconds=older_than_s)
        with self._session() as session:
            session.execute(delete(WorkerRow).where(WorkerRow.heartbeat_at < cutoff))

    def record_receipts(self, receipts: Sequence[tuple[str, int | None, str]]) -> None:
        """Note which worker instance took each message: (job id, part index or None, instance).

        Only a still-queued job (a still-pending part) keeps a receipt; claiming clears it.
        """
        now = utcnow()
        with self._session() as session:
            for job_id, idx, instance in receipts:
                if idx is None:
                    session.execute(
                        update(JobRow)
                        .where(JobRow.id == job_id, JobRow.status == "queued")
                        .values(received_by=instance, received_at=now)
                    )
                else:
                    session.execute(
                        update(JobPartRow)
                        .where(JobPartRow.job_id == job_id, JobPartRow.idx == idx, JobPartRow.status == "pending")
                        .values(received_by=instance, received_at=now)
                    )

    # -- webhook deliveries -----------------------------------------------------------------------
    def take_deliveries(self, *, lease_s: float, limit: int = 20) -> list[DeliveryRecord]:
        """Claim deliveries that are due (or whose sender died mid-call) for ``lease_s`` seconds each."""
        now = utcnow()
        due = ((DeliveryRow.status == "pending") & (DeliveryRow.next_attempt_at <= now)) | (
            (DeliveryRow.status == "sending") & (DeliveryRow.lease_until < now)
        )
        with self._session() as session:
            ids = list(
                session.execute(
                    select(DeliveryRow.id).where(due).order_by(DeliveryRow.next_attempt_at).limit(limit)
                ).scalars()
            )
        taken: list[DeliveryRecord] = []
        for delivery_id in ids:
            with self._session() as session:
                res = session.execute(
                    update(DeliveryRow)
                    .where(DeliveryRow.id == delivery_id, due)
                    .values(
                        status="sending", lease_until=now + timedelta(seconds=lease_s),
                        attempts=DeliveryRow.attempts + 1, last_attempt_at=now,
                    )
                )  # fmt: skip
                if not res.rowcount:  # type: ignore[attr-defined]
                    continue  # another worker took it
                row = session.execute(
                    select(DeliveryRow, JobRow.team).join(JobRow, JobRow.id == DeliveryRow.job_id)
                    .where(DeliveryRow.id == delivery_id)
                ).one()  # fmt: skip
                taken.append(_delivery_record(row[0], row[1]))
        return taken

    def set_delivery_body(self, delivery_id: str, body: str) -> None:
        with self._session() as session:
            session.execute(update(DeliveryRow).where(DeliveryRow.id == delivery_id).values(body=body))

    def finish_delivery(
        self,
        delivery_id: str,
        *,
        delivered: bool,
        status_code: int | None = None,
        error: str | None = None,
        retry_at: datetime | None = None,
    ) -> None:
        """Record an attempt: delivered, to be retried at ``retry_at``, or given up (failed)."""
        values: dict[str, Any] = {"last_status_code": status_code, "last_error": error[:2000] if error else None}
        if delivered:
            values.update(status="delivered", finished_at=utcnow(), lease_until=None)
        elif retry_at is not None:
            values.update(status="pending", next_attempt_at=retry_at, lease_until=None)
        else:
            values.update(status="failed", finished_at=utcnow(), lease_until=None)
        with self._session() as session:
            session.execute(update(DeliveryRow).where(DeliveryRow.id == delivery_id).values(**values))

    def deliveries(self, job_id: str) -> list[DeliveryRecord]:
        """Every webhook delivery of a job, oldest first (without bodies)."""
        with self._session() as session:
            rows = session.execute(
                select(DeliveryRow).where(DeliveryRow.job_id == job_id).order_by(DeliveryRow.created_at)
            ).scalars().all()  # fmt: skip
            return [_delivery_record(row, None, body=False) for row in rows]


def _delivery_record(row: DeliveryRow, team: str | None, *, body: bool = True) -> DeliveryRecord:
    return DeliveryRecord(
        id=row.id, job_id=row.job_id, event=row.event, url=row.url, status=row.status, attempts=row.attempts,
        created_at=row.created_at, next_attempt_at=row.next_attempt_at, finished_at=row.finished_at,
        last_attempt_at=row.last_attempt_at, last_status_code=row.last_status_code, last_error=row.last_error,
        body=row.body if body else None, team=team,
    )  # fmt: skip


def _live_worker(instance: Any, cutoff: datetime) -> Any:
    """SQL: a worker row for ``instance`` with a heartbeat at or after ``cutoff`` exists."""
    return select(WorkerRow.instance).where(WorkerRow.instance == instance, WorkerRow.heartbeat_at >= cutoff).exists()
