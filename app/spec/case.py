"""The Case: everything that defines one parachute-capsule descent problem, as typed models.

These models are the engine's ``Case`` (``app.engine.load_case`` returns one), the API's request
schema and the CLI's parser, and the docs table is generated from them. Every number carries its unit
in its name and a limit from ``app.spec.limits``; rules that need several fields (first stage at
t = 0, deployment above the ground, the uncertainty box inside the limits, ...) are model validators
that report every problem at once, each at its own dotted path.

Sequences are tuples (frozen all the way down; JSON arrays are accepted). A Case also satisfies the
engine's descent-model protocol (``simulate_batch``, ``nominal_track``, ``enu_to_lonlat``): the
analyses call those, and stand-in maps (``app.engine.reach.LinearMap``) provide their own.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Collection, Mapping, Sequence
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal, Self

from pydantic import (
    BeforeValidator,
    Field,
    ModelWrapValidatorHandler,
    Strict,
    ValidationError,
    ValidatorFunctionWrapHandler,
    WrapValidator,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from app.spec.base import SpecModel, described, raise_problems, require
from app.spec.errors import CaseError, Problem, problems_of
from app.spec.limits import (
    CROSS_FIELD_RULES,
    DENSEST_MATERIAL_KG_M3,
    LARGEST_CAPSULE_RADIUS_M,
    LIMITS,
    MAX_PROFILE_ROWS,
    MAX_PROVENANCE_CHARS,
    MAX_STEPS_PER_RUN,
    MIN_HINGE_DAMPING_TIME_S,
    Limit,
)
from app.spec.migrate import SPEC_VERSION, migrate
from app.spec.parameters import UNCERTAIN_PARAMETERS, UncertainName

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

    from app.engine.simulation import BatchResult

    FloatArray = npt.NDArray[np.float64]

Moment = Annotated[float, Strict(), LIMITS["capsule.inertia_kgm2[]"]]
WindAltitude = Annotated[float, Strict(), LIMITS["wind.altitudes_m[]"]]
WindSpeed = Annotated[float, Strict(), LIMITS["wind.speed_mps[]"]]
WindDirection = Annotated[float, Strict(), LIMITS["wind.direction_from_deg[]"]]
ProfileAltitude = Annotated[float, Strict(), LIMITS["atmosphere.altitudes_m[]"]]
ProfileDensity = Annotated[float, Strict(), LIMITS["atmosphere.density_kg_m3[]"]]
ProfileTemperature = Annotated[float, Strict(), LIMITS["atmosphere.temperature_k[]"]]
ProfilePressure = Annotated[float, Strict(), LIMITS["atmosphere.pressure_pa[]"]]


def table_problems(altitudes_m: Sequence[float], columns: Mapping[str, Sequence[float] | None]) -> list[Problem]:
    """A profile's rules: altitudes strictly increasing, every given column one value per altitude."""
    problems = [
        Problem(("altitudes_m", i + 1), f"{b:g} m does not lie above {a:g} m: altitudes must strictly increase")
        for i, (a, b) in enumerate(itertools.pairwise(altitudes_m))
        if b <= a
    ]
    n = len(altitudes_m)
    problems += [
        Problem((key,), f"has {len(values)} values for {n} altitudes: lists of equal length")
        for key, values in columns.items()
        if values is not None and len(values) != n
    ]
    return problems


def _json_document(value: Any) -> Any:
    # Provenance is carried verbatim into every result: it must be JSON (no NaN) and small.
    if not isinstance(value, dict):
        return value  # the dict type check names it
    try:
        text = json.dumps(value, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise PydanticCustomError("provenance_json", "must be a JSON object ({error})", {"error": str(exc)}) from None
    if len(text) > MAX_PROVENANCE_CHARS:
        raise PydanticCustomError(
            "provenance_size",
            "is {n} characters of JSON, more than {most}: provenance is carried into every result",
            {"n": len(text), "most": MAX_PROVENANCE_CHARS},
        )
    return value


#: Where a profile came from, as ``tubes wind import`` prints it (station or dataset, launch or valid
#: time, file SHA-256, what was interpolated, extrapolated or held). Documentation: the engine ignores it,
#: every result of the job carries it.
Provenance = Annotated[dict[str, Any], BeforeValidator(_json_document)]
_PROVENANCE = (
    "Where this profile comes from, as `tubes wind import` prints it (station or dataset, time, file SHA-256, "
    "what was interpolated or extrapolated); carried into every result, ignored by the engine."
)


def _utc(value: Any) -> Any:
    # Strict mode takes only datetime objects; a spec (JSON) carries ISO 8601 text. A zone is required:
    # a deployment time without one is ambiguous by up to a day.
    if isinstance(value, str):
        raw = value.strip()
        try:
            value = datetime.fromisoformat(raw[:-1] + "+00:00" if raw[-1:] in "Zz" else raw)
        except ValueError:
            raise PydanticCustomError(
                "utc_format", "{text!r} is not ISO 8601; expected e.g. 2020-12-16T17:30:00Z", {"text": value}
            ) from None
    if isinstance(value, datetime):
        if value.tzinfo is None or value.utcoffset() is None:
            raise PydanticCustomError(
                "utc_zone", "{text} has no zone: add Z (UTC) or an offset such as +08:00", {"text": value.isoformat()}
            )
        return value.astimezone(UTC)
    return value


class Capsule(SpecModel):
    """The reentry capsule, a rigid body hanging from the hinge (riser confluence) point.

    Body x is the symmetry axis from the hinge to the centre of mass.
    """

    mass_kg: Annotated[float, LIMITS["capsule.mass_kg"]] = described(
        "Capsule mass without the deployed canopy (packed canopies are added per stage), kg."
    )
    inertia_kgm2: Annotated[tuple[Moment, ...], Strict(False)] = described(
        "Principal moments of inertia about the centre of mass [axial, transverse, transverse], kg m2.",
        json_schema_extra={"minItems": 3, "maxItems": 3},
    )
    cg_from_hinge_m: Annotated[float, LIMITS["capsule.cg_from_hinge_m"]] = described(
        "Distance from the hinge to the centre of mass along the axis, m."
    )
    drag_area_m2: Annotated[float, LIMITS["capsule.drag_area_m2"]] = described(
        "Capsule drag area CdS, m2 (0 neglects capsule aerodynamics, paper assumption 4).", default=0.0
    )

    @field_validator("inertia_kgm2", mode="before")
    @classmethod
    def _three_moments(cls, value: Any) -> Any:
        # Checked before the items, so that a short list is one problem, not one per missing item.
        if isinstance(value, list | tuple) and len(value) != 3:
            raise PydanticCustomError(
                "three_moments",
                "must list 3 principal moments [axial, transverse, transverse], got {n}",
                {"n": len(value)},
            )
        return value

    @model_validator(mode="after")
    def _a_rigid_body(self) -> Self:
        moments = self.inertia_kgm2
        ball_m = (3.0 * self.mass_kg / (4.0 * math.pi * DENSEST_MATERIAL_KG_M3)) ** (1.0 / 3.0)
        low, high = 0.4 * self.mass_kg * ball_m**2, self.mass_kg * LARGEST_CAPSULE_RADIUS_M**2
        problems = []
        for i, x in enumerate(moments):
            others = sum(moments) - x
            if not low <= x <= high:
                problems.append(
                    Problem(("inertia_kgm2", i), f"{x:g} kg m2 is outside [{low:.3g}, {high:.3g}] kg m2 for a "
                            f"{self.mass_kg:g} kg capsule: {CROSS_FIELD_RULES['capsule.inertia_kgm2[]']}")
                )  # fmt: skip
            elif x > others * (1 + 1e-9):
                problems.append(
                    Problem(("inertia_kgm2", i), f"{x:g} kg m2 exceeds the sum of the other two moments "
                            f"({others:g}): no rigid body has these principal moments")
                )  # fmt: skip
        raise_problems("Capsule", problems)
        return self


_TRIGGER_KIND = "What deploys the stage: `time` (value_s after the start) or `altitude` (value_m, descending)."


class _Trigger(SpecModel):
    _value_field: ClassVar[str]

    @property
    def value(self) -> float:
        """The trigger value the engine reads: seconds after the start, or metres above sea level."""
        return float(getattr(self, self._value_field))


class TimeTrigger(_Trigger):
    """Deploy the stage a given time after the start of the recovery sequence."""

    _value_field: ClassVar[str] = "value_s"
    kind: Literal["time"] = described(_TRIGGER_KIND)
    value_s: Annotated[float, LIMITS["stages[].trigger.value_s"]] = described("Seconds after deployment start.")


class AltitudeTrigger(_Trigger):
    """Deploy the stage when descending through an altitude."""

    _value_field: ClassVar[str] = "value_m"
    kind: Literal["altitude"] = described(_TRIGGER_KIND)
    value_m: Annotated[float, LIMITS["stages[].trigger.value_m"]] = described("Altitude above sea level, m.")


Trigger = Annotated[TimeTrigger | AltitudeTrigger, Field(discriminator="kind")]


class Stage(SpecModel):
    """One parachute stage (drogue, main, ...); only one stage is attached at a time."""

    name: str = described("Label (default stage0, stage1, ... by position).", default="stage", max_length=100)
    trigger: Trigger = described("When the stage is deployed; the previous stage is released at that instant.")
    drag_area_m2: Annotated[float, LIMITS["stages[].drag_area_m2"]] = described("Fully open drag area CdS, m2.")
    reefed_drag_area_m2: Annotated[float, LIMITS["stages[].reefed_drag_area_m2"]] = described(
        "Drag area while reefed, m2 (default: drag_area_m2, no reefing).", default=None
    )
    inflation_time_s: Annotated[float, LIMITS["stages[].inflation_time_s"]] = described(
        "Time to inflate from 0 to the reefed drag area (linear ramp), s.", default=1.0
    )
    reefed_time_s: Annotated[float, LIMITS["stages[].reefed_time_s"]] = described("Time held reefed, s.", default=0.0)
    disreef_time_s: Annotated[float, LIMITS["stages[].disreef_time_s"]] = described(
        "Time to open from reefed to full (linear ramp), s.", default=1.0
    )
    canopy_mass_kg: Annotated[float, LIMITS["stages[].canopy_mass_kg"]] = described(
        "Canopy, lines and risers mass (carried packed in the capsule before deployment), kg."
    )
    porosity: Annotated[float, LIMITS["stages[].porosity"]] = described(
        "Geometric porosity (0..1); sets the added-mass coefficient.", default=0.1
    )
    riser_length_m: Annotated[float, LIMITS["stages[].riser_length_m"]] = described(
        "Hinge to canopy centre (pressure centre and centre of the added mass), m."
    )
    pitch_damping_cmq: Annotated[float, LIMITS["stages[].pitch_damping_cmq"]] = described(
        "Aerodynamic pitch damping derivative Cmq (negative damps), per rad.", default=-0.5
    )
    normal_force_factor: Annotated[float, LIMITS["stages[].normal_force_factor"]] = described(
        "Normal-force coefficient as a fraction of the drag-only value (1 = force along the relative flow).",
        default=1.0,
    )
    transverse_added_mass_ratio: Annotated[float, LIMITS["stages[].transverse_added_mass_ratio"]] = described(
        "a33 / a11, transverse over axial added mass.", default=0.5
    )

    @model_validator(mode="before")
    @classmethod
    def _no_reefing_by_default(cls, data: Any) -> Any:
        if isinstance(data, dict) and data.get("reefed_drag_area_m2") is None and "drag_area_m2" in data:
            return {**data, "reefed_drag_area_m2": data["drag_area_m2"]}
        return data

    @model_validator(mode="after")
    def _reefed_not_above_full(self) -> Self:
        reefed, full = self.reefed_drag_area_m2, self.drag_area_m2
        return require(
            self, reefed <= full, ("reefed_drag_area_m2",),
            f"{reefed:g} m2 exceeds the full drag area drag_area_m2 ({full:g} m2): reefing makes a canopy smaller",
        )  # fmt: skip


class Deployment(SpecModel):
    """State of the capsule at the start of the recovery sequence (first stage trigger time 0)."""

    altitude_m: Annotated[float, LIMITS["deployment.altitude_m"]] = described(
        "Altitude above sea level of the capsule's centre of mass, m."
    )
    speed_mps: Annotated[float, LIMITS["deployment.speed_mps"]] = described("Ground speed, m/s.")
    flight_path_angle_deg: Annotated[float, LIMITS["deployment.flight_path_angle_deg"]] = described(
        "Angle of the velocity below the horizontal, deg (90 = straight down)."
    )
    heading_deg: Annotated[float, LIMITS["deployment.heading_deg"]] = described(
        "Direction of the horizontal velocity, deg clockwise from north."
    )
    latitude_deg: Annotated[float, LIMITS["deployment.latitude_deg"]] = described(
        "WGS84 latitude of the local frame origin (ground projection of the deployment point), deg."
    )
    longitude_deg: Annotated[float, LIMITS["deployment.longitude_deg"]] = described(
        "WGS84 longitude of the local frame origin, deg."
    )
    east_offset_m: Annotated[float, LIMITS["deployment.east_offset_m"]] = described(
        "Offset of the deployment point east of the origin, m.", default=0.0
    )
    north_offset_m: Annotated[float, LIMITS["deployment.north_offset_m"]] = described(
        "Offset of the deployment point north of the origin, m.", default=0.0
    )
    utc: Annotated[datetime, BeforeValidator(_utc)] | None = described(
        "UTC time of the deployment (t = 0 of the simulation), ISO 8601 with a zone (`2020-12-16T17:30:00Z`, "
        "stored in UTC). Optional: with it every crossing time of a result is also given in UTC (`time_utc`).",
        default=None,
    )


_ATMOSPHERE_MODEL = "The atmosphere model: `ussa1976` (the standard, scaled) or `profile` (the day's table)."


class StandardAtmosphere(SpecModel):
    """US Standard Atmosphere 1976, density scaled."""

    model: Literal["ussa1976"] = described(_ATMOSPHERE_MODEL, default="ussa1976")
    density_scale: Annotated[float, LIMITS["atmosphere.density_scale"]] = described(
        "Density multiplier (1 = standard; the density uncertainty `density_pct` multiplies it again).", default=1.0
    )
    provenance: Provenance | None = described(_PROVENANCE, default=None)


class ProfileAtmosphere(SpecModel):
    """The day's atmosphere: density tabulated against altitude (`tubes wind import` makes one from a
    sounding or a forecast column, blended into USSA76 above the data's top).

    The engine interpolates the density linearly in its logarithm between rows; `density_scale` and the
    density uncertainty (`density_pct`) multiply the whole table. The table must span the flight.
    """

    model: Literal["profile"] = described(_ATMOSPHERE_MODEL)
    altitudes_m: Annotated[tuple[ProfileAltitude, ...], Strict(False)] = described(
        "Altitudes above sea level (geometric) of the table's rows, m (strictly increasing).",
        min_length=2,
        max_length=MAX_PROFILE_ROWS,
    )
    density_kg_m3: Annotated[tuple[ProfileDensity, ...], Strict(False)] = described(
        "Air density at each altitude (moist air: virtual temperature), kg/m3.",
        min_length=2,
        max_length=MAX_PROFILE_ROWS,
    )
    temperature_k: Annotated[tuple[ProfileTemperature, ...], Strict(False)] | None = described(
        "Air temperature at each altitude, K (documentation: the engine reads the density).",
        default=None,
        max_length=MAX_PROFILE_ROWS,
    )
    pressure_pa: Annotated[tuple[ProfilePressure, ...], Strict(False)] | None = described(
        "Air pressure at each altitude, Pa (documentation: the engine reads the density).",
        default=None,
        max_length=MAX_PROFILE_ROWS,
    )
    density_scale: Annotated[float, LIMITS["atmosphere.density_scale"]] = described(
        "Multiplier of the whole table (1 = as measured; the density uncertainty `density_pct` multiplies it again).",
        default=1.0,
    )
    provenance: Provenance | None = described(_PROVENANCE, default=None)

    @model_validator(mode="after")
    def _a_table(self) -> Self:
        columns = {
            "density_kg_m3": self.density_kg_m3,
            "temperature_k": self.temperature_k,
            "pressure_pa": self.pressure_pa,
        }
        raise_problems("ProfileAtmosphere", table_problems(self.altitudes_m, columns))
        return self


_ATMOSPHERES: dict[str, type[StandardAtmosphere | ProfileAtmosphere]] = {
    "ussa1976": StandardAtmosphere,
    "profile": ProfileAtmosphere,
}


def _one_atmosphere(value: Any, handler: ValidatorFunctionWrapHandler) -> Any:
    """Validate by the ``model`` tag (``ussa1976`` when absent, as before profiles existed), with every
    problem located in the atmosphere itself (``atmosphere.density_kg_m3[3]``): pydantic's own tagged
    union would put the tag into the path (``atmosphere.profile.density_kg_m3[3]``)."""
    if not isinstance(value, dict):
        return handler(value)  # a model instance passes; anything else gets pydantic's type error
    tag = value.get("model", "ussa1976")
    model = _ATMOSPHERES.get(tag) if isinstance(tag, str) else None
    if model is None:
        raise_problems(
            "Atmosphere",
            [Problem(("model",), f"{tag!r} is not an atmosphere model; expected one of {list(_ATMOSPHERES)}")],
        )
        raise AssertionError("unreachable")  # raise_problems raised
    try:
        return model.model_validate(value)
    except ValidationError as exc:
        raise_problems("Atmosphere", problems_of(exc))
        raise


#: The case's atmosphere: the standard (default) or the day's tabulated profile, told apart by ``model``.
Atmosphere = Annotated[
    StandardAtmosphere | ProfileAtmosphere, Field(discriminator="model"), WrapValidator(_one_atmosphere)
]


class Wind(SpecModel):
    """Tabulated horizontal wind; lists of equal length, altitudes strictly increasing."""

    altitudes_m: Annotated[tuple[WindAltitude, ...], Strict(False)] = described(
        "Altitudes above sea level of the table's rows, m (strictly increasing).", min_length=1, max_length=500
    )
    speed_mps: Annotated[tuple[WindSpeed, ...], Strict(False)] = described(
        "Wind speed at each altitude, m/s.", min_length=1, max_length=500
    )
    direction_from_deg: Annotated[tuple[WindDirection, ...], Strict(False)] = described(
        "Direction the wind blows FROM at each altitude, deg clockwise from north.", min_length=1, max_length=500
    )
    provenance: Provenance | None = described(_PROVENANCE, default=None)

    @model_validator(mode="after")
    def _a_table(self) -> Self:
        columns = {"speed_mps": self.speed_mps, "direction_from_deg": self.direction_from_deg}
        raise_problems("Wind", table_problems(self.altitudes_m, columns))
        return self


class UncertainParameter(SpecModel):
    """One uncertain parameter: deviation u from the case's base value, u in [-half_width, half_width].

    ``sigma`` is the Gaussian standard deviation, by default half_width / 3 (truncated at the bounds).
    """

    name: UncertainName = described("Which parameter (Table 1 of the paper); see the parameters table.")
    unit: str = described("The parameter's unit (default: the right one; anything else is refused).", default=None)
    half_width: Annotated[float, LIMITS["uncertainty[].half_width"]] = described(
        "Half width of the deviation box, in `unit`."
    )
    distribution: Literal["gaussian", "uniform"] = described(
        "gaussian (truncated at the bounds) or uniform on them.", default="gaussian"
    )
    sigma_value: Annotated[float, LIMITS["uncertainty[].sigma"]] | None = described(
        "Gaussian standard deviation in `unit` (default half_width / 3).", default=None, alias="sigma"
    )

    @property
    def sigma(self) -> float:
        """Standard deviation used for Gaussian sampling, in the parameter's unit."""
        return self.sigma_value if self.sigma_value is not None else self.half_width / 3.0

    @model_validator(mode="before")
    @classmethod
    def _unit_by_default(cls, data: Any) -> Any:
        if isinstance(data, dict) and data.get("unit") is None and data.get("name") in UNCERTAIN_PARAMETERS:
            return {**data, "unit": UNCERTAIN_PARAMETERS[data["name"]].unit}
        return data

    @model_validator(mode="after")
    def _unit_matches(self) -> Self:
        want = UNCERTAIN_PARAMETERS[self.name].unit
        return require(self, self.unit == want, ("unit",), f"{self.name} is measured in {want!r}, got {self.unit!r}")


class ModelSwitches(SpecModel):
    """Physics switches, for analytic checks: aerodynamic forces and canopy added mass."""

    aerodynamics: bool = described("Aerodynamic forces on (false: vacuum, for the energy check).", default=True)
    apparent_mass: bool = described("Canopy added mass on.", default=True)
    hinge_damping_nms: Annotated[float, LIMITS["model.hinge_damping_nms"]] = described(
        "Viscous damping of the hinge, N m s.", default=20.0
    )


class IntegratorSettings(SpecModel):
    """Adaptive Dormand-Prince 5(4) settings."""

    rtol: Annotated[float, LIMITS["integrator.rtol"]] = described("Relative tolerance.", default=1e-6)
    atol_m: Annotated[float, LIMITS["integrator.atol_m"]] = described("Position tolerance, m.", default=0.01)
    max_step_s: Annotated[float, LIMITS["integrator.max_step_s"]] = described("Largest step, s.", default=1.0)
    max_time_s: Annotated[float, LIMITS["integrator.max_time_s"]] = described(
        "Simulation time cap, s (a descent still airborne then is a failed run).", default=3600.0
    )

    @model_validator(mode="after")
    def _a_run_can_end(self) -> Self:
        step, time = self.max_step_s, self.max_time_s
        return require(
            self, time / step <= MAX_STEPS_PER_RUN, ("max_step_s",),
            f"{step:g} s steps cannot cover max_time_s {time:g} s: {CROSS_FIELD_RULES['integrator.max_step_s']}",
        )  # fmt: skip


class Case(SpecModel):
    """A complete descent problem: the JSON that ``tubes case ce5`` prints and the API takes as ``spec``."""

    spec_version: Annotated[int, LIMITS["spec_version"]] = described(
        f"Version of this document's shape (current {SPEC_VERSION}; older ones are migrated).",
        default=SPEC_VERSION,
        le=SPEC_VERSION,
    )
    name: str = described("Label of the case.", default="case", max_length=200)
    description: str = described("What the case is (free text).", default="", max_length=20_000)
    capsule: Capsule = described("The capsule.")
    stages: Annotated[tuple[Stage, ...], Strict(False)] = described(
        "Parachute stages in deployment order; the first starts the simulation at t = 0.", min_length=1, max_length=10
    )
    deployment: Deployment = described("State at the start of the recovery sequence.")
    ground_altitude_m: Annotated[float, LIMITS["ground_altitude_m"]] = described(
        "Ground altitude above sea level, m (the landing)."
    )
    atmosphere: Atmosphere = described("The atmosphere.", default_factory=StandardAtmosphere)
    wind: Wind = described("The wind profile.")
    uncertainty: Annotated[tuple[UncertainParameter, ...], Strict(False)] = described(
        "Uncertain parameters; every u vector follows this order.", default=(), max_length=len(UNCERTAIN_PARAMETERS)
    )
    model: ModelSwitches = described("Physics switches.", default_factory=ModelSwitches)
    integrator: IntegratorSettings = described("Integrator settings.", default_factory=IntegratorSettings)
    sources: dict[Annotated[str, Field(max_length=200)], Annotated[str, Field(max_length=2000)]] = described(
        "Where each value comes from, by dotted path (documentation only; the engine ignores it).",
        default_factory=dict,
        max_length=500,
    )

    @model_validator(mode="before")
    @classmethod
    def _upgrade_and_name(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        data = migrate(data)
        stages = data.get("stages")
        if isinstance(stages, list | tuple):
            data = {
                **data,
                "stages": [
                    {**s, "name": f"stage{i}"} if isinstance(s, dict) and "name" not in s else s
                    for i, s in enumerate(stages)
                ],
            }
        return data

    @model_validator(mode="wrap")
    @classmethod
    def _whole_case_rules(cls, data: Any, handler: ModelWrapValidatorHandler[Self]) -> Self:
        if isinstance(data, cls):
            return data  # frozen and validated when it was built: nothing to check again
        case = handler(data)
        raise_problems("Case", case_problems(case))
        return case

    # -- what the numeric code reads -------------------------------------------------------------
    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the uncertain parameters, in the order of every u vector."""
        return tuple(p.name for p in self.uncertainty)

    @property
    def half_widths(self) -> tuple[float, ...]:
        """Half widths of the uncertain parameters, in their units."""
        return tuple(p.half_width for p in self.uncertainty)

    def parameter_index(self, name: str) -> int:
        """Position of a parameter in u; raises CaseError for an unknown name."""
        try:
            return self.parameter_names.index(name)
        except ValueError:
            raise CaseError("uncertainty", f"unknown parameter {name!r}; known: {list(self.parameter_names)}") from None

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready dictionary that :meth:`from_dict` reads back (and the API and CLI print)."""
        return self.model_dump(mode="json", by_alias=True, exclude_none=True)

    @classmethod
    def from_dict(cls, data: Any) -> Self:
        """Validate and build; raises CaseError carrying every problem (``field`` is the first).

        Unknown keys are refused (a typo must not silently fall back to a default).
        """
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            raise CaseError.from_validation(exc) from None

    # -- the descent-model protocol (app.engine.descent_model.DescentModel) ------------------------
    def simulate_batch(self, U: FloatArray | None, altitudes_m: Sequence[float]) -> BatchResult:
        """Crossings of ``altitudes_m`` for every row of deviations ``U``: ``app.engine.simulate_batch``."""
        from app.engine.simulation import simulate_batch

        return simulate_batch(self, U, altitudes_m)

    def nominal_track(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """East, north and altitude of the nominal descent (u = 0), metres."""
        from app.engine.simulation import simulate

        tr = simulate(self)
        return tr.east_m, tr.north_m, tr.altitude_m

    def enu_to_lonlat(self, east_m: FloatArray, north_m: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Local east/north (m) to WGS84 longitude/latitude (deg) about the deployment origin."""
        from app.engine.geo import enu_to_lonlat

        return enu_to_lonlat(self, east_m, north_m)


def case_problems(case: Case) -> list[Problem]:
    """Every rule of a Case that needs more than one field, as problems located in the case."""
    problems: list[Problem] = []
    first = case.stages[0].trigger
    if first.kind != "time" or first.value != 0.0:
        problems.append(
            Problem(
                ("stages", 0, "trigger"), "the first stage starts the simulation: use {'kind': 'time', 'value_s': 0}"
            )
        )
    ground, top = case.ground_altitude_m, case.deployment.altitude_m
    if top <= ground:
        problems.append(Problem(("deployment", "altitude_m"), f"{top:g} m is not above the ground ({ground:g} m)"))
    last_time = 0.0
    for i, stage in enumerate(case.stages[1:], start=1):
        t = stage.trigger
        if t.kind == "altitude" and not ground < t.value < top:
            problems.append(
                Problem(("stages", i, "trigger", "value_m"), f"{t.value:g} m must lie between the ground "
                        f"({ground:g} m) and the deployment altitude ({top:g} m)")
            )  # fmt: skip
        elif t.kind == "time":
            if t.value < last_time:
                problems.append(
                    Problem(("stages", i, "trigger", "value_s"), f"{t.value:g} s comes before the previous "
                            f"stage's {last_time:g} s: stages deploy in list order")
                )  # fmt: skip
            last_time = t.value
    c = case.model.hinge_damping_nms
    cap = case.capsule
    swing_kgm2 = min(cap.inertia_kgm2[1:]) + cap.mass_kg * cap.cg_from_hinge_m**2
    if c > 0 and swing_kgm2 / c < MIN_HINGE_DAMPING_TIME_S:
        problems.append(
            Problem(("model", "hinge_damping_nms"), f"{c:g} N m s stops the swing in {swing_kgm2 / c:.3g} s: "
                    f"{CROSS_FIELD_RULES['model.hinge_damping_nms']}")
        )  # fmt: skip
    seen: set[str] = set()
    for i, p in enumerate(case.uncertainty):
        if p.name in seen:
            problems.append(Problem(("uncertainty", i, "name"), f"parameter {p.name!r} is listed twice"))
        seen.add(p.name)
    problems += _profile_span(case)
    return problems


def _profile_span(case: Case, top_m: float | None = None) -> list[Problem]:
    """A day's profile must span the flight: the engine holds its end values outside it, which would fly
    a tropospheric density aloft (or the top's thin air near the ground)."""
    atm = case.atmosphere
    if not isinstance(atm, ProfileAtmosphere):
        return []
    low, high = atm.altitudes_m[0], atm.altitudes_m[-1]
    ground = case.ground_altitude_m
    top = case.deployment.altitude_m if top_m is None else top_m
    problems = []
    if low > ground:
        problems.append(
            Problem(("atmosphere", "altitudes_m", 0), f"{low:g} m is above the ground ({ground:g} m): the profile "
                    "must reach down to it (import with the ground altitude: `--ground-m` or `ground_m`)")
        )  # fmt: skip
    if high < top:
        problems.append(
            Problem(("atmosphere", "altitudes_m", len(atm.altitudes_m) - 1), f"{high:g} m is below the "
                    f"{'highest ' if top_m is not None else ''}deployment ({top:g} m): the profile must reach up to it "
                    "(the importer blends a sounding into USSA76 up to 40 km)")
        )  # fmt: skip
    return problems


def box_problems(case: Case, varied: Collection[str]) -> list[Problem]:
    """The box a job samples must stay physical: every value a deviation within +-half_width of a
    varied parameter reaches must be a value the spec accepts (else the engine refuses that run).

    Checked when a job that samples the box is resolved (Monte Carlo, Sobol, tube), for the
    parameters it varies; a simulate job flies the nominal only.
    """
    return [
        problem for i, p in enumerate(case.uncertainty) if p.name in varied for problem in _parameter_box(case, i, p)
    ]


def _parameter_box(case: Case, i: int, p: UncertainParameter) -> list[Problem]:
    d = UNCERTAIN_PARAMETERS[p.name]
    where = ("uncertainty", i, "half_width")
    hw = p.half_width
    if d.deviation == "rotate":
        if hw > 180.0:
            return [Problem(where, f"{hw:g} deg: turning {d.perturbs} beyond +-180 deg repeats directions")]
        return []
    base = [float(v) for v in d.base(case)]
    if d.deviation == "percent":
        if hw > 100.0:
            return [Problem(where, f"{hw:g} % would turn {d.perturbs} negative (at most 100 %)")]
        lo, hi = min(base) * (1 - hw / 100), max(base) * (1 + hw / 100)
    else:
        lo, hi = base[0] - hw, base[0] + hw
    lim: Limit = LIMITS[d.limit]
    problems = [
        Problem(where, f"{p.name} +-{hw:g} {d.unit} takes {d.perturbs} to {v:g} {lim.unit}, outside its limit "
                f"{lim.describe()} ({lim.reason})")
        for v in dict.fromkeys((lo, hi))
        if not lim.contains(v)
    ]  # fmt: skip
    if p.name == "deployment_altitude_m" and lo <= case.ground_altitude_m:
        problems.append(
            Problem(where, f"+-{hw:g} m takes the deployment down to {lo:g} m, not above the ground "
                    f"({case.ground_altitude_m:g} m)")
        )  # fmt: skip
    if p.name == "deployment_altitude_m":
        problems += _profile_span(case, top_m=hi)
    return problems
