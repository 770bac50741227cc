"""The day's context of a result: where its wind and atmosphere came from, and its times in UTC.

Every job result carries ``provenance: {wind, atmosphere}`` (what the spec's ``wind.provenance`` and
``atmosphere.provenance`` say, as ``tubes wind import`` printed them, or what the spec's own tables
are when they carry none) and, when the spec gives ``deployment.utc``, the UTC time beside every
crossing time: ``time_s`` -> ``time_utc``, ``times_s`` -> ``times_utc``, ``time_earliest_s`` ->
``time_earliest_utc`` and so on for the keys in :data:`CROSSING_TIME_KEYS`. Durations
(``wall_time_s``, ``descent_time_s``, ``time_in_stage_s``, ...) are not times of day and keep
seconds only, which is why the keys are listed rather than matched by pattern.

Pure functions on JSON-ready dictionaries: the result builders of every kind (the worker's runners,
``TubeResult``, ``MonteCarloResult``) and the CLI call them on what they already built.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from datetime import datetime, timedelta
from typing import Any

from app.spec import Case, ProfileAtmosphere

#: Keys of seconds after deployment (t = 0 of the simulation) that are crossing times, each with the
#: key its UTC twin gets. A value may be a number, null, or a list of them.
CROSSING_TIME_KEYS: dict[str, str] = {
    "time_s": "time_utc",
    "times_s": "times_utc",
    "time_earliest_s": "time_earliest_utc",
    "time_nominal_s": "time_nominal_utc",
    "time_latest_s": "time_latest_utc",
}


def utc_text(start_utc: datetime, seconds: float | None) -> str | None:
    """ISO 8601 UTC text, to the millisecond, of ``seconds`` after ``start_utc``; None for a missing time."""
    if seconds is None or isinstance(seconds, bool) or not math.isfinite(float(seconds)):
        return None
    when = start_utc + timedelta(seconds=float(seconds))
    return when.strftime("%Y-%m-%dT%H:%M:%S.") + f"{when.microsecond // 1000:03d}Z"


def with_crossing_utc(node: Any, start_utc: datetime | None) -> Any:
    """A copy of a JSON-ready document with the UTC twin beside every crossing time, at any depth.

    Without a start time the document is returned unchanged (the times are only known relative to
    deployment).
    """
    if start_utc is None:
        return node
    if isinstance(node, Mapping):
        out: dict[str, Any] = {}
        for key, value in node.items():
            out[key] = with_crossing_utc(value, start_utc)
            twin = CROSSING_TIME_KEYS.get(key)
            if twin is not None and twin not in node:
                out[twin] = _utc_of(value, start_utc)
        return out
    if isinstance(node, list):
        return [with_crossing_utc(v, start_utc) for v in node]
    return node


def _utc_of(value: Any, start_utc: datetime) -> Any:
    if isinstance(value, list | tuple):
        return [_utc_of(v, start_utc) for v in value]
    return utc_text(start_utc, value) if isinstance(value, int | float) or value is None else None


def result_provenance(case: Case) -> dict[str, Any]:
    """``{"wind": ..., "atmosphere": ...}``: each the spec's provenance, or what the spec's table is."""
    wind = case.wind.provenance or {
        "source": "the spec's wind table (no provenance given)",
        "levels": len(case.wind.altitudes_m),
    }
    atm = case.atmosphere
    if atm.provenance is not None:
        atmosphere: dict[str, Any] = dict(atm.provenance)
    elif isinstance(atm, ProfileAtmosphere):
        atmosphere = {"source": "the spec's density profile (no provenance given)", "levels": len(atm.altitudes_m)}
    else:
        atmosphere = {"source": "US Standard Atmosphere 1976 (NOAA-S/T 76-1562)"}
    return {"wind": wind, "atmosphere": atmosphere}


def day_properties(case: Case) -> dict[str, Any]:
    """What every result and summary of a job on ``case`` carries: provenance and the deployment's UTC."""
    out: dict[str, Any] = {"provenance": result_provenance(case)}
    if case.deployment.utc is not None:
        out["deployment_utc"] = utc_text(case.deployment.utc, 0.0)
    return out


def with_day(case: Any, document: dict[str, Any]) -> dict[str, Any]:
    """A result document with the day's context: a FeatureCollection gets it in its ``properties``,
    any other document (a summary, metrics.json) at its top level; crossing times get their UTC twins.

    ``case`` may be a stand-in descent model (``app.engine.reach.LinearMap``): it has no day, and the
    document is returned as it is.
    """
    if not isinstance(case, Case):
        return document
    day = day_properties(case)
    if document.get("type") == "FeatureCollection":
        doc = {**document, "properties": {**(document.get("properties") or {}), **day}}
    else:
        doc = {**document, **day}
    return dict(with_crossing_utc(doc, case.deployment.utc))
