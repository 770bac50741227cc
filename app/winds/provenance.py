"""Provenance of an import: where the data came from and everything done to it on the way in.

Every importer fills one `Provenance` while it reads; the result carries ``to_dict()`` of it, so a
job made from an imported profile says which station or dataset, which time, which file (SHA-256),
which columns or variables, and which levels were dropped, merged, interpolated, extrapolated or held.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


def sha256_bytes(data: bytes) -> str:
    """Hex SHA-256 of a byte string."""
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a file, streamed through one small buffer (hashlib releases the GIL as it hashes)."""
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


@dataclass
class Provenance:
    """What an import read and did. Mutable while the importer runs; `to_dict` is what results carry."""

    format: str
    file: str
    sha256: str = ""
    size_bytes: int = 0
    station: dict[str, Any] | None = None
    dataset: dict[str, Any] | None = None
    time_utc: str | None = None
    location: dict[str, float] | None = None
    heights: dict[str, str] = field(default_factory=dict)
    columns_used: list[str] = field(default_factory=list)
    levels: dict[str, int] = field(default_factory=dict)
    interpolated: list[str] = field(default_factory=list)
    extrapolated: list[str] = field(default_factory=list)
    held: list[str] = field(default_factory=list)
    dropped: dict[str, list[str]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    spread: dict[str, Any] | None = None
    density: dict[str, Any] | None = None

    def drop(self, reason: str, where: str) -> None:
        """Record that the level at ``where`` (e.g. ``"line 14"``) lost data for ``reason``."""
        self.dropped.setdefault(reason, []).append(where)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready provenance; empty sections are left out."""
        out: dict[str, Any] = {
            "format": self.format,
            "file": self.file,
            "sha256": self.sha256,
            "size_bytes": self.size_bytes,
        }
        optional: dict[str, Any] = {
            "station": self.station,
            "dataset": self.dataset,
            "time_utc": self.time_utc,
            "location": self.location,
            "heights": self.heights,
            "columns_used": self.columns_used,
            "levels": self.levels,
            "interpolated": self.interpolated,
            "extrapolated": self.extrapolated,
            "held": self.held,
            "dropped": [{"reason": r, "levels": w} for r, w in self.dropped.items()],
            "warnings": self.warnings,
            "density": self.density,
            "spread": self.spread,
        }
        out.update({k: v for k, v in optional.items() if v})
        return out
