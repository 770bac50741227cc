"""The worker's Celery app, built from settings on first access.

``celery -A worker.celery_app worker`` looks up the module attribute ``app``; a module-level
``__getattr__`` builds it then, so importing this module reads no settings and opens nothing.
"""

from __future__ import annotations

from typing import Any

from celery import Celery

from app.config import Settings, get_settings
from app.jobs import make_celery


def create_celery_app(settings: Settings | None = None) -> Celery:
    """The worker app: the shared configuration plus the task module."""
    settings = settings or get_settings()
    app = make_celery(settings, main="tubes-worker", include=["worker.tasks"])
    if settings.worker_concurrency:
        app.conf.worker_concurrency = settings.worker_concurrency
    app.set_current()
    return app


def __getattr__(name: str) -> Any:
    if name in ("app", "celery"):
        built = create_celery_app()
        globals()["app"] = globals()["celery"] = built
        return built
    raise AttributeError(name)
