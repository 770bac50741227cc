"""`tubes serve`: the REST API and, with no broker configured, an embedded worker."""

from __future__ import annotations

from typing import Annotated

import typer


def serve(
    host: Annotated[str, typer.Option(help="Interface to listen on.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port.", min=1, max=65535)] = 8000,
) -> None:
    """Start the API (and an embedded worker when REDIS_URL is not set)."""
    from app.server import run

    run(host, port)


def register(app: typer.Typer) -> None:
    app.command("serve")(serve)
