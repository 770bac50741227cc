"""Tracks (issue 14, point 2): a case followed through its descent, one tracked state after another.

A track holds the case (and its job settings) once; every state added starts a tube job from that
state (``spec.state``) linked to the track, and cancels the track's earlier re-predictions that are
still queued or running (a newer state supersedes them). Stored in its own table (``tracks``) of
the job store's database; the jobs themselves are ordinary jobs of the store.
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import JSON, DateTime, String, select
from sqlalchemy.engine import Engine
from sqlalchemy.orm import DeclarativeBase, Mapped, Session, mapped_column


class _Base(DeclarativeBase):
    pass


class TrackRow(_Base):
    """One track: the case it follows, its states and the job each state started."""

    __tablename__ = "tracks"

    id: Mapped[str] = mapped_column(String(36), primary_key=True)
    team: Mapped[str] = mapped_column(String(200), index=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    spec: Mapped[dict[str, Any]] = mapped_column(JSON)
    states: Mapped[list[Any]] = mapped_column(JSON, default=list)
    jobs: Mapped[list[str]] = mapped_column(JSON, default=list)


@dataclass(frozen=True)
class Track:
    """A track as read: its case spec (without state), states in arrival order, one job id per state."""

    id: str
    team: str
    created_at: datetime
    spec: dict[str, Any]
    states: list[dict[str, Any]]
    jobs: list[str]


def _track(row: TrackRow) -> Track:
    return Track(row.id, row.team, row.created_at, dict(row.spec), list(row.states), list(row.jobs))


class TrackStore:
    """Tracks in the job store's database (the table is created on first use)."""

    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        _Base.metadata.create_all(engine)

    def create(self, spec: dict[str, Any], team: str) -> Track:
        """A new track of ``team`` following ``spec`` (a case with optional job settings)."""
        row = TrackRow(id=str(uuid.uuid4()), team=team, created_at=datetime.now(UTC), spec=spec, states=[], jobs=[])
        with Session(self.engine) as session, session.begin():
            session.add(row)
            session.flush()
            return _track(row)

    def get(self, track_id: str) -> Track | None:
        """The track, or None."""
        with Session(self.engine) as session:
            row = session.get(TrackRow, track_id)
            return None if row is None else _track(row)

    def add_state(self, track_id: str, state: dict[str, Any], job_id: str) -> list[str]:
        """Append a state and the job it started; returns the track's earlier job ids."""
        with Session(self.engine) as session, session.begin():
            row = session.execute(select(TrackRow).where(TrackRow.id == track_id).with_for_update()).scalar_one()
            earlier = list(row.jobs)
            row.states = [*row.states, state]
            row.jobs = [*earlier, job_id]
            return earlier
