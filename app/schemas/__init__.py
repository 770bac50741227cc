"""Pydantic response models of the API; the request models are the spec's (``app.spec``)."""

from app.schemas.jobs import HealthPublic, JobPublic, JobsPublic, JobStatus, ResultFormat
from app.spec import JobCreate, JobKind

__all__ = [
    "HealthPublic",
    "JobCreate",
    "JobKind",
    "JobPublic",
    "JobStatus",
    "JobsPublic",
    "ResultFormat",
]
