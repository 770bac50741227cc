"""Service settings from the environment (pydantic-settings).

Nothing is read at import: call :func:`get_settings` where settings are needed and pass the object on.
Every setting has the ``TUBES_`` prefix except the three that deployment tools conventionally set
without one: ``DATABASE_URL`` and ``REDIS_URL``.
"""

from __future__ import annotations

import re
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import AliasChoices, Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict


def _split_commas(value: Any) -> Any:
    # Environment lists are written "a,b,c"; pydantic-settings would otherwise expect JSON.
    if isinstance(value, str):
        return [item.strip() for item in value.split(",") if item.strip()]
    return value


class Settings(BaseSettings):
    """Everything the API, the store and the workers need to know about their surroundings."""

    model_config = SettingsConfigDict(env_prefix="TUBES_", extra="ignore", frozen=True)

    database_url: str | None = Field(
        default=None,
        validation_alias=AliasChoices("DATABASE_URL", "TUBES_DATABASE_URL"),
        description="SQLAlchemy URL of the job store; default: a SQLite file in data_dir.",
    )
    redis_url: str | None = Field(
        default=None,
        validation_alias=AliasChoices("REDIS_URL", "TUBES_REDIS_URL"),
        description="Redis URL for the Celery broker and result backend; unset = embedded broker.",
    )
    data_dir: Path = Field(default=Path("var"), description="Where the embedded SQLite files live.")

    api_keys: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Comma-separated API keys accepted as Authorization: Bearer: `team:key`, `team:key:admin` "
        "(sees every team's jobs) or a bare `key` (team `default`).",
    )
    api_keys_file: Path | None = Field(
        default=None,
        description="A file of more keys, one entry per line as in api_keys (# comments); re-read when it changes.",
    )
    read_requires_key: bool = Field(default=False, description="Also require a key for GET endpoints.")
    cors_origins: Annotated[list[str], NoDecode] = Field(default_factory=list)

    max_budget: int = Field(default=2_000_000, ge=1, description="Cap on simulations per job.")
    max_body_bytes: int = Field(default=1_048_576, ge=1024, description="Largest accepted request body.")
    status_cache_ttl_s: float = Field(
        default=0.25,
        ge=0,
        le=10,
        description="GET /jobs/{id} answers may be this old (workers report progress every 0.5 s); 0 disables.",
    )
    log_status_polls: bool = Field(
        default=False, description="Also write successful GET /jobs/{id} polls to the access log."
    )

    events_interval_s: float = Field(
        default=0.25, gt=0, le=10, description="How often each API process reads a job that has event subscribers."
    )
    events_keepalive_s: float = Field(default=15.0, gt=0, description="Comment line sent on a quiet event stream.")

    heartbeat_interval_s: float = Field(
        default=5.0, gt=0, description="How often a running job's heartbeat is written (at most a third of timeout)."
    )
    paced_work_s: float = Field(
        default=1.0,
        ge=0,
        le=60,
        description="Seconds of engine work between two checks of a running job for cancel, progress and "
        "heartbeat (batches are cut to this from the measured rate); 0 = the engine's own batches.",
    )
    heartbeat_timeout_s: float = Field(default=60.0, gt=0, description="Running job presumed dead after.")
    sweep_interval_s: float = Field(default=10.0, ge=0, description="0 disables the sweeper.")
    max_attempts: int = Field(default=3, ge=1, description="Runs of one job before it is failed.")
    worker_heartbeat_s: float = Field(default=3.0, gt=0, description="How often a worker says it is alive.")
    worker_timeout_s: float = Field(
        default=12.0, gt=0, description="A worker silent this long is dead: what it took and did not claim is re-sent."
    )
    worker_db_retry_s: float = Field(
        default=300.0,
        ge=0,
        description="How long a worker waits for a database that is down before it hands a task back.",
    )
    redispatch_queued_after_s: float = Field(
        default=600.0, gt=0, description="Re-send a job still queued after this long (lost message)."
    )
    task_time_limit_s: int = Field(default=6 * 3600, ge=10, description="Hard limit of one task.")
    queue: str = Field(default="tubes", min_length=1, description="Celery queue name.")
    embedded_worker: bool | None = Field(
        default=None, description="Start a worker inside `tubes serve`; default: only without REDIS_URL."
    )
    worker_concurrency: int | None = Field(default=None, ge=1)
    tube_parts: int | None = Field(
        default=None,
        ge=1,
        le=400,
        description="Celery tasks a tube job is split into, each solving its share of the subproblems in lock "
        "step (one simulation batch per round); default: the worker processes alive when the job is planned "
        "(the pools of every live worker), so that each process simulates whole batches.",
    )
    webhook_allowed_hosts: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Comma-separated hosts a job's webhook may call: exact names or addresses, or `*.example.org` "
        "for its subdomains; empty = webhooks are refused.",
    )
    webhook_allowed_networks: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Comma-separated networks (CIDR) a webhook host may resolve to although they are not public "
        "(loopback, private, link-local); by default only public addresses are called.",
    )
    webhook_secrets: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Comma-separated `team:secret` entries: the key each team's webhook bodies are signed with "
        "(HMAC-SHA256); a team without one cannot submit a webhook.",
    )
    webhook_max_attempts: int = Field(default=6, ge=1, le=20, description="Attempts per event before giving up.")
    webhook_backoff_s: float = Field(
        default=2.0, gt=0, le=3600, description="Wait before the first retry; doubled after every failed attempt."
    )
    webhook_timeout_s: float = Field(default=10.0, gt=0, le=120, description="Time allowed for one delivery.")
    tile_url: str = Field(
        default="https://tile.openstreetmap.org/{z}/{x}/{y}.png",
        description="Basemap tile URL template of the map page; empty = no basemap (grid and scale bar only).",
    )

    @field_validator(
        "api_keys",
        "cors_origins",
        "webhook_allowed_hosts",
        "webhook_allowed_networks",
        "webhook_secrets",
        mode="before",
    )
    @classmethod
    def _lists_from_commas(cls, value: Any) -> Any:
        return _split_commas(value)

    @field_validator("api_keys_file", mode="before")
    @classmethod
    def _empty_is_none(cls, value: Any) -> Any:
        # Compose files pass unset variables through as "": that means no file, not the current directory.
        return None if isinstance(value, str) and not value.strip() else value

    @field_validator("api_keys")
    @classmethod
    def _key_entries(cls, value: list[str]) -> list[str]:
        for entry in value:
            parse_key_entry(entry)  # raises ValueError naming the problem (never the key)
        return value

    @field_validator("webhook_allowed_networks")
    @classmethod
    def _networks(cls, value: list[str]) -> list[str]:
        import ipaddress

        for entry in value:
            ipaddress.ip_network(entry, strict=False)  # ValueError naming the entry
        return value

    @field_validator("webhook_secrets")
    @classmethod
    def _secrets(cls, value: list[str]) -> list[str]:
        for entry in value:
            team, sep, secret = entry.partition(":")
            if not sep or not _TEAM_NAME.fullmatch(team) or len(secret) < 16:
                # Never echo the entry: it holds a secret.
                raise ValueError("a webhook secret entry is team:secret, the secret at least 16 characters")
        return value

    def webhook_secret(self, team: str) -> str | None:
        """The secret ``team``'s webhook bodies are signed with (None: the team has none)."""
        for entry in self.webhook_secrets:
            name, _, secret = entry.partition(":")
            if name == team:
                return secret
        return None

    @property
    def job_heartbeat_s(self) -> float:
        """How often a running job (or part) writes its heartbeat: the configured interval, but at
        least three beats per timeout, so that one late beat never makes a live job look dead."""
        return min(self.heartbeat_interval_s, self.heartbeat_timeout_s / 3)

    @property
    def embedded(self) -> bool:
        """True when no broker server is configured and the SQLite broker is used."""
        return not self.redis_url

    @property
    def store_url(self) -> str:
        return self.database_url or f"sqlite:///{self.data_dir.resolve() / 'tubes.sqlite'}"

    @property
    def broker_url(self) -> str:
        # Embedded: a SQLite file read by kombu's SQLAlchemy transport (see app.jobs.EmbeddedTransport),
        # a broker that needs no server.
        return self.redis_url or f"sqlite:///{self.data_dir.resolve() / 'broker.sqlite'}"

    @property
    def result_backend(self) -> str:
        return self.redis_url or f"db+sqlite:///{self.data_dir.resolve() / 'results.sqlite'}"

    @property
    def run_embedded_worker(self) -> bool:
        return self.embedded if self.embedded_worker is None else self.embedded_worker


DEFAULT_TEAM = "default"
_TEAM_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


@dataclass(frozen=True)
class KeyEntry:
    """One accepted API key: the team it belongs to, and whether it sees every team's jobs."""

    team: str
    key: str
    admin: bool = False


def parse_key_entry(entry: str) -> KeyEntry:
    """``team:key``, ``team:key:admin`` or a bare ``key`` (team ``default``).

    Raises
    ------
    ValueError
        Naming what is wrong; the message never contains the key itself.
    """
    parts = entry.strip().split(":")
    if len(parts) == 1:
        team, key, flag = DEFAULT_TEAM, parts[0], ""
    elif len(parts) == 2:
        team, key, flag = parts[0], parts[1], ""
    elif len(parts) == 3:
        team, key, flag = parts
    else:
        raise ValueError("an API key entry is team:key or team:key:admin (keys cannot contain ':')")
    if not _TEAM_NAME.fullmatch(team):
        raise ValueError(f"team name {team[:64]!r} must be 1-64 letters, digits, '_', '.' or '-'")
    if flag not in ("", "admin"):
        raise ValueError(f"the third field of an API key entry of team {team!r} must be 'admin'")
    if not key:
        raise ValueError(f"an API key entry of team {team!r} has an empty key")
    return KeyEntry(team, key, flag == "admin")


def get_settings(**overrides: Any) -> Settings:
    """Build settings from the environment; keyword overrides win (used by tests and the CLI)."""
    return Settings(**overrides)


def ensure_api_keys(settings: Settings) -> tuple[Settings, str | None]:
    """Return settings that hold at least one API key, and the key generated for this run if any.

    With no key configured, writes must still be protected, so a random key is made up and the
    caller prints it once.
    """
    if settings.api_keys or settings.api_keys_file is not None:
        return settings, None
    key = secrets.token_urlsafe(24)
    return settings.model_copy(update={"api_keys": [key]}), key
