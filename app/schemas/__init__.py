"""Pydantic request/response models: the only place that knows the HTTP shapes."""

from app.schemas.case import CaseSpec, JobSettings
from app.schemas.jobs import HealthPublic, JobCreate, JobKind, JobPublic, JobsPublic, JobStatus, ResultFormat

__all__ = [
    "CaseSpec",
    "HealthPublic",
    "JobCreate",
    "JobKind",
    "JobPublic",
    "JobSettings",
    "JobStatus",
    "JobsPublic",
    "ResultFormat",
]
