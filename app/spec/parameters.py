"""The uncertain parameters the engine knows (Table 1 of the paper), defined once.

Each entry says the unit of its deviation u, what it perturbs and how, and which limit the perturbed
value must respect. The schema's name type (:data:`UncertainName`), the unit check, the box check and
the docs table all come from :data:`UNCERTAIN_PARAMETERS`; ``app.engine.uncertainty`` applies the
deviations (that is where a new parameter's physics goes).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from app.spec.limits import LIMITS

if TYPE_CHECKING:
    from app.spec.case import Case

Deviation = Literal["add", "percent", "rotate", "offset"]


@dataclass(frozen=True)
class UncertainDef:
    """One uncertain parameter.

    Attributes
    ----------
    unit : str
        Unit of the deviation u (and of its half width and sigma).
    deviation : {"add", "percent", "rotate", "offset"}
        base + u, base x (1 + u / 100), an angle turned by u degrees (any angle is a direction, so
        only the half width is bounded, by 180 degrees), or an offset of a tracked state's measured
        position or velocity (bounded by the state's half-width limits).
    perturbs : str
        Dotted path of the base value(s) in the case (``stages[-1]``: the last stage).
    description : str
        What it perturbs, for the docs and the JSON Schema.
    """

    unit: str
    deviation: Deviation
    perturbs: str
    description: str

    @property
    def limit(self) -> str:
        """Key in ``app.spec.limits.LIMITS`` that every perturbed value must respect ("" for angles)."""
        if self.deviation in ("rotate", "offset"):
            return ""
        key = re.sub(r"\[-?\d+\]", "[]", self.perturbs)
        return key if key in LIMITS else f"{key}[]"

    def base(self, case: Case) -> tuple[float, ...]:
        """The base values of a case that the deviation moves."""
        node: Any = case
        for part in self.perturbs.split("."):
            name, _, index = part.partition("[")
            node = getattr(node, name)
            if index:
                node = node[int(index.rstrip("]"))]
        return tuple(node) if isinstance(node, tuple) else (float(node),)


UNCERTAIN_PARAMETERS: dict[str, UncertainDef] = {
    "wind_direction_deg": UncertainDef("deg", "rotate", "wind.direction_from_deg", "Wind direction offset."),
    "wind_speed_pct": UncertainDef("%", "percent", "wind.speed_mps", "Wind speed scale, percent."),
    "density_pct": UncertainDef("%", "percent", "atmosphere.density_scale", "Air density scale, percent."),
    "deployment_altitude_m": UncertainDef("m", "add", "deployment.altitude_m", "Deployment altitude offset."),
    "drag_area_m2": UncertainDef("m2", "add", "stages[-1].drag_area_m2", "Main (last) canopy's drag area offset."),
    "east_offset_m": UncertainDef("m", "add", "deployment.east_offset_m", "East offset of the deployment point."),
    "speed_mps": UncertainDef("m/s", "add", "deployment.speed_mps", "Deployment ground speed offset."),
    "mass_kg": UncertainDef("kg", "add", "capsule.mass_kg", "Capsule mass offset."),
    "flight_path_angle_deg": UncertainDef("deg", "rotate", "deployment.flight_path_angle_deg", "Flight-path offset."),
    "heading_deg": UncertainDef("deg", "rotate", "deployment.heading_deg", "Deployment heading offset."),
    # A tracked state's measurement uncertainty (app.spec.state): offsets of its position and velocity.
    "state_east_m": UncertainDef("m", "offset", "state.longitude_deg", "Tracked state's east position offset."),
    "state_north_m": UncertainDef("m", "offset", "state.latitude_deg", "Tracked state's north position offset."),
    "state_up_m": UncertainDef("m", "offset", "state.altitude_m", "Tracked state's altitude offset."),
    "state_v_east_mps": UncertainDef("m/s", "offset", "state.velocity_enu_mps", "Tracked state's east velocity."),
    "state_v_north_mps": UncertainDef("m/s", "offset", "state.velocity_enu_mps", "Tracked state's north velocity."),
    "state_v_up_mps": UncertainDef("m/s", "offset", "state.velocity_enu_mps", "Tracked state's up velocity offset."),
}
"""Name -> definition, in the paper's order. The drag area's reefed area keeps its ratio to the full one."""

PARAMETER_NAMES: tuple[str, ...] = tuple(UNCERTAIN_PARAMETERS)

#: What a tracked state replaces: the parameters of the deployment, which a descent from the state
#: has left behind (app.engine.simulation.StartState ignores them).
DEPLOYMENT_PARAMETERS: tuple[str, ...] = (
    "deployment_altitude_m",
    "east_offset_m",
    "speed_mps",
    "flight_path_angle_deg",
    "heading_deg",
)
#: The tracked state's measurement uncertainty, name -> unit (position east/north/up, velocity
#: east/north/up), in the order the engine reads them (app.engine.live.state).
STATE_PARAMETERS: dict[str, str] = {name: UNCERTAIN_PARAMETERS[name].unit for name in PARAMETER_NAMES
                                    if UNCERTAIN_PARAMETERS[name].deviation == "offset"}  # fmt: skip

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
