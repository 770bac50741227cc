"""What each job kind computes: engine calls in, a GeoJSON result and a JSON summary out.

Kept apart from the Celery tasks so that the mapping from a resolved job to the engine can be read
(and run from a notebook) without a broker. Every runner takes the job's resolved settings as they
were stored at submission; nothing is parsed or defaulted here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from app.engine.descent_model import Progress
from app.engine.reach.settings import TubeSettings
from app.preflight import ResolvedJob
from app.spec import Case, MonteCarloSettings, SensitivitySettings, SimulateSettings
from worker.pacing import paced


@dataclass(frozen=True)
class Outcome:
    """A finished job: the GeoJSON FeatureCollection, a JSON summary and the simulations it used."""

    result: dict[str, Any]
    summary: dict[str, Any]
    simulations: int


def run_simulate(case: Case, settings: SimulateSettings, progress: Progress) -> Outcome:
    """The nominal descent: its track as a LineString with altitudes, and the landing point."""
    from app.engine import simulate
    from app.engine.day import with_day
    from app.engine.geo import feature_collection, linestring_feature, point_feature

    progress(0.05, "simulate")
    traj = simulate(case)
    summary: dict[str, Any] = {"status": traj.status, "steps": traj.steps, "landing": dict(traj.landing)}
    features = []
    if len(traj.time_s):
        step = max(1, len(traj.time_s) // 1000)  # a readable track, not every integrator step
        keep = list(range(0, len(traj.time_s), step))
        if keep[-1] != len(traj.time_s) - 1:
            keep.append(len(traj.time_s) - 1)
        features.append(
            linestring_feature(
                traj.lon_deg[keep],
                traj.lat_deg[keep],
                {"kind": "nominal", "times_s": [round(float(t), 3) for t in traj.time_s[keep]]},
                altitude_m=traj.altitude_m[keep],
            )
        )
    if traj.landed:
        landing = traj.landing
        features.append(
            point_feature(
                landing["lon_deg"],
                landing["lat_deg"],
                {"kind": "landing", "altitude_m": case.ground_altitude_m, "time_s": landing["time_s"]},
            )
        )
    progress(1.0, "simulate")
    result = feature_collection(features, {"kind": "simulate", **summary})
    return Outcome(with_day(case, result), with_day(case, summary), 1)


def run_montecarlo(
    case: Case, settings: MonteCarloSettings, progress: Progress, budget: int | None, paced_s: float = 1.0
) -> Outcome:
    """Target-shooting Monte Carlo: clouds, hulls and landing statistics per altitude."""
    from app.engine.day import with_day
    from app.engine.montecarlo import run_montecarlo as engine_montecarlo

    n = settings.n

    def simulated(rows: int) -> None:
        # The engine's own scale: the nominal rides as row 0, the runs are 95 % of the job.
        progress(0.95 * min(1.0, rows / (n + 1)), "montecarlo: simulate")

    result = engine_montecarlo(
        # Pieces of about paced_s each (worker.pacing): a cancel, the progress and the heartbeat
        # are seen every second or so whatever n is and however loaded the machine.
        paced(case, simulated, paced_s),
        n,
        settings.altitudes_m,
        settings.seed,
        progress,
        design=settings.design,
        parameters=settings.parameters,
        budget=budget,
    )
    summary = with_day(case, result.to_json(include_points=False))  # the GeoJSON has the day already
    geojson = result.to_geojson(case, zones=settings.zones)
    return Outcome(geojson, summary, int(summary.get("n_simulations", result.n + 1)))


def run_sensitivity(
    case: Case, settings: SensitivitySettings, progress: Progress, budget: int | None, paced_s: float = 1.0
) -> Outcome:
    """Sobol' indices; the result has one Feature without geometry that carries them."""
    from app.engine.day import with_day
    from app.engine.sensitivity import run_sobol

    sampled = settings.n * settings.runs_per_base

    def simulated(rows: int) -> None:
        # The engine's scale: its first call is the nominal alone, then the sampled rows.
        progress(min(1.0, max(rows - 1, 0) / sampled), "sobol: evaluate")

    result = run_sobol(
        paced(case, simulated, paced_s),
        settings.n,
        settings.altitudes_m,
        settings.seed,
        progress,
        parameters=settings.parameters,
        budget=budget,
        second_order=settings.second_order,
    )
    doc = result.to_json()
    # RFC 7946 allows a Feature with a null geometry: the indices are not a place, but the result
    # endpoint still speaks GeoJSON for every kind.
    feature = {"type": "Feature", "geometry": None, "properties": {"kind": "sensitivity", **doc}}
    fc = with_day(case, {"type": "FeatureCollection", "features": [feature]})
    return Outcome(fc, with_day(case, doc), int(result.n_simulations))


def run_tube_faces(case: Case, settings: TubeSettings, progress: Progress, paced_s: float = 1.0) -> Outcome:
    """A faces tube in this process: every refinement round is one batch on all of this process's threads."""
    from dataclasses import replace

    from app.engine.day import day_properties
    from app.engine.reach.faces import compute_faces_tube

    last = [0.0, "plan"]

    def report(fraction: float, stage: str) -> None:
        last[:] = [fraction, stage]
        progress(fraction, stage)

    # Between two pieces of a batch the last progress is said again: the heartbeat, and a cancel
    # raised from it, are seen about every paced_s even inside one refinement round.
    model = paced(case, lambda rows: progress(float(last[0]), str(last[1])), paced_s)
    result = compute_faces_tube(model, settings, report)
    # The paced wrapper is not a Case: the day's context comes from the case itself.
    result = replace(result, day=day_properties(case), deployment_utc=case.deployment.utc)
    metrics = result.metrics()
    return Outcome(result.to_geojson(case), metrics, int(metrics.get("simulations", 0)))


def run_local(job: ResolvedJob, progress: Progress, paced_s: float = 1.0) -> Outcome:
    """Run a job that needs no fan-out (every kind but a moead tube) in this process.

    ``paced_s``: seconds of engine work between two progress calls (0: the engine's own batches).
    """
    s = job.settings
    if isinstance(s, SimulateSettings):
        return run_simulate(job.case, s, progress)
    if isinstance(s, MonteCarloSettings):
        return run_montecarlo(job.case, s, progress, job.budget, paced_s)
    if isinstance(s, SensitivitySettings):
        return run_sensitivity(job.case, s, progress, job.budget, paced_s)
    if isinstance(s, TubeSettings) and s.method == "faces":
        return run_tube_faces(job.case, s, progress, paced_s)
    raise TypeError(f"a {job.kind.value} job is not run locally")
