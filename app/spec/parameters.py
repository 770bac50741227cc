"""The uncertain parameters the engine knows (Table 1 of the paper), defined once.

Each entry says the unit of its deviation u, what it perturbs and how, and which limit the perturbed
value must respect. The schema's name type (:data:`UncertainName`), the unit check, the box check and
the docs table all come from :data:`UNCERTAIN_PARAMETERS`; ``app.engine.uncertainty`` applies the
deviations (that is where a new parameter's physics goes).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

Deviation = Literal["add", "percent", "rotate"]


@dataclass(frozen=True)
class UncertainDef:
    """One uncertain parameter.

    Attributes
    ----------
    unit : str
        Unit of the deviation u (and of its half width and sigma).
    description : str
        What it perturbs, for the docs and the JSON Schema.
    perturbs : str
        Dotted path of the base value(s) in the case.
    deviation : {"add", "percent", "rotate"}
        base + u, base x (1 + u / 100), or an angle turned by u degrees (any angle is a direction, so
        only the half width is bounded, by 180 degrees).
    limit : str
        Key in ``app.spec.limits.LIMITS`` that every perturbed value must respect ("" for angles).
    base : callable
        The base values of a case that the deviation moves.
    """

    unit: str
    description: str
    perturbs: str
    deviation: Deviation
    limit: str
    base: Callable[[Any], Sequence[float]]


UNCERTAIN_PARAMETERS: dict[str, UncertainDef] = {
    "wind_direction_deg": UncertainDef(
        "deg", "Rotation of the whole wind profile (direction FROM), degrees.", "wind.direction_from_deg",
        "rotate", "", lambda c: c.wind.direction_from_deg,
    ),
    "wind_speed_pct": UncertainDef(
        "%", "Wind speed scale, percent of the profile's speeds.", "wind.speed_mps",
        "percent", "wind.speed_mps[]", lambda c: c.wind.speed_mps,
    ),
    "density_pct": UncertainDef(
        "%", "Air density scale, percent of the atmosphere's density.", "atmosphere.density_scale",
        "percent", "atmosphere.density_scale", lambda c: (c.atmosphere.density_scale,),
    ),
    "deployment_altitude_m": UncertainDef(
        "m", "Deployment altitude offset, metres.", "deployment.altitude_m",
        "add", "deployment.altitude_m", lambda c: (c.deployment.altitude_m,),
    ),
    "drag_area_m2": UncertainDef(
        "m2", "Drag area of the last (main) canopy, m2; its reefed area keeps its ratio.", "stages[-1].drag_area_m2",
        "add", "stages[].drag_area_m2", lambda c: (c.stages[-1].drag_area_m2,),
    ),
    "east_offset_m": UncertainDef(
        "m", "East offset of the deployment point, metres.", "deployment.east_offset_m",
        "add", "deployment.east_offset_m", lambda c: (c.deployment.east_offset_m,),
    ),
    "speed_mps": UncertainDef(
        "m/s", "Deployment ground speed offset, m/s.", "deployment.speed_mps",
        "add", "deployment.speed_mps", lambda c: (c.deployment.speed_mps,),
    ),
    "mass_kg": UncertainDef(
        "kg", "Capsule mass offset, kg.", "capsule.mass_kg",
        "add", "capsule.mass_kg", lambda c: (c.capsule.mass_kg,),
    ),
    "flight_path_angle_deg": UncertainDef(
        "deg", "Deployment flight-path angle offset, degrees.", "deployment.flight_path_angle_deg",
        "rotate", "", lambda c: (c.deployment.flight_path_angle_deg,),
    ),
    "heading_deg": UncertainDef(
        "deg", "Deployment heading offset, degrees.", "deployment.heading_deg",
        "rotate", "", lambda c: (c.deployment.heading_deg,),
    ),
}  # fmt: skip
"""Name -> definition, in the paper's order."""

PARAMETER_NAMES: tuple[str, ...] = tuple(UNCERTAIN_PARAMETERS)

#: The six parameters the paper optimises (section 3, after the Sobol screening).
PAPER_PARAMETERS: tuple[str, ...] = (
    "wind_direction_deg",
    "wind_speed_pct",
    "density_pct",
    "deployment_altitude_m",
    "drag_area_m2",
    "east_offset_m",
)

if TYPE_CHECKING:
    UncertainName = str
else:
    # The Literal is built from the registry, so that the JSON Schema's enum is the registry.
    UncertainName = Literal[PARAMETER_NAMES]
