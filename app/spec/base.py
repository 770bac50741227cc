"""Bases of the spec models: what every field of every model obeys."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError
from pydantic_core import InitErrorDetails, PydanticCustomError

from app.spec.errors import Problem


class SpecModel(BaseModel):
    """A spec model: frozen, unknown fields are errors, no type coercion, numbers finite.

    Strict mode means ``"300"`` is not a mass and ``true`` is not a number; an int is accepted where a
    float is wanted (JSON has one number type).
    """

    model_config = ConfigDict(
        extra="forbid", strict=True, allow_inf_nan=False, frozen=True, validate_default=False, populate_by_name=True
    )


class ResolvedModel(BaseModel):
    """What the service derived from a spec (a resolved job and its settings): frozen and exact, but
    read back from stored JSON, so lists become tuples without strict mode's complaint."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


def tuple_of(item: Any) -> Any:
    """A tuple field that accepts a JSON array (a list, in Python mode) of strictly checked items."""
    return Annotated[tuple[item, ...], Strict(False)]


def described(description: str, **kwargs: Any) -> Any:
    """``Field`` with its description first (every spec field has one)."""
    return Field(description=description, **kwargs)


def raise_problems(title: str, problems: Sequence[Problem]) -> None:
    """Raise every problem at once as one pydantic ValidationError (from inside a model validator).

    Locations are relative to the model; pydantic prefixes the model's own place in the document.
    """
    if not problems:
        return
    details = [
        InitErrorDetails(type=PydanticCustomError(p.kind, "{message}", {"message": p.message}), loc=p.loc, input=None)
        for p in problems
    ]
    raise ValidationError.from_exception_data(title, details)
