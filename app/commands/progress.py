"""The rich progress bar every long command shows on stderr."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from app.engine.descent_model import Progress as ProgressCallback


@contextmanager
def progress_bar(console: Console, label: str) -> Iterator[ProgressCallback]:
    """A bar from 0 to 1; yields the engine's ``progress(fraction, stage)`` callback that moves it."""
    columns = (
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>5.1f} %"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=console, transient=False) as bar:
        task = bar.add_task(label, total=1.0)

        def update(fraction: float, stage: str) -> None:
            bar.update(task, completed=max(0.0, min(1.0, fraction)), description=stage)

        yield update
