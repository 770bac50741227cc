"""Physical plausibility limits of every number in a spec, each with the reason for it.

One table, :data:`LIMITS`, keyed by the field's dotted path (``[]`` for every list item). The models
use its entries as field metadata (``Annotated[float, LIMITS["capsule.mass_kg"]]``): the same object
checks the value, puts ``minimum``/``maximum`` into the JSON Schema and names the limit and its
reason in the error. The uncertainty box is held to the same limits (``app.spec.case``): every value
the box reaches must be a value the spec would accept.

Why limits at all: a value the engine can represent is not a value it can fly. A riser of 5e-324 m
or a capsule of 1e-320 kg passes a "> 0" check and then makes the mass matrix singular; a job must be
refused before it is queued, not fail in the worker. The lower bounds below sit where the two-body
equations stop being a parachute system; the upper bounds beyond anything flown, so that no real case
is refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pydantic import GetCoreSchemaHandler, GetJsonSchemaHandler
from pydantic.json_schema import JsonSchemaValue
from pydantic_core import PydanticCustomError, core_schema


@dataclass(frozen=True)
class Limit:
    """Closed interval [low, high] (open below when ``low_exclusive``) of a quantity in ``unit``.

    Used as ``Annotated`` metadata on a float or int field: the field's own type check runs first
    (strict, finite), then :meth:`check`.
    """

    low: float | None
    high: float | None
    unit: str
    reason: str
    low_exclusive: bool = False

    def contains(self, value: float) -> bool:
        """Whether ``value`` lies within the limit."""
        if not math.isfinite(value):
            return False
        if self.low is not None and (value <= self.low if self.low_exclusive else value < self.low):
            return False
        return self.high is None or value <= self.high

    def describe(self) -> str:
        """The interval as text, e.g. ``[1, 20000] kg`` or ``> 0 m``."""
        unit = f" {self.unit}" if self.unit else ""
        if self.high is None:
            return f"{'>' if self.low_exclusive else '>='} {_number(self.low)}{unit}"
        if self.low is None:
            return f"<= {_number(self.high)}{unit}"
        return f"{'(' if self.low_exclusive else '['}{_number(self.low)}, {_number(self.high)}]{unit}"

    def problem(self, value: float) -> str:
        """The message for a value outside the limit."""
        unit = f" {self.unit}" if self.unit else ""
        return f"{_number(value)}{unit} is outside {self.describe()}: {self.reason}"

    def check(self, value: Any) -> Any:
        if value is None:  # an optional field left out; its type check has already run
            return value
        if not self.contains(float(value)):
            raise PydanticCustomError("physical_limit", "{message}", {"message": self.problem(float(value))})
        return value

    def __get_pydantic_core_schema__(self, source: Any, handler: GetCoreSchemaHandler) -> core_schema.CoreSchema:
        return core_schema.no_info_after_validator_function(self.check, handler(source))

    def __get_pydantic_json_schema__(
        self, schema: core_schema.CoreSchema, handler: GetJsonSchemaHandler
    ) -> JsonSchemaValue:
        out = handler(schema)
        if self.low is not None:
            out["exclusiveMinimum" if self.low_exclusive else "minimum"] = self.low
        if self.high is not None:
            out["maximum"] = self.high
        return out


def _number(x: float | None) -> str:
    # Integers (counts, seeds) exactly; measurements in %g.
    return str(x) if isinstance(x, int) else f"{x:g}"


ALTITUDE = Limit(
    -500.0,
    80_000.0,
    "m",
    "altitudes are above sea level: the lowest ground is about 430 m below it (Dead Sea shore); no "
    "parachute opens above 50 km and the US Standard Atmosphere tables used here end near 86 km",
)
_STAGE_AREA = Limit(
    0.1,
    5000.0,
    "m2",
    "below 0.1 m2 (a pilot chute) a canopy carries nothing and its body degenerates; 5000 m2 is beyond "
    "the largest parachute clusters flown",
)
_RAMP_TIME = Limit(
    1e-3,
    120.0,
    "s",
    "the drag area ramps linearly over this time: under 1 ms it is a step the integrator cannot "
    "resolve (real canopies take 0.5 to 5 s); two minutes is longer than any inflation",
)
_OFFSET = Limit(
    -1e6,
    1e6,
    "m",
    "1000 km from the frame origin is another landing area: put the origin (latitude, longitude) there",
)
_DEGREES = Limit(-360.0, 360.0, "deg", "one full turn either way is every direction")
# One object per limit that several fields share: typing caches Annotated[float, limit] by equality.
_LATITUDE = Limit(-89.0, 89.0, "deg", "the local east-north frame degenerates at the poles")
_LONGITUDE = Limit(-180.0, 180.0, "deg", "WGS84 longitudes, east positive, one turn")
_SEED = Limit(0, 2**32 - 1, "", "numpy and SALib take unsigned 32-bit seeds")

#: Every limit of the spec, by dotted field path ("[]" stands for every item of a list).
LIMITS: dict[str, Limit] = {
    "spec_version": Limit(1, None, "", "the first version is 1; newer ones are migrated (app.spec.migrate)"),
    # -- capsule
    "capsule.mass_kg": Limit(
        1.0,
        20_000.0,
        "kg",
        "under 1 kg nothing is a reentry capsule (Hayabusa's, among the smallest, was about 17 kg) and the "
        "hinge equations lose their conditioning; 20 t is twice the heaviest capsule landed under "
        "parachutes (Orion, about 9 t)",
    ),
    "capsule.inertia_kgm2[]": Limit(
        1e-3,
        1e6,
        "kg m2",
        "a 1 kg body 5 cm in radius has about 1e-3 kg m2, below that the attitude's time constant is far "
        "under any step; a 20 t body 5 m across has about 6e4 kg m2",
    ),
    "capsule.cg_from_hinge_m": Limit(
        0.01,
        50.0,
        "m",
        "with the centre of mass on the hinge the capsule has no pendulum arm and the two-body system "
        "degenerates; 50 m is beyond any riser attachment (the capsule hangs from its back shell)",
    ),
    "capsule.drag_area_m2": Limit(
        0.0,
        1000.0,
        "m2",
        "0 neglects capsule aerodynamics (paper assumption 4); 1000 m2 is a parachute, not a capsule "
        "(a 5 m heat shield gives about 25 m2)",
    ),
    # -- parachute stages
    "stages[].trigger.value_s": Limit(
        0.0, 3600.0, "s", "seconds after the recovery sequence starts; no stage opens an hour later"
    ),
    "stages[].trigger.value_m": ALTITUDE,
    "stages[].drag_area_m2": _STAGE_AREA,
    "stages[].reefed_drag_area_m2": _STAGE_AREA,
    "stages[].inflation_time_s": _RAMP_TIME,
    "stages[].reefed_time_s": Limit(0.0, 600.0, "s", "reefing lines are cut within seconds to a minute"),
    "stages[].disreef_time_s": _RAMP_TIME,
    "stages[].canopy_mass_kg": Limit(
        0.1,
        1e6,
        "kg",
        "the canopy body's mass and inertia enter the 9x9 system and must not vanish (a pilot chute weighs "
        "about 0.1 kg; lighter canopies make the step size collapse); the top keeps the "
        "analytic pendulum check (a canopy 1000 times the capsule) expressible, real canopies weigh 1 to "
        "300 kg",
    ),
    "stages[].riser_length_m": Limit(
        0.1,
        500.0,
        "m",
        "a canopy on the hinge has no moment arm and its rotation equations become singular; 500 m is "
        "longer than any riser plus suspension lines",
    ),
    "stages[].porosity": Limit(0.0, 0.6, "", "the added-mass fit covers solid to ribbon canopies, 0 to 0.6"),
    "stages[].pitch_damping_cmq": Limit(
        -50.0, 0.0, "per rad", "positive Cmq feeds the swing; published canopy values lie well above -50"
    ),
    "stages[].normal_force_factor": Limit(
        0.0, 5.0, "", "a fraction of the drag-only normal force; 5 times is beyond any measured canopy"
    ),
    "stages[].transverse_added_mass_ratio": Limit(
        0.0, 5.0, "", "a33 / a11 of canopies lies between 0.3 and 2; 5 leaves room for odd shapes"
    ),
    # -- deployment
    "deployment.altitude_m": ALTITUDE,
    "deployment.speed_mps": Limit(0.0, 1000.0, "m/s", "no parachute is deployed above Mach 3"),
    "deployment.flight_path_angle_deg": Limit(
        -90.0, 90.0, "deg", "angle below the horizontal: from straight up (-90) to straight down (90)"
    ),
    "deployment.heading_deg": _DEGREES,
    "deployment.latitude_deg": _LATITUDE,
    "deployment.longitude_deg": _LONGITUDE,
    "deployment.east_offset_m": _OFFSET,
    "deployment.north_offset_m": _OFFSET,
    # -- tracked state (issue 14)
    "state.time_s": Limit(0.0, 86_400.0, "s", "seconds after deployment; a descent under parachutes lasts minutes"),
    "state.latitude_deg": _LATITUDE,
    "state.longitude_deg": _LONGITUDE,
    "state.altitude_m": ALTITUDE,
    "state.velocity_enu_mps[]": Limit(
        -1000.0, 1000.0, "m/s", "no parachute flies above Mach 3 (the deployment speed's limit), in any direction"
    ),
    "state.time_in_stage_s": Limit(
        0.0, 86_400.0, "s", "seconds since the attached stage was triggered, at most the time since deployment"
    ),
    "state.half_widths.position_m": Limit(
        0.0, 100_000.0, "m", "radar and beacon fixes are good to metres or hundreds of metres; 100 km is no fix"
    ),
    "state.half_widths.velocity_mps": Limit(
        0.0, 200.0, "m/s", "a tracked velocity is good to a few m/s; 200 m/s is the whole descent speed range"
    ),
    "ground_altitude_m": Limit(-500.0, 9000.0, "m", "from the Dead Sea shore (-430 m) to above Everest (8849 m)"),
    # -- environment
    "atmosphere.density_scale": Limit(
        0.1,
        3.0,
        "",
        "the day's density departs from the standard by tens of percent, never by a factor of 10 or 3",
    ),
    "atmosphere.altitudes_m[]": ALTITUDE,
    "atmosphere.density_kg_m3[]": Limit(
        1e-6,
        2.0,
        "kg/m3",
        "the densest air on Earth (about 1.6 kg/m3: -60 C at 1080 hPa) is under 2; below 1e-6 kg/m3 (about "
        "90 km up) no canopy carries anything and the table holds vacuum",
    ),
    "atmosphere.temperature_k[]": Limit(
        100.0,
        350.0,
        "K",
        "the coldest air below 80 km (the polar summer mesopause, about 130 K) and the hottest surface air "
        "measured (330 K, Death Valley), with a margin",
    ),
    "atmosphere.pressure_pa[]": Limit(
        1e-3,
        120_000.0,
        "Pa",
        "the highest sea-level pressure measured is 108,480 Pa (Agata, 1968), about 106,000 Pa on the Dead "
        "Sea shore; at 80 km the pressure is about 1 Pa",
    ),
    "wind.altitudes_m[]": ALTITUDE,
    "wind.speed_mps[]": Limit(
        0.0, 150.0, "m/s", "above 150 m/s (jet-stream record about 110 m/s) is outside any recovery weather"
    ),
    "wind.direction_from_deg[]": _DEGREES,
    # -- uncertainty (each half width is also held to the limits of what it perturbs)
    "uncertainty[].half_width": Limit(0.0, 1e6, "", "in the parameter's unit; 0 pins the parameter"),
    "uncertainty[].sigma": Limit(
        0.0, 1e6, "", "the Gaussian's standard deviation must be positive", low_exclusive=True
    ),
    # -- physics switches and integrator
    "model.hinge_damping_nms": Limit(
        0.0,
        1000.0,
        "N m s",
        "CE-5 uses 20; beyond 1000 N m s the hinge is nearly rigid, which the hinged model does not "
        "represent, and the step size collapses (3000 N m s costs 20 times the CE-5 steps)",
    ),
    "integrator.rtol": Limit(1e-13, 1e-2, "", "between double precision round-off and a useless 1 % error"),
    "integrator.atol_m": Limit(1e-9, 100.0, "m", "between round-off at 10 km and an error of a ring's width"),
    "integrator.max_step_s": Limit(
        1e-4, 60.0, "s", "a step cap below 0.1 ms only burns steps; over 60 s misses stages"
    ),
    "integrator.max_time_s": Limit(1.0, 86_400.0, "s", "a descent under parachutes lasts minutes, not a day"),
    # -- job settings
    "job.seed": _SEED,
    "job.mc_seed": _SEED,
    "job.altitudes_m[]": ALTITUDE,
    "job.n": Limit(
        0,
        10_000_000,
        "",
        "10 million descents is a day of a large cluster; the job's kind narrows it (see job.n of each kind)",
    ),
    "job.budget": Limit(1, 100_000_000, "simulations", "the most any job may run; the server caps it lower"),
    "job.population": Limit(
        10,
        1000,
        "",
        "below 10 weight vectors are too few for a front; above 1000 one subproblem costs more than a "
        "paper-settings tube",
    ),
    "job.generations": Limit(1, 1000, "", "the paper runs 100; 1000 is ten times its effort"),
    "job.n_angles": Limit(8, 100_000, "", "vertices of the common angular grid of the rings"),
    "job.tolerance_m": Limit(
        0.1,
        10_000.0,
        "m",
        "below 0.1 m the engine's own landing error (about 0.05 m against a converged run) is the limit; "
        "above 10 km nothing would be refined",
    ),
    # -- job settings of one kind (checked when the job is resolved)
    "job.n@montecarlo": Limit(1, 10_000_000, "runs", "a Monte Carlo job needs at least one sampled run"),
    "job.n@sensitivity": Limit(2, 1_048_576, "", "Sobol' base count N: a power of two, from 2 to 2^20"),
    "job.n@tube": Limit(0, 200_000, "runs", "the tube's Monte Carlo check (0 skips it)"),
}


#: Densest material a capsule could be made of (tungsten, 19,300 kg/m3): no body of mass m has a
#: principal moment below that of a tungsten ball of mass m, 0.4 m r^2.
DENSEST_MATERIAL_KG_M3 = 19_300.0
#: Largest capsule radius (Orion's heat shield is 5.0 m across): a principal moment of a body that
#: fits in this radius is at most m r^2.
LARGEST_CAPSULE_RADIUS_M = 2.5
#: Shortest time in which the hinge damper may stop the capsule's swing, (I + m l^2) / c: a faster
#: damper is a rigid joint, which the hinged model does not represent, and the step size collapses.
MIN_HINGE_DAMPING_TIME_S = 0.05
#: Most steps one descent may need at the step cap: the integrator stops a run after 2,000,000 steps
#: (app.engine.integrate), so max_time_s / max_step_s beyond it can never be flown to the end.
MAX_STEPS_PER_RUN = 2_000_000

#: Most hazard zones of one job: a recovery area's villages, roads and lakes number tens to hundreds;
#: each zone is tested against every ring and every Monte Carlo landing, so the count bounds the work.
MAX_ZONES = 1000
#: Most positions of one zone (all its rings): a village outline needs tens, a lake shore a few
#: thousand; beyond that the zone should be simplified before it is sent.
MAX_ZONE_VERTICES = 10_000
#: Longest webhook URL accepted: the de facto limit of browsers and proxies (about 2,000
#: characters); a callback needs a host and a path, not a payload in its query.
WEBHOOK_URL_MAX_CHARS = 2000
#: Longest JSON text of one provenance object (``wind.provenance``, ``atmosphere.provenance``): it is
#: documentation carried into every result of the job, so it must stay small beside the rings; the
#: importer's record of a 5,000-level sounding (every dropped level named) is under 30 kB.
MAX_PROVENANCE_CHARS = 100_000
#: Most rows of a tabulated profile (wind or atmosphere): the importer keeps at most 300 measured
#: levels and adds at most 160 rows below and above them (app.winds.density); 500 rows cover 0 to 50 km
#: every 100 m, finer than any descent needs.
MAX_PROFILE_ROWS = 500

#: Every rule that bounds one field by others, by the path it is reported at, with its reason.
CROSS_FIELD_RULES: dict[str, str] = {
    "capsule.inertia_kgm2[]": (
        "each moment between that of a tungsten ball of the capsule's mass (0.4 m r^2) and m (2.5 m)^2, "
        "and no moment above the sum of the other two (a rigid body)"
    ),
    "model.hinge_damping_nms": (
        f"(I_transverse + m cg_from_hinge^2) / c >= {MIN_HINGE_DAMPING_TIME_S} s: the damper may not stop "
        "the swing faster (a rigid joint is not a hinge)"
    ),
    "integrator.max_step_s": f"max_time_s / max_step_s <= {MAX_STEPS_PER_RUN} (the integrator's step cap)",
    "stages[0].trigger": "the first stage is triggered at time 0 (it starts the simulation)",
    "stages[].trigger.value_s": "time triggers do not decrease along the stage list",
    "stages[].trigger.value_m": "ground < altitude trigger < deployment altitude",
    "stages[].reefed_drag_area_m2": "reefed <= full drag area",
    "deployment.altitude_m": "above the ground",
    "wind.altitudes_m[]": "strictly increasing; speed_mps and direction_from_deg of the same length",
    "atmosphere.altitudes_m[]": (
        "a profile: strictly increasing, density_kg_m3 (and temperature_k, pressure_pa when given) of the "
        "same length; it spans the flight, from at or below the ground to at or above the highest deployment "
        "(the engine would hold the end values outside it)"
    ),
    "uncertainty[].name": "each parameter listed once; its unit is the registry's",
    "uncertainty[].half_width": (
        "for a job that varies it, every value the box reaches stays within the limit of what it "
        "perturbs (angles: half width <= 180 deg; percentages <= 100 %; the lowest deployment above the "
        "ground)"
    ),
    "integrator.max_time_s": (
        "montecarlo, sensitivity and tube jobs: the nominal descent (u = 0) lands within max_time_s (it is "
        "flown once when the job is submitted)"
    ),
    "job.parameters[]": "names from the case's uncertainty list, each once",
    "job.altitudes_m[]": "ground <= h < lowest deployment, each once",
    "state.stage": "the name of one of the case's stages",
    "state.altitude_m": "above the ground and not above the deployment altitude",
    "state.time_s": "exactly one of time_s and utc; time_in_stage_s not longer than the time since deployment",
    "job.zones.features[].geometry": (
        "a valid polygon (shapely is_valid: no self-intersection, holes inside), rings closed with at least "
        f"4 positions, at most {MAX_ZONE_VERTICES} positions per zone"
    ),
    "job.zones.features[].properties.name": "unique within the job",
    "job.webhook.url": (
        "its host is on the server's allow-list (TUBES_WEBHOOK_ALLOWED_HOSTS) and resolves only to public "
        "addresses (or to networks the server allows, TUBES_WEBHOOK_ALLOWED_NETWORKS): the server must not be "
        "made to call anything else; the submitting team has a webhook secret (TUBES_WEBHOOK_SECRETS)"
    ),
}


def limit(path: str) -> Limit:
    """The limit of a field; a KeyError at import time if the table and the models disagree."""
    return LIMITS[path]
