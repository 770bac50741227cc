"""The one error type of a spec that cannot be used: every problem named by its dotted path.

It lives in the spec layer (the engine re-exports it as ``app.engine.CaseError``) so that the models,
the engine's own checks and the resolution of a job all raise the same thing, and the API and the CLI
turn it into the same paths: the API as pydantic's ``loc`` lists, the CLI as ``spec.wind.foo``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from pydantic import ValidationError

Loc = tuple[str | int, ...]


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a spec: where (``loc``, as pydantic locates it), what, and its error type."""

    loc: Loc
    message: str
    kind: str = "value_error"

    @property
    def field(self) -> str:
        """The dotted path, e.g. ``stages[1].drag_area_m2``."""
        return dotted(self.loc)


def dotted(loc: Sequence[str | int]) -> str:
    """``("stages", 1, "drag_area_m2")`` -> ``"stages[1].drag_area_m2"``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def field_to_loc(field: str) -> Loc:
    """``"stages[1].trigger.value_m"`` -> ``("stages", 1, "trigger", "value_m")``; the inverse of :func:`dotted`."""
    loc: list[str | int] = []
    for part in field.replace("]", "").split("."):
        name, *indices = part.split("[")
        if name:
            loc.append(name)
        loc.extend(int(i) for i in indices if i.strip().lstrip("-").isdigit())
    return tuple(loc)


class CaseError(ValueError):
    """A case, spec or setting that cannot be used.

    Attributes
    ----------
    field : str
        Dotted path of the (first) offending value, e.g. ``"stages[1].drag_area_m2"``.
    message : str
        What is wrong with it.
    problems : tuple of Problem
        Every problem found (the first is ``field``/``message``); a model validation reports all of
        them at once.
    """

    def __init__(self, field: str, message: str, problems: Sequence[Problem] | None = None) -> None:
        self.field = field
        self.message = message
        self.problems: tuple[Problem, ...] = tuple(problems) if problems else (Problem(field_to_loc(field), message),)
        more = f" (and {len(self.problems) - 1} more)" if len(self.problems) > 1 else ""
        super().__init__(f"{field}: {message}{more}")

    @staticmethod
    def of(problems: Iterable[Problem]) -> CaseError:
        """One error carrying several problems (at least one)."""
        found = tuple(problems)
        return CaseError(found[0].field, found[0].message, found)

    @staticmethod
    def from_validation(exc: ValidationError, prefix: Loc = ()) -> CaseError:
        """A pydantic ValidationError as a CaseError, every location under ``prefix``."""
        return CaseError.of(problems_of(exc, prefix))

    def under(self, prefix: Loc) -> CaseError:
        """The same problems, located under ``prefix`` (e.g. ``("job",)``)."""
        return CaseError.of(Problem((*prefix, *p.loc), p.message, p.kind) for p in self.problems)


def problems_of(exc: ValidationError, prefix: Loc = ()) -> list[Problem]:
    """Every error of a pydantic ValidationError as a Problem located under ``prefix``."""
    out = []
    for err in exc.errors(include_url=False, include_input=False):
        loc = tuple(p if isinstance(p, int | str) else str(p) for p in err.get("loc", ()))
        out.append(Problem((*prefix, *loc), str(err.get("msg", "invalid")), str(err.get("type", "value_error"))))
    return out
