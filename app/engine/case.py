"""The Case: everything that defines one parachute-capsule descent problem.

A Case is a frozen tree of dataclasses built from a plain dictionary (the JSON the API and the CLI
exchange) by `Case.from_dict`, which validates every value and raises `CaseError` naming the field.
Nothing here integrates anything; the numeric arrays for the compiled core are built in
`app.engine.uncertainty`.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

from app.engine.errors import CaseError

UNCERTAIN_PARAMETERS: dict[str, str] = {
    "wind_direction_deg": "deg",
    "wind_speed_pct": "%",
    "density_pct": "%",
    "deployment_altitude_m": "m",
    "drag_area_m2": "m2",
    "east_offset_m": "m",
    "speed_mps": "m/s",
    "mass_kg": "kg",
    "flight_path_angle_deg": "deg",
    "heading_deg": "deg",
}
"""The paper's Table 1 parameters (name -> unit of the deviation u), in the paper's order."""

DISTRIBUTIONS = ("gaussian", "uniform")


@dataclass(frozen=True)
class Capsule:
    """The reentry capsule, a rigid body hanging from the hinge (riser confluence) point.

    Attributes
    ----------
    mass_kg : capsule mass, without the deployed canopy (packed canopies are added per stage).
    inertia_kgm2 : principal moments of inertia about the centre of mass (axial, transverse,
        transverse), kg m^2; body x is the symmetry axis from the hinge to the centre of mass.
    cg_from_hinge_m : distance from the hinge to the centre of mass along the axis, m.
    drag_area_m2 : capsule drag area CdS, m^2 (0 neglects capsule aerodynamics, paper assumption 4).
    """

    mass_kg: float
    inertia_kgm2: tuple[float, float, float]
    cg_from_hinge_m: float
    drag_area_m2: float = 0.0


@dataclass(frozen=True)
class Trigger:
    """When a stage starts: `kind` "time" (s after deployment) or "altitude" (m, when descending through)."""

    kind: str
    value: float


@dataclass(frozen=True)
class Stage:
    """One parachute stage (drogue, main, ...). Only one stage is attached at a time.

    Attributes
    ----------
    name : label.
    trigger : when it is deployed; the previous stage is released at that instant.
    drag_area_m2 : fully open drag area CdS, m^2.
    reefed_drag_area_m2 : drag area while reefed, m^2 (equal to `drag_area_m2` for no reefing).
    inflation_time_s : time to inflate from 0 to the reefed drag area, s (linear ramp).
    reefed_time_s : time held reefed, s.
    disreef_time_s : time to open from reefed to full, s (linear ramp).
    canopy_mass_kg : canopy, lines and risers mass, kg (carried packed in the capsule before deployment).
    riser_length_m : hinge to canopy centre (pressure centre and centre of the added mass), m.
    porosity : geometric porosity (0..1), sets the added-mass coefficient.
    pitch_damping_cmq : aerodynamic pitch damping derivative Cmq (negative damps), per rad.
    normal_force_factor : normal-force coefficient as a fraction of the drag-only value
        (1 = the force stays along the relative flow).
    transverse_added_mass_ratio : a33 / a11, transverse over axial added mass.
    """

    name: str
    trigger: Trigger
    drag_area_m2: float
    reefed_drag_area_m2: float
    inflation_time_s: float
    reefed_time_s: float
    disreef_time_s: float
    canopy_mass_kg: float
    riser_length_m: float
    porosity: float = 0.1
    pitch_damping_cmq: float = -0.5
    normal_force_factor: float = 1.0
    transverse_added_mass_ratio: float = 0.5


@dataclass(frozen=True)
class Deployment:
    """State of the capsule at the start of the recovery sequence (first stage trigger time 0).

    Attributes
    ----------
    altitude_m : altitude above sea level of the hinge, m.
    speed_mps : ground speed, m/s.
    flight_path_angle_deg : angle of the velocity below the horizontal, deg (90 = straight down).
    heading_deg : direction of the horizontal velocity, deg clockwise from north.
    latitude_deg, longitude_deg : WGS84 position of the local frame origin (the ground projection
        of the deployment point), deg.
    east_offset_m, north_offset_m : offset of the deployment point from that origin, m.
    """

    altitude_m: float
    speed_mps: float
    flight_path_angle_deg: float
    heading_deg: float
    latitude_deg: float
    longitude_deg: float
    east_offset_m: float = 0.0
    north_offset_m: float = 0.0


@dataclass(frozen=True)
class Atmosphere:
    """`model` "ussa1976" scaled by `density_scale` (1 = standard)."""

    model: str = "ussa1976"
    density_scale: float = 1.0


@dataclass(frozen=True)
class Wind:
    """Tabulated horizontal wind: altitudes (m, increasing), speeds (m/s), directions FROM (deg)."""

    altitudes_m: tuple[float, ...]
    speed_mps: tuple[float, ...]
    direction_from_deg: tuple[float, ...]


@dataclass(frozen=True)
class UncertainParameter:
    """One uncertain parameter: deviation u from the case's base value, u in [-half_width, half_width].

    `sigma` is the Gaussian standard deviation, by default half_width / 3 (truncated at the bounds).
    """

    name: str
    unit: str
    half_width: float
    distribution: str = "gaussian"
    sigma_value: float | None = None

    @property
    def sigma(self) -> float:
        """Standard deviation used for Gaussian sampling, in the parameter's unit."""
        return self.sigma_value if self.sigma_value is not None else self.half_width / 3.0


@dataclass(frozen=True)
class ModelSwitches:
    """Physics switches, for analytic checks: aerodynamic forces and canopy added mass."""

    aerodynamics: bool = True
    apparent_mass: bool = True
    hinge_damping_nms: float = 20.0


@dataclass(frozen=True)
class IntegratorSettings:
    """Adaptive Dormand-Prince 5(4) settings: relative tolerance, position tolerance, step cap, time cap."""

    rtol: float = 1e-6
    atol_m: float = 0.01
    max_step_s: float = 1.0
    max_time_s: float = 3600.0


@dataclass(frozen=True)
class Case:
    """A complete descent problem. See docs/interfaces.md for the JSON shape."""

    name: str
    capsule: Capsule
    stages: tuple[Stage, ...]
    deployment: Deployment
    ground_altitude_m: float
    wind: Wind
    uncertainty: tuple[UncertainParameter, ...]
    atmosphere: Atmosphere = field(default_factory=Atmosphere)
    model: ModelSwitches = field(default_factory=ModelSwitches)
    integrator: IntegratorSettings = field(default_factory=IntegratorSettings)
    description: str = ""
    sources: dict[str, str] = field(default_factory=dict, compare=False, hash=False)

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

    def replace(self, **changes: Any) -> Case:
        """A copy with some top-level fields changed (validated again)."""
        return Case.from_dict({**self.to_dict(), **_plain(changes)})

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready dictionary that `from_dict` reads back."""
        d: dict[str, Any] = {
            "name": self.name,
            "description": self.description,
            "capsule": {**asdict(self.capsule), "inertia_kgm2": list(self.capsule.inertia_kgm2)},
            "stages": [_stage_dict(s) for s in self.stages],
            "deployment": asdict(self.deployment),
            "ground_altitude_m": self.ground_altitude_m,
            "atmosphere": asdict(self.atmosphere),
            "wind": {k: list(v) for k, v in asdict(self.wind).items()},
            "uncertainty": [_uncertainty_dict(u) for u in self.uncertainty],
            "model": asdict(self.model),
            "integrator": asdict(self.integrator),
            "sources": dict(self.sources),
        }
        return d

    @staticmethod
    def from_dict(data: dict[str, Any]) -> Case:
        """Validate and build a Case; raises CaseError naming the first bad field.

        Unknown keys are refused (a typo must not silently fall back to a default), except `job`
        (job settings travel with the spec) and `sources`.
        """
        return _parse_case(data)


def _plain(x: Any) -> Any:
    if hasattr(x, "__dataclass_fields__"):
        return asdict(x)
    if isinstance(x, tuple):
        return [_plain(v) for v in x]
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    return x


def _stage_dict(s: Stage) -> dict[str, Any]:
    d = asdict(s)
    d["trigger"] = (
        {"kind": "time", "value_s": s.trigger.value}
        if s.trigger.kind == "time"
        else {"kind": "altitude", "value_m": s.trigger.value}
    )
    return d


def _uncertainty_dict(u: UncertainParameter) -> dict[str, Any]:
    d: dict[str, Any] = {"name": u.name, "unit": u.unit, "half_width": u.half_width, "distribution": u.distribution}
    if u.sigma_value is not None:
        d["sigma"] = u.sigma_value
    return d


# ---------------------------------------------------------------- validation helpers


def _obj(data: Any, path: str) -> dict[str, Any]:
    if not isinstance(data, dict):
        raise CaseError(path, "must be an object")
    return data


def _no_unknown(data: dict[str, Any], allowed: set[str], path: str) -> None:
    extra = sorted(set(data) - allowed)
    if extra:
        raise CaseError(f"{path}.{extra[0]}" if path else extra[0], "unknown field")


def _value(v: Any, where: str, *, lo: float | None = None, hi: float | None = None, lo_open: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise CaseError(where, f"must be a number, got {type(v).__name__}")
    x = float(v)
    if not math.isfinite(x):
        raise CaseError(where, "must be finite (no NaN or infinity)")
    if lo is not None and (x <= lo if lo_open else x < lo):
        raise CaseError(where, f"must be {'>' if lo_open else '>='} {lo:g}, got {x:g}")
    if hi is not None and x > hi:
        raise CaseError(where, f"must be <= {hi:g}, got {x:g}")
    return x


def _num(
    data: dict[str, Any],
    key: str,
    path: str,
    *,
    default: float | None = None,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
) -> float:
    where = f"{path}.{key}" if path else key
    if key not in data:
        if default is None:
            raise CaseError(where, "is required")
        return default
    return _value(data[key], where, lo=lo, hi=hi, lo_open=lo_open)


def _str(data: dict[str, Any], key: str, path: str, default: str | None = None) -> str:
    where = f"{path}.{key}" if path else key
    if key not in data:
        if default is None:
            raise CaseError(where, "is required")
        return default
    v = data[key]
    if not isinstance(v, str):
        raise CaseError(where, "must be a string")
    return v


def _bool(data: dict[str, Any], key: str, path: str, default: bool) -> bool:
    v = data.get(key, default)
    if not isinstance(v, bool):
        raise CaseError(f"{path}.{key}", "must be true or false")
    return v


def _num_list(data: dict[str, Any], key: str, path: str, *, lo: float | None = None) -> tuple[float, ...]:
    where = f"{path}.{key}"
    v = data.get(key)
    if not isinstance(v, list) or not v:
        raise CaseError(where, "must be a non-empty list of numbers")
    return tuple(_value(x, f"{where}[{i}]", lo=lo) for i, x in enumerate(v))


def _parse_capsule(data: Any) -> Capsule:
    p = "capsule"
    d = _obj(data, p)
    _no_unknown(d, {f.name for f in fields(Capsule)}, p)
    inertia = d.get("inertia_kgm2")
    if not isinstance(inertia, list) or len(inertia) != 3:
        raise CaseError(f"{p}.inertia_kgm2", "must be a list of 3 principal moments [axial, transverse, transverse]")
    moments = tuple(_value(x, f"{p}.inertia_kgm2[{i}]", lo=0.0, lo_open=True) for i, x in enumerate(inertia))
    return Capsule(
        mass_kg=_num(d, "mass_kg", p, lo=0.0, lo_open=True),
        inertia_kgm2=(moments[0], moments[1], moments[2]),
        cg_from_hinge_m=_num(d, "cg_from_hinge_m", p, lo=0.0, lo_open=True, hi=50.0),
        drag_area_m2=_num(d, "drag_area_m2", p, default=0.0, lo=0.0),
    )


def _parse_stage(data: Any, i: int) -> Stage:
    p = f"stages[{i}]"
    d = _obj(data, p)
    _no_unknown(d, {f.name for f in fields(Stage)}, p)
    t = _obj(d.get("trigger"), f"{p}.trigger")
    kind = _str(t, "kind", f"{p}.trigger")
    if kind == "time":
        _no_unknown(t, {"kind", "value_s"}, f"{p}.trigger")
        trigger = Trigger("time", _num(t, "value_s", f"{p}.trigger", lo=0.0))
    elif kind == "altitude":
        _no_unknown(t, {"kind", "value_m"}, f"{p}.trigger")
        trigger = Trigger("altitude", _num(t, "value_m", f"{p}.trigger"))
    else:
        raise CaseError(f"{p}.trigger.kind", f"must be 'time' or 'altitude', got {kind!r}")
    full = _num(d, "drag_area_m2", p, lo=0.0, lo_open=True, hi=5000.0)
    reefed = _num(d, "reefed_drag_area_m2", p, default=full, lo=0.0, lo_open=True)
    if reefed > full:
        raise CaseError(f"{p}.reefed_drag_area_m2", f"must not exceed drag_area_m2 ({full:g})")
    return Stage(
        name=_str(d, "name", p, default=f"stage{i}"),
        trigger=trigger,
        drag_area_m2=full,
        reefed_drag_area_m2=reefed,
        inflation_time_s=_num(d, "inflation_time_s", p, default=1.0, lo=0.0, lo_open=True, hi=120.0),
        reefed_time_s=_num(d, "reefed_time_s", p, default=0.0, lo=0.0, hi=600.0),
        disreef_time_s=_num(d, "disreef_time_s", p, default=1.0, lo=0.0, lo_open=True, hi=120.0),
        canopy_mass_kg=_num(d, "canopy_mass_kg", p, lo=0.0, lo_open=True),
        riser_length_m=_num(d, "riser_length_m", p, lo=0.0, lo_open=True, hi=500.0),
        porosity=_num(d, "porosity", p, default=0.1, lo=0.0, hi=0.6),
        pitch_damping_cmq=_num(d, "pitch_damping_cmq", p, default=-0.5, lo=-50.0, hi=0.0),
        normal_force_factor=_num(d, "normal_force_factor", p, default=1.0, lo=0.0, hi=5.0),
        transverse_added_mass_ratio=_num(d, "transverse_added_mass_ratio", p, default=0.5, lo=0.0, hi=5.0),
    )


def _parse_deployment(data: Any) -> Deployment:
    p = "deployment"
    d = _obj(data, p)
    _no_unknown(d, {f.name for f in fields(Deployment)}, p)
    return Deployment(
        altitude_m=_num(d, "altitude_m", p, lo=-500.0, hi=80_000.0),
        speed_mps=_num(d, "speed_mps", p, lo=0.0, hi=1000.0),
        flight_path_angle_deg=_num(d, "flight_path_angle_deg", p, lo=-90.0, hi=90.0),
        heading_deg=_num(d, "heading_deg", p, lo=-360.0, hi=360.0),
        latitude_deg=_num(d, "latitude_deg", p, lo=-89.0, hi=89.0),
        longitude_deg=_num(d, "longitude_deg", p, lo=-180.0, hi=180.0),
        east_offset_m=_num(d, "east_offset_m", p, default=0.0, lo=-1e6, hi=1e6),
        north_offset_m=_num(d, "north_offset_m", p, default=0.0, lo=-1e6, hi=1e6),
    )


def _parse_wind(data: Any) -> Wind:
    p = "wind"
    d = _obj(data, p)
    _no_unknown(d, {"altitudes_m", "speed_mps", "direction_from_deg"}, p)
    alts = _num_list(d, "altitudes_m", p)
    speeds = _num_list(d, "speed_mps", p, lo=0.0)
    dirs = _num_list(d, "direction_from_deg", p)
    if not len(alts) == len(speeds) == len(dirs):
        raise CaseError(f"{p}.speed_mps", "altitudes_m, speed_mps and direction_from_deg must have equal lengths")
    for i in range(1, len(alts)):
        if alts[i] <= alts[i - 1]:
            raise CaseError(f"{p}.altitudes_m[{i}]", "altitudes must be strictly increasing")
    if max(speeds) > 150.0:
        raise CaseError(f"{p}.speed_mps", "wind speeds above 150 m/s are outside any recovery weather limit")
    return Wind(alts, speeds, dirs)


def _parse_uncertainty(data: Any) -> tuple[UncertainParameter, ...]:
    p = "uncertainty"
    if not isinstance(data, list):
        raise CaseError(p, "must be a list of parameters")
    seen: set[str] = set()
    out = []
    for i, item in enumerate(data):
        q = f"{p}[{i}]"
        d = _obj(item, q)
        _no_unknown(d, {"name", "unit", "half_width", "distribution", "sigma"}, q)
        name = _str(d, "name", q)
        if name not in UNCERTAIN_PARAMETERS:
            raise CaseError(f"{q}.name", f"unknown parameter {name!r}; known: {list(UNCERTAIN_PARAMETERS)}")
        if name in seen:
            raise CaseError(f"{q}.name", f"parameter {name!r} is listed twice")
        seen.add(name)
        unit = _str(d, "unit", q, default=UNCERTAIN_PARAMETERS[name])
        if unit != UNCERTAIN_PARAMETERS[name]:
            raise CaseError(f"{q}.unit", f"{name} is measured in {UNCERTAIN_PARAMETERS[name]!r}, got {unit!r}")
        hw = _num(d, "half_width", q, lo=0.0)
        dist = _str(d, "distribution", q, default="gaussian")
        if dist not in DISTRIBUTIONS:
            raise CaseError(f"{q}.distribution", f"must be one of {list(DISTRIBUTIONS)}, got {dist!r}")
        sigma = _num(d, "sigma", q, lo=0.0, lo_open=True) if "sigma" in d else None
        out.append(UncertainParameter(name, unit, hw, dist, sigma))
    return tuple(out)


def _parse_case(data: Any) -> Case:
    d = _obj(data, "case")
    _no_unknown(
        d,
        {
            "name",
            "description",
            "capsule",
            "stages",
            "deployment",
            "ground_altitude_m",
            "atmosphere",
            "wind",
            "uncertainty",
            "model",
            "integrator",
            "sources",
            "job",
        },
        "",
    )
    capsule = _parse_capsule(d.get("capsule"))
    raw_stages = d.get("stages")
    if not isinstance(raw_stages, list) or not raw_stages:
        raise CaseError("stages", "must be a non-empty list of parachute stages")
    stages = tuple(_parse_stage(s, i) for i, s in enumerate(raw_stages))
    if stages[0].trigger.kind != "time" or stages[0].trigger.value != 0.0:
        raise CaseError(
            "stages[0].trigger", "the first stage starts the simulation: use {'kind': 'time', 'value_s': 0}"
        )
    deployment = _parse_deployment(d.get("deployment"))
    ground = _num(d, "ground_altitude_m", "", lo=-500.0, hi=9000.0)
    if deployment.altitude_m <= ground:
        raise CaseError("deployment.altitude_m", f"must be above the ground ({ground:g} m)")
    for i, s in enumerate(stages[1:], start=1):
        if s.trigger.kind == "altitude" and not ground < s.trigger.value < deployment.altitude_m:
            raise CaseError(f"stages[{i}].trigger.value_m", "must lie between the ground and the deployment altitude")
    atm_d = _obj(d.get("atmosphere", {}), "atmosphere")
    _no_unknown(atm_d, {"model", "density_scale"}, "atmosphere")
    model_name = _str(atm_d, "model", "atmosphere", default="ussa1976")
    if model_name != "ussa1976":
        raise CaseError("atmosphere.model", "only 'ussa1976' is available")
    atmosphere = Atmosphere(
        model_name, _num(atm_d, "density_scale", "atmosphere", default=1.0, lo=0.0, lo_open=True, hi=3.0)
    )
    sw = _obj(d.get("model", {}), "model")
    _no_unknown(sw, {"aerodynamics", "apparent_mass", "hinge_damping_nms"}, "model")
    model = ModelSwitches(
        aerodynamics=_bool(sw, "aerodynamics", "model", True),
        apparent_mass=_bool(sw, "apparent_mass", "model", True),
        hinge_damping_nms=_num(sw, "hinge_damping_nms", "model", default=20.0, lo=0.0, hi=1e5),
    )
    ig = _obj(d.get("integrator", {}), "integrator")
    _no_unknown(ig, {f.name for f in fields(IntegratorSettings)}, "integrator")
    integrator = IntegratorSettings(
        rtol=_num(ig, "rtol", "integrator", default=1e-6, lo=1e-13, hi=1e-2),
        atol_m=_num(ig, "atol_m", "integrator", default=0.01, lo=1e-9, hi=100.0),
        max_step_s=_num(ig, "max_step_s", "integrator", default=1.0, lo=1e-4, hi=60.0),
        max_time_s=_num(ig, "max_time_s", "integrator", default=3600.0, lo=1.0, hi=86_400.0),
    )
    sources = d.get("sources", {})
    if not isinstance(sources, dict) or not all(isinstance(v, str) for v in sources.values()):
        raise CaseError("sources", "must be an object of strings")
    desc = d.get("description", "")
    if not isinstance(desc, str):
        raise CaseError("description", "must be a string")
    return Case(
        name=_str(d, "name", "", default="case"),
        capsule=capsule,
        stages=stages,
        deployment=deployment,
        ground_altitude_m=ground,
        wind=_parse_wind(d.get("wind")),
        uncertainty=_parse_uncertainty(d.get("uncertainty", [])),
        atmosphere=atmosphere,
        model=model,
        integrator=integrator,
        description=desc,
        sources=dict(sources),
    )


def builtin_case_path(name: str) -> Path:
    """Path of a case file shipped in app/engine/cases."""
    return Path(str(resources.files("app.engine") / "cases" / f"{name}.json"))


def load_case(source: str | Path | dict[str, Any]) -> Case:
    """Load a Case from a built-in name ("ce5"), a JSON file path, or a dictionary.

    A `job` object in the input is ignored here (job settings are read by the job's own code).
    """
    if isinstance(source, dict):
        return Case.from_dict(source)
    text = str(source)
    path = Path(text)
    if not path.suffix and not path.exists():
        path = builtin_case_path(text)
        if not path.exists():
            raise CaseError("case", f"no built-in case named {text!r}")
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise CaseError("case", f"file not found: {path}") from None
    except json.JSONDecodeError as exc:
        raise CaseError("case", f"{path} is not valid JSON: {exc}") from None
    return Case.from_dict(data)


def with_changes(case: Case, **changes: Any) -> Case:
    """`dataclasses.replace` for a Case (no re-validation; for internal derived cases)."""
    return replace(case, **changes)
