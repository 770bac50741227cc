"""Which altitudes a job may ask for: the one rule, and the paper's defaults.

The rule: an altitude ``h`` (metres above sea level) is usable when ``ground <= h < lowest
deployment``, the lowest deployment being the nominal deployment altitude minus the half width of
``deployment_altitude_m`` when the job varies it. Every descent in the box then crosses ``h`` (the
ground itself is the landing). Monte Carlo, Sobol and the tube all use it.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence
from typing import Any

from app.spec.errors import CaseError, Loc, Problem

#: The paper's five altitudes (section 5.1), metres above sea level.
PAPER_ALTITUDES_M: tuple[float, ...] = (9000.0, 7000.0, 5000.0, 3000.0, 1000.0)


def altitude_window_m(model: Any, varied: Collection[str]) -> tuple[float, float]:
    """``(ground, top)``: usable altitudes are ``ground <= h < top`` (metres above sea level).

    Parameters
    ----------
    model : Case or any descent model
        Gives ``ground_altitude_m``, ``deployment.altitude_m`` and ``uncertainty``.
    varied : collection of str
        Names of the parameters the job varies; a varied deployment altitude lowers ``top``.
    """
    ground = float(model.ground_altitude_m)
    top = float(model.deployment.altitude_m)
    for p in model.uncertainty:
        if p.name == "deployment_altitude_m" and p.name in varied:
            top -= float(p.half_width)
    # A descent from a tracked state starts at its altitude (stand-in maps have no state).
    state = getattr(model, "state", None)
    if state is not None:
        top = float(state.altitude_m)
        for p in model.uncertainty:
            if p.name == "state_up_m" and p.name in varied:
                top -= float(p.half_width)
    return ground, top


def resolve_altitudes(
    model: Any, altitudes_m: Sequence[float] | None, varied: Collection[str], where: Loc = ("altitudes_m",)
) -> tuple[float, ...]:
    """The job's altitudes, highest first; None takes the paper's altitudes within the window.

    Raises
    ------
    CaseError
        Every altitude outside the window (``altitudes_m[i]``), repeated, or not a number; or, with
        None, no paper altitude in the window (``altitudes_m``). Located under ``where``.
    """
    ground, top = altitude_window_m(model, varied)
    start = "tracked state" if getattr(model, "state", None) is not None else "deployment"
    window = f"[{ground:g}, {top:g}) m (from the ground up to the lowest {start} altitude)"
    if altitudes_m is None:
        picked = [h for h in PAPER_ALTITUDES_M if ground <= h < top]
        if not picked:
            raise CaseError.of([Problem(where, f"none of the paper's altitudes lies in {window}")])
        return tuple(sorted(picked, reverse=True))
    if isinstance(altitudes_m, str) or not isinstance(altitudes_m, Sequence) or len(altitudes_m) == 0:
        raise CaseError.of([Problem(where, f"must be a non-empty list of altitudes in metres, got {altitudes_m!r}")])
    problems: list[Problem] = []
    values: list[float] = []
    for i, h in enumerate(altitudes_m):
        try:
            v = float(h)
        except (TypeError, ValueError):
            problems.append(Problem((*where, i), f"must be a number, got {h!r}"))
            continue
        if isinstance(h, bool) or not math.isfinite(v) or not ground <= v < top:
            problems.append(Problem((*where, i), f"{h!r} m is outside the flight: every descent crosses {window}"))
        elif v in values:
            problems.append(Problem((*where, i), f"{h!r} m appears twice"))
        else:
            values.append(v)
    if problems:
        raise CaseError.of(problems)
    return tuple(sorted(values, reverse=True))
