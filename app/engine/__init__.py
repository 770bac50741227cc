"""Framework-free numeric core: atmosphere, wind, the 9-DOF model, batch integration, uncertainty.

Imports nothing from `app` outside `app.engine` but the spec models (`app.spec`: the Case is one),
and no web, queue or database framework.
"""

from app.engine.case import Case, UncertainParameter, load_case
from app.engine.descent_model import DescentModel, MapParameter
from app.engine.errors import CaseError
from app.engine.simulation import BatchResult, Trajectory, simulate, simulate_batch

__all__ = [
    "BatchResult",
    "Case",
    "CaseError",
    "DescentModel",
    "MapParameter",
    "Trajectory",
    "UncertainParameter",
    "load_case",
    "simulate",
    "simulate_batch",
]
