"""API keys that belong to teams: who is calling, read from settings and a keys file that may change.

A key is looked up by its SHA-256 digest, so the keys themselves are kept only as digests and the
lookup time does not depend on how much of a guess matches. The file (``TUBES_API_KEYS_FILE``) is
checked for a change at most once a second and re-read then, so keys rotate without a restart; a
file that does not parse leaves the previous keys in force (and says so in the log).
"""

from __future__ import annotations

import hashlib
import logging
import os
import threading
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from app.config import KeyEntry, parse_key_entry

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Principal:
    """The caller behind a valid key: its team, whether it sees all teams, and the key's fingerprint."""

    team: str
    admin: bool
    owner: str

    def sees(self, team: str | None) -> bool:
        """Whether a job of ``team`` (None: a job stored before teams, the default team's) is visible."""
        from app.store import DEFAULT_TEAM

        return self.admin or (team or DEFAULT_TEAM) == self.team

    @property
    def scope(self) -> str | None:
        """The team to filter lists by (None: every team)."""
        return None if self.admin else self.team


def key_fingerprint(key: str) -> str:
    """A stable, non-secret name for a key: jobs remember who submitted them without storing keys."""
    return hashlib.sha256(key.encode()).hexdigest()[:16]


def _index(entries: Iterable[KeyEntry]) -> dict[bytes, Principal]:
    return {
        hashlib.sha256(e.key.encode()).digest(): Principal(e.team, e.admin, key_fingerprint(e.key)) for e in entries
    }


def read_keys_file(path: Path) -> list[KeyEntry]:
    """Entries of a keys file: one per line as in TUBES_API_KEYS, blank lines and ``#`` comments skipped.

    Raises
    ------
    ValueError
        Naming the line that does not parse (never its key).
    """
    entries = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        try:
            entries.append(parse_key_entry(line))
        except ValueError as exc:
            raise ValueError(f"{path}:{number}: {exc}") from None
    return entries


class KeyRing:
    """The accepted keys: fixed entries from settings plus those of an optional file, re-read on change."""

    def __init__(self, entries: Sequence[str], file: Path | None = None, check_interval_s: float = 1.0) -> None:
        self._fixed = [parse_key_entry(e) for e in entries]
        self.file = file
        self.check_interval_s = check_interval_s
        self._lock = threading.Lock()
        self._stamp: tuple[int, int, int] | None = None
        self._checked_at = -float("inf")
        self._by_digest = _index(self._fixed)
        self.reload()

    def lookup(self, key: str) -> Principal | None:
        """The principal of ``key``, or None when it is not (or no longer) accepted."""
        if self.file is not None and time.monotonic() - self._checked_at >= self.check_interval_s:
            self.reload()
        return self._by_digest.get(hashlib.sha256(key.encode()).digest())

    def reload(self, force: bool = False) -> bool:
        """Re-read the file if it changed (or ``force``); returns whether the keys were replaced."""
        if self.file is None:
            return False
        with self._lock:
            self._checked_at = time.monotonic()
            try:
                st = os.stat(self.file)
            except OSError as exc:
                if self._stamp is not None or force:
                    log.warning("API keys file %s unreadable (%s): keeping only the keys from settings", self.file,
                                type(exc).__name__)  # fmt: skip
                    self._stamp = None
                    self._by_digest = _index(self._fixed)
                return False
            stamp = (st.st_mtime_ns, st.st_size, st.st_ino)
            if stamp == self._stamp and not force:
                return False
            try:
                entries = read_keys_file(self.file)
            except (OSError, ValueError) as exc:
                log.error("API keys file not loaded, previous keys stay in force: %s", exc)
                return False
            self._stamp = stamp
            self._by_digest = _index([*self._fixed, *entries])  # one assignment: readers see old or new
            log.info("API keys: %d loaded (%d from %s)", len(self._by_digest), len(entries), self.file)
            return True

    def __len__(self) -> int:
        return len(self._by_digest)
