"""The engine's error type: every bad input names the field it is about (``app.spec.CaseError``)."""

from __future__ import annotations

from app.spec.errors import CaseError, Problem

__all__ = ["CaseError", "Problem"]
