"""The engine's error type: every bad input names the field it is about."""

from __future__ import annotations


class CaseError(ValueError):
    """A case, spec or setting that cannot be used.

    Attributes
    ----------
    field : dotted path of the offending value, e.g. ``"stages[1].drag_area_m2"``.
    message : what is wrong with it.
    """

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message
