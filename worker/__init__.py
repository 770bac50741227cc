"""Celery workers: thin tasks that load a job from the store, run the engine and store the result."""
