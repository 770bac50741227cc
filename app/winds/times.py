"""UTC times: ISO 8601 in, ISO 8601 with a Z out; a time without a zone is taken as UTC."""

from __future__ import annotations

from datetime import UTC, datetime

import numpy as np

from app.winds.errors import WindImportError


def parse_utc(text: str, source: str, where: str) -> datetime:
    """An aware UTC datetime from ISO 8601 text (``2020-12-16T12:00Z``, ``...+08:00``, or no zone = UTC)."""
    raw = text.strip()
    try:
        when = datetime.fromisoformat(raw[:-1] + "+00:00" if raw[-1:] in "Zz" and raw else raw)
    except ValueError:
        raise WindImportError(source, where, f"time {text!r}; expected ISO 8601 such as 2020-12-16T12:00:00Z") from None
    return when.replace(tzinfo=UTC) if when.tzinfo is None else when.astimezone(UTC)


def iso_z(when: datetime) -> str:
    """``2020-12-16T12:00:00Z``."""
    return when.astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def to_datetime64(when: datetime) -> np.datetime64:
    """A naive UTC numpy datetime64[ns], the way xarray decodes CF times."""
    return np.datetime64(when.astimezone(UTC).replace(tzinfo=None), "ns")
