"""The Case the engine simulates, and where cases come from.

The Case *is* the spec model (``app.spec.Case``): one definition of every field, its unit, its limit
and its description, shared with the API, the CLI and the docs. This module adds what only the engine
has: the built-in cases shipped in ``app/engine/cases`` and :func:`load_case`.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

from app.spec import Case, CaseError, UncertainParameter

# The parts of a Case (Capsule, Stage, Wind, ...) are in app.spec.
__all__ = ["Case", "CaseError", "UncertainParameter", "builtin_case_path", "load_case", "read_json"]


def builtin_case_path(name: str) -> Path:
    """Path of a case file shipped in app/engine/cases."""
    return Path(str(resources.files("app.engine") / "cases" / f"{name}.json"))


def read_json(source: str | Path) -> Any:
    """The JSON document of a built-in case name ("ce5") or a file path; CaseError naming ``case``."""
    text = str(source)
    path = Path(text)
    if not path.suffix and not path.exists():
        path = builtin_case_path(text)
        if not path.exists():
            raise CaseError("case", f"no built-in case named {text!r}")
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise CaseError("case", f"file not found: {path}") from None
    except json.JSONDecodeError as exc:
        raise CaseError("case", f"{path} is not valid JSON: {exc}") from None


def load_case(source: str | Path | dict[str, Any]) -> Case:
    """Load a Case from a built-in name ("ce5"), a JSON file path, or a dictionary.

    A ``job`` object in the input is left out (job settings are the job's: ``app.spec.Spec``).

    Raises
    ------
    CaseError
        Every problem of the case (``field`` names the first), or ``case`` for a missing file.
    """
    data = source if isinstance(source, dict) else read_json(source)
    if isinstance(data, dict) and "job" in data:
        data = {k: v for k, v in data.items() if k != "job"}
    return Case.from_dict(data)
