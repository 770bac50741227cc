"""The `tubes` command: one typer app whose sub-commands live in `app.commands`."""

from __future__ import annotations

import importlib

import typer

# Each module in app.commands exposes `register(app: typer.Typer) -> None`. Missing modules are
# skipped so that a partial checkout still gives a working CLI for what is there.
_COMMAND_MODULES = ("case", "uncertainty", "tube", "serve", "wind")


def build_app() -> typer.Typer:
    """Build the CLI (nothing runs at import)."""
    app = typer.Typer(no_args_is_help=True, add_completion=False, help=__doc__)
    for name in _COMMAND_MODULES:
        try:
            module = importlib.import_module(f"app.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"app.commands.{name}":
                raise
            continue
        module.register(app)
    return app


def main() -> None:
    """Console-script entry point."""
    build_app()()


if __name__ == "__main__":
    main()
