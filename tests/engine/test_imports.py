"""The engine stays a numeric core: no web, queue or database framework, nothing of `app` but the spec."""

from __future__ import annotations

import subprocess
import sys

FRAMEWORKS = "{'fastapi','celery','pydantic_settings','sqlalchemy','starlette','redis','kombu','typer','worker'}"


def imported_after(statement: str, allowed_app_prefixes: tuple[str, ...]) -> list[str]:
    code = (
        "import sys, pkgutil, importlib\n"
        f"{statement}\n"
        f"bad = [m for m in sys.modules if m.split('.')[0] in {FRAMEWORKS}"
        f" or (m.startswith('app.') and not m.startswith({allowed_app_prefixes!r}))]\n"
        "print(bad)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return list(eval(out.stdout))  # a printed list of module names


def test_engine_imports_no_service_framework() -> None:
    every_module = (
        "import app.engine\n"
        "for m in pkgutil.walk_packages(app.engine.__path__, 'app.engine.'):\n"
        "    importlib.import_module(m.name)"
    )
    assert imported_after(every_module, ("app.engine", "app.spec")) == []


def test_the_spec_imports_neither_the_engine_nor_a_framework() -> None:
    every_module = (
        "import app.spec\n"
        "for m in pkgutil.walk_packages(app.spec.__path__, 'app.spec.'):\n"
        "    importlib.import_module(m.name)"
    )
    assert imported_after(every_module, ("app.spec",)) == []
