"""The HTTP shape of a Case (what GET /api/v1/cases/ce5 returns and POST /api/v1/jobs takes as `spec`).

It mirrors ``app.engine.case.Case.to_dict()`` field for field, with units in the names and physical
bounds on every number, so that the OpenAPI document tells a client what is allowed and a typo or an
impossible value is refused with a 422 naming the field before anything is queued. The engine checks
again (``app.engine.load_case``) for rules that need the whole case; the API maps its
``CaseError.field`` to the same 422 shape.
"""

from __future__ import annotations

import itertools
from typing import Annotated, Literal, Self

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from app.engine.case import UNCERTAIN_PARAMETERS

UncertainName = Literal[
    "wind_direction_deg",
    "wind_speed_pct",
    "density_pct",
    "deployment_altitude_m",
    "drag_area_m2",
    "east_offset_m",
    "speed_mps",
    "mass_kg",
    "flight_path_angle_deg",
    "heading_deg",
]
"""The uncertain parameters the engine knows (Table 1 of the paper)."""


Altitude_m = Annotated[float, Field(ge=-500.0, le=80_000.0, description="Altitude above sea level, m.")]


class SpecModel(BaseModel):
    """Base of every spec model: unknown fields are errors, numbers must be finite, no type coercion."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


class CapsuleSpec(SpecModel):
    """The reentry capsule, a rigid body hanging from the hinge (riser confluence) point."""

    mass_kg: float = Field(gt=0, le=20_000, description="Capsule mass without the deployed canopy, kg.")
    # A list, not a tuple: request bodies are validated strictly in Python mode, where JSON arrays are lists.
    inertia_kgm2: list[Annotated[float, Field(gt=0, le=1e6)]] = Field(
        min_length=3,
        max_length=3,
        description="Principal moments of inertia about the centre of mass [axial, transverse, transverse], kg m^2.",
    )
    cg_from_hinge_m: float = Field(gt=0, le=50, description="Hinge to capsule centre of mass, m.")
    drag_area_m2: float = Field(default=0.0, ge=0, le=1000, description="Capsule drag area CdS, m^2 (0 = neglected).")


class TimeTrigger(SpecModel):
    """Deploy this stage a given time after the start of the recovery sequence."""

    kind: Literal["time"]
    value_s: float = Field(ge=0, le=3600, description="Seconds after deployment start.")


class AltitudeTrigger(SpecModel):
    """Deploy this stage when descending through an altitude."""

    kind: Literal["altitude"]
    value_m: float = Field(ge=-500, le=80_000, description="Altitude above sea level, m.")


Trigger = Annotated[TimeTrigger | AltitudeTrigger, Field(discriminator="kind")]


class StageSpec(SpecModel):
    """One parachute stage (drogue, main, ...); only one stage is attached at a time."""

    name: str = Field(default="stage", min_length=1, max_length=100)
    trigger: Trigger
    drag_area_m2: float = Field(gt=0, le=5000, description="Fully open canopy drag area CdS, m^2.")
    reefed_drag_area_m2: float | None = Field(
        default=None, gt=0, le=5000, description="Drag area while reefed, m^2 (default: no reefing)."
    )
    inflation_time_s: float = Field(default=1.0, gt=0, le=120, description="Inflation to the reefed area, s.")
    reefed_time_s: float = Field(default=0.0, ge=0, le=600, description="Time held reefed, s.")
    disreef_time_s: float = Field(default=1.0, gt=0, le=120, description="Opening from reefed to full, s.")
    canopy_mass_kg: float = Field(gt=0, le=5000, description="Canopy, lines and risers mass, kg.")
    riser_length_m: float = Field(gt=0, le=500, description="Hinge to canopy pressure centre, m.")
    porosity: float = Field(default=0.1, ge=0, le=0.6, description="Geometric porosity, 0..1.")
    pitch_damping_cmq: float = Field(default=-0.5, ge=-50, le=0, description="Pitch damping Cmq, per rad.")
    normal_force_factor: float = Field(default=1.0, ge=0, le=5, description="Normal force / drag-only value.")
    transverse_added_mass_ratio: float = Field(default=0.5, ge=0, le=5, description="a33 / a11.")

    @model_validator(mode="after")
    def _reefed_not_above_full(self) -> Self:
        if self.reefed_drag_area_m2 is not None and self.reefed_drag_area_m2 > self.drag_area_m2:
            raise ValueError("reefed_drag_area_m2 must not exceed drag_area_m2")
        return self


class DeploymentSpec(SpecModel):
    """State of the capsule at the start of the recovery sequence."""

    altitude_m: float = Field(ge=-500, le=80_000, description="Hinge altitude above sea level, m.")
    speed_mps: float = Field(ge=0, le=1000, description="Ground speed, m/s.")
    flight_path_angle_deg: float = Field(ge=-90, le=90, description="Velocity angle below horizontal, deg.")
    heading_deg: float = Field(ge=-360, le=360, description="Horizontal velocity direction, deg clockwise from north.")
    latitude_deg: float = Field(ge=-89, le=89, description="WGS84 latitude of the local frame origin, deg.")
    longitude_deg: float = Field(ge=-180, le=180, description="WGS84 longitude of the local frame origin, deg.")
    east_offset_m: float = Field(default=0.0, ge=-1e6, le=1e6, description="Deployment point east of origin, m.")
    north_offset_m: float = Field(default=0.0, ge=-1e6, le=1e6, description="Deployment point north of origin, m.")


class AtmosphereSpec(SpecModel):
    """US Standard Atmosphere 1976, density scaled."""

    model: Literal["ussa1976"] = "ussa1976"
    density_scale: float = Field(default=1.0, gt=0, le=3, description="Density multiplier (1 = standard).")


class ModelSwitchesSpec(SpecModel):
    """Physics switches, for analytic checks."""

    aerodynamics: bool = True
    apparent_mass: bool = True
    hinge_damping_nms: float = Field(default=20.0, ge=0, le=1e5, description="Hinge damping, N m s.")


class WindSpec(SpecModel):
    """Tabulated horizontal wind; lists of equal length, altitudes strictly increasing."""

    altitudes_m: list[Altitude_m] = Field(min_length=1, max_length=500)
    speed_mps: list[Annotated[float, Field(ge=0, le=150)]] = Field(
        min_length=1, max_length=500, description="Wind speed, m/s."
    )
    direction_from_deg: list[Annotated[float, Field(ge=-360, le=360)]] = Field(
        min_length=1, max_length=500, description="Direction the wind blows FROM, deg clockwise from north."
    )

    @field_validator("altitudes_m")
    @classmethod
    def _increasing(cls, value: list[float]) -> list[float]:
        if any(b <= a for a, b in itertools.pairwise(value)):
            raise ValueError("altitudes_m must be strictly increasing")
        return value

    @model_validator(mode="after")
    def _equal_lengths(self) -> Self:
        if not len(self.altitudes_m) == len(self.speed_mps) == len(self.direction_from_deg):
            raise ValueError("altitudes_m, speed_mps and direction_from_deg must have equal lengths")
        return self


class UncertainParameterSpec(SpecModel):
    """One uncertain parameter: deviation u from the base value, in [-half_width, +half_width]."""

    name: UncertainName
    unit: str | None = Field(default=None, max_length=8, description="Must be the parameter's unit.")
    half_width: float = Field(ge=0, le=1e6, description="Half width of the deviation box, in `unit`.")
    distribution: Literal["gaussian", "uniform"] = "gaussian"
    sigma: float | None = Field(default=None, gt=0, le=1e6, description="Gaussian sigma (default half_width / 3).")

    @model_validator(mode="after")
    def _unit_matches(self) -> Self:
        if self.unit is not None and self.unit != UNCERTAIN_PARAMETERS[self.name]:
            raise ValueError(f"{self.name} is measured in {UNCERTAIN_PARAMETERS[self.name]!r}, got {self.unit!r}")
        return self


class IntegratorSpec(SpecModel):
    """Adaptive Dormand-Prince 5(4) settings."""

    rtol: float = Field(default=1e-6, ge=1e-13, le=1e-2, description="Relative tolerance.")
    atol_m: float = Field(default=0.01, ge=1e-9, le=100, description="Position tolerance, m.")
    max_step_s: float = Field(default=1.0, ge=1e-4, le=60, description="Largest step, s.")
    max_time_s: float = Field(default=3600.0, ge=1, le=86_400, description="Simulation time cap, s.")


class JobSettings(SpecModel):
    """Job settings that travel with the spec under `job` (all optional; the engine has defaults)."""

    seed: int = Field(default=0, ge=0, le=2**32 - 1, description="Same spec + same seed = same result.")
    altitudes_m: list[Altitude_m] | None = Field(
        default=None, min_length=1, max_length=50, description="Altitudes (m above sea level) to report."
    )
    n: int | None = Field(
        default=None,
        ge=0,
        le=10_000_000,
        description="Monte Carlo runs, Sobol base count (a power of two), or a tube's Monte Carlo check (0 = none).",
    )
    budget: int | None = Field(default=None, ge=1, description="Most simulations this job may run.")
    population: int | None = Field(default=None, ge=4, le=10_000, description="MOEA/D population (tube).")
    generations: int | None = Field(default=None, ge=1, le=10_000, description="MOEA/D generations (tube).")
    parameters: list[UncertainName] | None = Field(
        default=None, min_length=1, max_length=10, description="Uncertain parameters to vary (default all)."
    )

    @field_validator("parameters")
    @classmethod
    def _unique_parameters(cls, value: list[str] | None) -> list[str] | None:
        if value is not None and len(set(value)) != len(value):
            raise ValueError("parameters must not repeat a name")
        return value


class CaseSpec(SpecModel):
    """A complete descent problem, plus optional job settings."""

    name: str = Field(default="case", max_length=200)
    description: str = Field(default="", max_length=20_000)
    capsule: CapsuleSpec
    stages: list[StageSpec] = Field(min_length=1, max_length=10)
    deployment: DeploymentSpec
    ground_altitude_m: float = Field(ge=-500, le=9000, description="Ground altitude above sea level, m.")
    atmosphere: AtmosphereSpec = Field(default_factory=AtmosphereSpec)
    wind: WindSpec
    uncertainty: list[UncertainParameterSpec] = Field(default_factory=list, max_length=10)
    model: ModelSwitchesSpec = Field(default_factory=ModelSwitchesSpec)
    integrator: IntegratorSpec = Field(default_factory=IntegratorSpec)
    sources: dict[Annotated[str, Field(max_length=200)], Annotated[str, Field(max_length=2000)]] = Field(
        default_factory=dict, max_length=500, description="Where each value comes from (documentation only)."
    )
    job: JobSettings | None = None
