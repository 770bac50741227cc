"""A tracked state (``spec.state``): where radar or the beacon saw the capsule during the descent.

With a state, a job predicts the rest of the descent from it (issue 14): the engine starts there
(``app.engine.live.state``), the deployment's uncertain parameters give way to the state's
measurement uncertainty (:data:`app.spec.parameters.STATE_PARAMETERS`, half widths from
``state.half_widths``), and the wind, density, drag-area and mass uncertainties stay.
:func:`tracked_case` makes that swap once, when the job is resolved (``app.preflight``).
"""

from __future__ import annotations

from datetime import datetime
from typing import TYPE_CHECKING, Annotated, Any, Self

from pydantic import Field, Strict, field_validator, model_validator
from pydantic_core import PydanticCustomError

from app.spec.base import SpecModel, described, raise_problems
from app.spec.errors import Problem
from app.spec.limits import LIMITS
from app.spec.parameters import DEPLOYMENT_PARAMETERS, STATE_PARAMETERS

if TYPE_CHECKING:
    from app.spec.case import Case

Velocity = Annotated[float, Strict(), LIMITS["state.velocity_enu_mps[]"]]


class StateHalfWidths(SpecModel):
    """Measurement uncertainty of the state: half widths of the box around it, per axis."""

    position_m: Annotated[float, LIMITS["state.half_widths.position_m"]] = described(
        "Half width of each position coordinate (east, north, up), m."
    )
    velocity_mps: Annotated[float, LIMITS["state.half_widths.velocity_mps"]] = described(
        "Half width of each velocity component (east, north, up), m/s."
    )


class TrackedState(SpecModel):
    """A state of the capsule during the descent (its centre of mass), e.g. a radar fix."""

    time_s: Annotated[float, LIMITS["state.time_s"]] | None = described(
        "Time of the state, s after deployment (or give `utc`).", default=None
    )
    utc: Annotated[str, Field(max_length=64)] | None = described(
        "Time of the state, ISO 8601 with a zone (needs the deployment's UTC), instead of `time_s`.", default=None
    )
    latitude_deg: Annotated[float, LIMITS["state.latitude_deg"]] = described("WGS84 latitude, deg.")
    longitude_deg: Annotated[float, LIMITS["state.longitude_deg"]] = described("WGS84 longitude, deg.")
    altitude_m: Annotated[float, LIMITS["state.altitude_m"]] = described(
        "Altitude above sea level of the capsule's centre of mass, m."
    )
    velocity_enu_mps: Annotated[tuple[Velocity, ...], Strict(False)] = described(
        "Velocity [east, north, up], m/s (up is negative while descending).",
        json_schema_extra={"minItems": 3, "maxItems": 3},
    )
    stage: Annotated[str, Field(max_length=100)] = described("Name of the parachute stage attached (the case's).")
    time_in_stage_s: Annotated[float, LIMITS["state.time_in_stage_s"]] = described(
        "Time since that stage was triggered, s (its inflation and reefing continue from there)."
    )
    half_widths: StateHalfWidths = described("Measurement uncertainty of position and velocity.")

    @field_validator("velocity_enu_mps", mode="before")
    @classmethod
    def _three_components(cls, value: Any) -> Any:
        if isinstance(value, list | tuple) and len(value) != 3:
            raise PydanticCustomError(
                "three_components", "must be 3 numbers [east, north, up], got {n}", {"n": len(value)}
            )
        return value

    @field_validator("utc")
    @classmethod
    def _iso_with_zone(cls, value: str | None) -> str | None:
        if value is None:
            return value
        try:
            t = datetime.fromisoformat(value.replace("Z", "+00:00"))
        except ValueError:
            raise PydanticCustomError("utc", "{v!r} is not an ISO 8601 time", {"v": value}) from None
        if t.tzinfo is None:
            raise PydanticCustomError("utc", "{v!r} has no zone: write it as ...Z or ...+08:00", {"v": value})
        return value

    @model_validator(mode="after")
    def _one_time(self) -> Self:
        problems = []
        if (self.time_s is None) == (self.utc is None):
            problems.append(Problem(("time_s",), "give the state's time as exactly one of time_s or utc"))
        elif self.time_s is not None and self.time_in_stage_s > self.time_s:
            problems.append(
                Problem(("time_in_stage_s",), f"{self.time_in_stage_s:g} s in the stage is longer than the "
                        f"{self.time_s:g} s since deployment")
            )  # fmt: skip
        raise_problems("TrackedState", problems)
        return self

    def time_after_deployment_s(self, deployment_utc: Any = None) -> float:
        """``time_s``, or ``utc`` minus the deployment's UTC (an aware datetime or ISO text), s."""
        if self.time_s is not None:
            return float(self.time_s)
        assert self.utc is not None
        t = datetime.fromisoformat(self.utc.replace("Z", "+00:00"))
        if isinstance(deployment_utc, str):
            deployment_utc = datetime.fromisoformat(deployment_utc.replace("Z", "+00:00"))
        if not isinstance(deployment_utc, datetime):
            raise ValueError("state.utc needs the deployment's UTC")
        return (t - deployment_utc).total_seconds()


def state_problems(case: Case) -> list[Problem]:
    """The state against its case: a stage the case has, between the ground and the deployment, a
    time after the deployment; state parameters only with a state."""
    st = case.state
    problems: list[Problem] = []
    if st is None:
        # Without a state there is nothing for them to perturb (a resolved tracked job has them).
        return [
            Problem(("uncertainty", i, "name"), f"{p.name} perturbs a tracked state: it needs spec.state")
            for i, p in enumerate(case.uncertainty)
            if p.name in STATE_PARAMETERS
        ]
    stages = [s.name for s in case.stages]
    if st.stage not in stages:
        problems.append(Problem(("state", "stage"), f"{st.stage!r} is not a stage of this case ({', '.join(stages)})"))
    elif (k := stages.index(st.stage)) + 1 < len(stages):
        # The next stage must still lie ahead of the state, else the state is in that stage already.
        nxt = case.stages[k + 1]
        trig = nxt.trigger
        ahead = st.altitude_m > trig.value if trig.kind == "altitude" else st.time_s is None or st.time_s <= trig.value
        if not ahead:
            unit = "m" if trig.kind == "altitude" else "s"
            problems.append(
                Problem(("state", "stage"), f"stage {nxt.name!r} is triggered at {trig.value:g} {unit}, before this "
                        f"state: the state is under {nxt.name!r} (or later), not {st.stage!r}")
            )  # fmt: skip
    ground, top = case.ground_altitude_m, case.deployment.altitude_m
    if st.altitude_m <= ground:
        problems.append(Problem(("state", "altitude_m"), f"{st.altitude_m:g} m is not above the ground ({ground:g} m)"))
    elif st.altitude_m > top:
        problems.append(
            Problem(("state", "altitude_m"), f"{st.altitude_m:g} m is above the deployment altitude ({top:g} m): "
                    "a tracked state comes after the deployment")
        )  # fmt: skip
    if st.time_s is not None and st.time_s >= case.integrator.max_time_s:
        problems.append(
            Problem(("state", "time_s"), f"{st.time_s:g} s is not before integrator.max_time_s "
                    f"({case.integrator.max_time_s:g} s), where every descent stops")
        )  # fmt: skip
    deployment_utc = case.deployment.utc
    if st.utc is not None:
        if deployment_utc is None:
            problems.append(Problem(("state", "utc"), "needs deployment.utc; or give state.time_s"))
        else:
            t = st.time_after_deployment_s(deployment_utc)
            if t < 0:
                problems.append(Problem(("state", "utc"), f"is {-t:g} s before the deployment"))
            elif st.time_in_stage_s > t:
                problems.append(Problem(("state", "time_in_stage_s"), f"longer than the {t:g} s since deployment"))
    return problems


def tracked_case(case: Case) -> Case:
    """The case as a job from its state flies it: the deployment's uncertain parameters replaced by
    the state's position and velocity half widths (Gaussian, sigma = half width / 3, as every
    parameter by default); the others kept. Without a state, the case itself."""
    from app.spec.case import UncertainParameter

    st = case.state
    if st is None:
        return case
    kept = [p for p in case.uncertainty if p.name not in DEPLOYMENT_PARAMETERS and p.name not in STATE_PARAMETERS]
    hw = {"m": st.half_widths.position_m, "m/s": st.half_widths.velocity_mps}
    added = [
        UncertainParameter.model_validate({"name": name, "half_width": hw[unit]})
        for name, unit in STATE_PARAMETERS.items()
    ]
    values = {name: getattr(case, name) for name in type(case).model_fields}
    values["uncertainty"] = (*kept, *added)
    return type(case).model_construct(_fields_set=case.model_fields_set | {"uncertainty"}, **values)
