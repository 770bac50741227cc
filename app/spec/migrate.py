"""Where older spec documents become the current shape.

A document without ``spec_version`` is version 1 (every case written before the field existed). When
the shape changes, raise :data:`SPEC_VERSION`, add a function ``_from_N(data) -> data`` that turns a
version-N document into version N + 1, and register it in :data:`_STEPS`; :func:`migrate` runs them in
order. Validation then sees only the current shape, so no model carries old field names.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

SPEC_VERSION = 1
"""The current version of the spec's shape."""

_STEPS: dict[int, Callable[[dict[str, Any]], dict[str, Any]]] = {}
"""Version N -> the function that upgrades a version-N document to N + 1."""


def migrate(data: dict[str, Any]) -> dict[str, Any]:
    """The document in the current shape (a new dict when anything changed; the input is not modified).

    A version that is not an int, or newer than this code knows, is left for validation to refuse.
    """
    version = data.get("spec_version", 1)
    if isinstance(version, bool) or not isinstance(version, int):
        return data
    while version < SPEC_VERSION and version in _STEPS:
        data = {**_STEPS[version](data), "spec_version": version + 1}
        version += 1
    return data
