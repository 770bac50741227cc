"""THE spec: typed models of the case and the job, their limits with reasons, and the JSON Schema.

Everything that reads a case or a job's settings reads these models: the API's request body and
OpenAPI, the CLI, the engine (``app.engine.Case`` is :class:`Case`), the stored resolution of a job
and the generated field table in docs/interfaces.md (``python -m app.spec.docs``). Nothing here
imports the engine, the web framework, the queue or the database.
"""

from app.spec.altitudes import PAPER_ALTITUDES_M, altitude_window_m, resolve_altitudes
from app.spec.base import ResolvedModel, SpecModel
from app.spec.case import (
    AltitudeTrigger,
    Atmosphere,
    Capsule,
    Case,
    Deployment,
    IntegratorSettings,
    ModelSwitches,
    Stage,
    StandardAtmosphere,
    TimeTrigger,
    Trigger,
    UncertainParameter,
    Wind,
    box_problems,
    case_problems,
)
from app.spec.errors import CaseError, Loc, Problem, dotted, field_to_loc
from app.spec.jobs import (
    DEFAULT_MONTECARLO_N,
    DEFAULT_SEED,
    DEFAULT_SOBOL_N,
    DEFAULT_TUBE_BUDGET,
    DEFAULT_TUBE_METHOD,
    PAPER_GENERATIONS,
    PAPER_POPULATION,
    TUBE_METHODS,
    InitialPopulation,
    JobCreate,
    JobKind,
    JobSettings,
    MonteCarloSettings,
    SensitivitySettings,
    SimulateSettings,
    SobolSelection,
    Spec,
    TubeMethod,
    example_jobs,
)
from app.spec.limits import CROSS_FIELD_RULES, LIMITS, Limit
from app.spec.migrate import SPEC_VERSION, migrate
from app.spec.parameters import PAPER_PARAMETERS, PARAMETER_NAMES, UNCERTAIN_PARAMETERS, UncertainDef, UncertainName

__all__ = [
    "CROSS_FIELD_RULES",
    "DEFAULT_MONTECARLO_N",
    "DEFAULT_SEED",
    "DEFAULT_SOBOL_N",
    "DEFAULT_TUBE_BUDGET",
    "DEFAULT_TUBE_METHOD",
    "LIMITS",
    "PAPER_ALTITUDES_M",
    "PAPER_GENERATIONS",
    "PAPER_PARAMETERS",
    "PAPER_POPULATION",
    "PARAMETER_NAMES",
    "SPEC_VERSION",
    "TUBE_METHODS",
    "UNCERTAIN_PARAMETERS",
    "AltitudeTrigger",
    "Atmosphere",
    "Capsule",
    "Case",
    "CaseError",
    "Deployment",
    "InitialPopulation",
    "IntegratorSettings",
    "JobCreate",
    "JobKind",
    "JobSettings",
    "Limit",
    "Loc",
    "ModelSwitches",
    "MonteCarloSettings",
    "Problem",
    "ResolvedModel",
    "SensitivitySettings",
    "SimulateSettings",
    "SobolSelection",
    "Spec",
    "SpecModel",
    "Stage",
    "StandardAtmosphere",
    "TimeTrigger",
    "Trigger",
    "TubeMethod",
    "UncertainDef",
    "UncertainName",
    "UncertainParameter",
    "Wind",
    "altitude_window_m",
    "box_problems",
    "case_problems",
    "dotted",
    "example_jobs",
    "field_to_loc",
    "migrate",
    "resolve_altitudes",
]
