"""Bases of the spec models: what every field of every model obeys."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Any, TypeVar

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, Strict, ValidationError
from pydantic_core import InitErrorDetails, PydanticCustomError

from app.spec.errors import Loc, Problem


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


def described(description: str, *, min_length: int | None = None, **kwargs: Any) -> Any:
    """``Field`` with its description first (every spec field has one).

    ``min_length`` is checked on the raw list, before its items: pydantic's own check counts only the
    items that validated, and would add "too short" to every bad item's problem.
    """
    if min_length is not None:
        extra = dict(kwargs.pop("json_schema_extra", None) or {})
        kwargs["json_schema_extra"] = {**extra, "minItems": min_length}
        kwargs["min_length"] = None
    field: Any = Field(description=description, **kwargs)
    if min_length is not None:
        field.metadata.append(BeforeValidator(_at_least(min_length)))
    return field


def _at_least(n: int) -> Any:
    def check(value: Any) -> Any:
        if isinstance(value, list | tuple) and len(value) < n:
            raise PydanticCustomError(
                "too_short", "must have at least {n} item(s), got {got}", {"n": n, "got": len(value)}
            )
        return value

    return check


M = TypeVar("M", bound=BaseModel)


def require(model: M, ok: bool, loc: Loc, message: str) -> M:
    """``model`` when ``ok``; else one problem at ``loc`` (relative to the model), raised from a validator."""
    if not ok:
        raise_problems(type(model).__name__, [Problem(loc, message)])
    return model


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
