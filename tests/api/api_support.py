"""Constants and helpers shared by the API tests and their conftest (a module of its own: `conftest`
is ambiguous when several test directories are collected together)."""

from __future__ import annotations

from datetime import timedelta

from sqlalchemy import update

from app.store import JobRow, JobStore, utcnow

API_KEY = "api-test-key"
AUTH = {"Authorization": f"Bearer {API_KEY}"}
PG_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/test"


def age_heartbeat(store: JobStore, job_id: str, seconds: float) -> None:
    """Move the job's heartbeat ``seconds`` into the past, as if its worker had gone quiet."""
    with store.engine.begin() as conn:
        aged = utcnow() - timedelta(seconds=seconds)
        conn.execute(update(JobRow).where(JobRow.id == job_id).values(heartbeat_at=aged))


#: A tracked state of the CE-5 capsule under its main canopy at 5 km (spec.state, issue 14).
TRACKED_STATE = {
    "time_s": 150.0,
    "latitude_deg": 42.08,
    "longitude_deg": 111.55,
    "altitude_m": 5000.0,
    "velocity_enu_mps": [8.0, 3.0, -9.5],
    "stage": "main",
    "time_in_stage_s": 130.0,
    "half_widths": {"position_m": 50.0, "velocity_mps": 1.0},
}
