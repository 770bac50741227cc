"""The reachable tube by MOEA/D: eight bi-objective subproblems per altitude (paper sections 4.2-5).

Three steps, each a pure function whose inputs and outputs pickle and round-trip through JSON, so a
service can fan the middle one out over workers:

* :func:`plan_tube` (:mod:`.subproblem`) simulates the nominal descent once (u = 0) to get O^H at
  every altitude (and, for a seeded start, the seed design in the same batch) and returns one
  :class:`Subproblem` per (altitude, frame, quadrant): the four quadrant problems of equations
  (17)-(20) in S_O^H and the four in the frame rotated by 45 degrees.
* :func:`solve_subproblem` / :func:`solve_subproblems` (:mod:`.moead`) run pymoo's MOEA/D
  (Tchebycheff, neighbourhood 20, neighbour-mating probability 0.9, SBX + polynomial mutation) on
  subproblems. Several subproblems given together run in lock step: each round every MOEA/D asks for
  its next offspring and all of them are simulated in one ``simulate_batch`` call. Lock step changes
  nothing in any single run (each has its own seed and sees only its own evaluations), it only
  batches the simulations. Every simulation records the crossing of *every* job altitude, and a
  vector already simulated in this process is never simulated again (cache by vector).
* :func:`assemble_tube` (:mod:`.assembly`) builds the ring at each altitude from the boundary
  candidates of *all* subproblems (a point found by a 9 km subproblem can be on the 1 km boundary),
  resamples the rings to one angular grid, and compares them with an independent Monte Carlo cloud of
  the same case.

:func:`compute_tube` does the three locally, one process per core (:func:`solve_local`; both in
:mod:`.local`). :class:`TubeSettings`, the paper's constants, the job-field checks, the seed designs
and the budget arithmetic are in :mod:`.settings`.

The model is either an :class:`app.engine.Case` (simulated by ``app.engine.simulate_batch``) or any
object with the same ``uncertainty``, ``ground_altitude_m`` and ``deployment.altitude_m`` plus its own
``simulate_batch(U, altitudes_m)``, ``nominal_track()`` and ``enu_to_lonlat(east_m, north_m)``
methods (:mod:`.model` dispatches between the two); :class:`LinearMap` (:mod:`.linear`) is one, used
to check the optimiser against a known image.
"""

from __future__ import annotations

from app.engine.reach.assembly import AltitudeMetrics, TubeResult, assemble_tube
from app.engine.reach.linear import LinearMap
from app.engine.reach.local import compute_tube, lockstep_groups, solve_local
from app.engine.reach.moead import solve_subproblem, solve_subproblems
from app.engine.reach.settings import PAPER_ALTITUDES_M, PAPER_PARAMETERS, TubeSettings, seed_count, seed_design
from app.engine.reach.subproblem import Subproblem, SubproblemResult, plan_tube

__all__ = [
    "PAPER_ALTITUDES_M",
    "PAPER_PARAMETERS",
    "AltitudeMetrics",
    "LinearMap",
    "Subproblem",
    "SubproblemResult",
    "TubeResult",
    "TubeSettings",
    "assemble_tube",
    "compute_tube",
    "lockstep_groups",
    "plan_tube",
    "seed_count",
    "seed_design",
    "solve_local",
    "solve_subproblem",
    "solve_subproblems",
]
