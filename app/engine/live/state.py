"""Descents from a tracked state (``spec.state``): the engine's start state of every row.

The tracked state gives the capsule's centre of mass (position, velocity), the stage attached and
how long it has been attached. The rest of the state is not measured; it is taken from the stage's
quasi-steady equilibrium:

* attitude: under a canopy the system hangs along the relative wind, canopy above and capsule
  below the hinge. Both bodies' axes are put along the air-relative velocity v - w(h) (the
  nominal wind at the state's altitude): the capsule's body x (hinge -> centre of mass) along it,
  the canopy's (hinge -> canopy) against it, as at deployment (``app.engine.uncertainty``);
* rates: zero (no swing). A real swing of a few degrees decays within a few periods under the
  hinge and canopy damping, and moves the landing by metres, far inside the position half width.

Each row of U adds its state offsets (``state_east_m`` ... ``state_v_up_mps``, in that order) to the
measured position and velocity; its wind and air deviations apply on the way down as always.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from app.engine.dynamics import state_vector
from app.engine.geo import lonlat_to_enu_m
from app.engine.simulation import StartState
from app.engine.uncertainty import _body_quaternion, deviation_matrix
from app.engine.wind import wind_components_mps
from app.spec.parameters import STATE_PARAMETERS

if TYPE_CHECKING:
    from app.engine.case import Case

FloatArray = npt.NDArray[np.float64]

__all__ = ["equilibrium_attitudes", "measured_state", "start_state"]


def measured_state(case: Case) -> tuple[FloatArray, FloatArray]:
    """The state's capsule position (east, north, up) in the case's frame, m, and velocity (e, n, u), m/s."""
    st = case.state
    assert st is not None
    dep = case.deployment
    east, north = lonlat_to_enu_m(st.longitude_deg, st.latitude_deg, dep.latitude_deg, dep.longitude_deg)
    pos = np.array([float(east), float(north), st.altitude_m])
    return pos, np.asarray(st.velocity_enu_mps, dtype=np.float64)


def equilibrium_attitudes(
    case: Case, velocity_mps: FloatArray, altitude_m: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Capsule and canopy quaternions (N, 4) of the quasi-steady descent: both along the relative wind."""
    we, wn = wind_components_mps(case.wind.speed_mps, case.wind.direction_from_deg)
    alts = np.asarray(case.wind.altitudes_m, dtype=np.float64)
    v = np.atleast_2d(velocity_mps)
    h = np.broadcast_to(np.asarray(altitude_m, dtype=np.float64), (v.shape[0],))
    rel = v - np.column_stack([np.interp(h, alts, we), np.interp(h, alts, wn), np.zeros(len(h))])
    norm = np.linalg.norm(rel, axis=1)
    # No relative wind (hovering in a gust): hang straight down.
    d = np.where(norm[:, None] > 1e-9, rel / np.maximum(norm, 1e-12)[:, None], np.array([0.0, 0.0, -1.0]))
    qc = np.array([_body_quaternion(*row) for row in d])
    qp = np.array([_body_quaternion(*(-row)) for row in d])
    return qc, qp


def start_state(case: Case, U: npt.ArrayLike | None) -> StartState | None:
    """The start of every row of U from the case's tracked state; None when the case has none.

    Parameters
    ----------
    case : a Case with ``state`` (else None is returned and the descents start at deployment).
    U : (N, k) deviations in the case's order, or None for one nominal row.
    """
    st = case.state
    if st is None:
        return None
    Uarr = deviation_matrix(case, U)
    names = case.parameter_names
    pos, vel = measured_state(case)
    offsets = np.zeros((Uarr.shape[0], len(STATE_PARAMETERS)))
    for j, name in enumerate(STATE_PARAMETERS):
        if name in names:
            offsets[:, j] = Uarr[:, names.index(name)]
    positions = pos + offsets[:, :3]
    velocities = vel + offsets[:, 3:]
    qc, qp = equilibrium_attitudes(case, velocities, positions[:, 2])
    zeros = np.zeros(3)
    y = state_vector(positions, velocities, qc, zeros, qp, zeros, case.capsule.cg_from_hinge_m)
    time_s = st.time_after_deployment_s(case.deployment.utc)
    stage = [s.name for s in case.stages].index(st.stage)
    return StartState(state=y, time_s=time_s, stage=stage, stage_time_s=time_s - st.time_in_stage_s)
