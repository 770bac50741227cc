"""The results' shapes, per job kind: GeoJSON FeatureCollections whose features say what they are
in ``properties.kind`` (models for the OpenAPI document of ``GET /jobs/{id}/result``).

Coordinates are [longitude, latitude] degrees (WGS 84, RFC 7946), polygons closed with
counter-clockwise exteriors; altitudes are metres above sea level; east/north are metres in the
case's local frame about the deployment point. The models document what the workers write
(``worker.runners``, ``app.engine.reach``) and ``tests/api/test_result_models.py`` holds real
results of every kind to them; extra properties may be added later, so they are allowed.
"""

from __future__ import annotations

from typing import Any, Generic, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field

Position = list[float]
G = TypeVar("G")
P = TypeVar("P")


class _Open(BaseModel):
    model_config = ConfigDict(extra="allow")


class _Feature(_Open, Generic[G, P]):
    # A GeoJSON Feature; each subclass names its geometry G and its properties P.
    type: Literal["Feature"]
    geometry: G
    properties: P


# -- geometries ------------------------------------------------------------------------------------
class PointGeometry(_Open):
    type: Literal["Point"]
    coordinates: Position


class MultiPointGeometry(_Open):
    type: Literal["MultiPoint"]
    coordinates: list[Position]


class LineStringGeometry(_Open):
    type: Literal["LineString"]
    coordinates: list[Position] = Field(description="[lon, lat] or [lon, lat, altitude_m].")


class PolygonGeometry(_Open):
    type: Literal["Polygon"]
    coordinates: list[list[Position]] = Field(description="Exterior ring first (counter-clockwise), then holes.")


class MultiPolygonGeometry(_Open):
    type: Literal["MultiPolygon"]
    coordinates: list[list[list[Position]]] = Field(description="Polygons, each exterior ring first, then holes.")


# -- beside the worst case (issue 14, docs/live.md): probability regions, time windows, zones -----
class TimeWindowProperties(_Open):
    time_earliest_s: float | None = Field(default=None, description="First Monte Carlo crossing, s after deployment.")
    time_nominal_s: float | None = Field(default=None, description="The nominal run's crossing, s after deployment.")
    time_latest_s: float | None = Field(default=None, description="Latest Monte Carlo crossing, s after deployment.")


class ProbabilityProperties(_Open):
    kind: Literal["probability"]
    level: float = Field(description="Probability the region holds: 0.5, 0.95 or 0.997 (highest-density region).")
    altitude_m: float
    area_m2: float
    n_samples: int = Field(description="Crossings of the cloud the region was estimated from.")
    reliable: bool = Field(description="At least 10 samples lie beyond the level.")


class ProbabilityFeature(_Feature[PolygonGeometry | MultiPolygonGeometry, ProbabilityProperties]):
    pass


class ZoneProperties(_Open):
    kind: Literal["zone"]
    name: str
    reachable: bool | None = Field(description="The ground ring intersects the zone (null without a ground ring).")
    altitudes_m: list[float] = Field(description="Ring altitudes whose ring intersects the zone.")
    probability: float | None = Field(description="Share of the Monte Carlo landings inside the zone.")
    probability_ci: list[float] | None = Field(description="Its exact 95 % Clopper-Pearson interval.")
    n_samples: int = Field(description="Monte Carlo landings (failed runs are not samples).")
    closest_m: float | None = Field(description="Distance from the ground ring when not reachable, m.")


class ZoneFeature(_Feature[PolygonGeometry, ZoneProperties]):
    pass


# -- simulate ---------------------------------------------------------------------------------------
class SimulateTrackProperties(_Open):
    kind: Literal["nominal"]


class SimulateLandingProperties(_Open):
    kind: Literal["landing"]
    altitude_m: float = Field(description="The ground altitude.")
    time_s: float = Field(description="Time from deployment to landing.")


class SimulateTrack(_Feature[LineStringGeometry, SimulateTrackProperties]):
    """The nominal descent, thinned to about 1,000 positions [lon, lat, altitude_m]."""


class SimulateLanding(_Feature[PointGeometry, SimulateLandingProperties]):
    pass


class SimulateResult(_Open):
    """A simulate job: the nominal track and, if it landed, the landing point."""

    type: Literal["FeatureCollection"]
    features: list[SimulateTrack | SimulateLanding]
    properties: dict[str, Any] | None = Field(
        default=None, description="kind 'simulate', status, steps and the landing (east_m, north_m, time_s, ...)."
    )


# -- montecarlo -------------------------------------------------------------------------------------
class _AtAltitude(_Open):
    altitude_m: float = Field(description="Altitude of the cloud; the ground altitude is the landing.")
    landing: bool = Field(description="True for the ground (landing) altitude.")


class CloudProperties(_AtAltitude, TimeWindowProperties):
    kind: Literal["montecarlo_cloud"]
    n_points: int = Field(description="Runs that crossed this altitude.")
    n_failed: int = Field(description="Runs whose simulation failed (left out everywhere).")
    n_not_crossed: int = Field(description="Successful runs that never crossed this altitude.")


class NominalPointProperties(_AtAltitude):
    kind: Literal["nominal"]
    east_m: float
    north_m: float


class MeanProperties(_AtAltitude):
    kind: Literal["mean"]
    mean_east_m: float
    mean_north_m: float
    cov_m2: list[list[float]] = Field(description="2 x 2 covariance of east/north, m2.")
    cep_m: float = Field(description="Circular error probable about the mean (50 % of the points), m.")
    cep_nominal_m: float | None = Field(default=None, description="The same about the nominal crossing, m.")


class HullProperties(_AtAltitude):
    kind: Literal["convex_hull", "concave_hull"]
    area_m2: float
    ratio: float | None = Field(default=None, description="Concave hull: shapely's concavity ratio.")


class EllipseProperties(_AtAltitude):
    kind: Literal["ellipse"]
    probability: float = Field(description="0.5, 0.95 or 0.9973 of a bivariate Gaussian.")
    semi_major_m: float
    semi_minor_m: float
    azimuth_deg: float = Field(description="Of the major axis, clockwise from north.")
    area_m2: float


class CloudFeature(_Feature[MultiPointGeometry, CloudProperties]):
    pass


class PointStatFeature(_Feature[PointGeometry, NominalPointProperties | MeanProperties]):
    pass


class AreaFeature(_Feature[PolygonGeometry, HullProperties | EllipseProperties]):
    pass


class MonteCarloResult(_Open):
    """A montecarlo job: per altitude its cloud, nominal and mean points, hulls, probability ellipses and
    highest-density regions; one feature per hazard zone of ``job.zones``."""

    type: Literal["FeatureCollection"]
    features: list[CloudFeature | PointStatFeature | AreaFeature | ProbabilityFeature | ZoneFeature]


# -- sensitivity ------------------------------------------------------------------------------------
class SobolOutput(_Open):
    names: list[str]
    S1: list[float | None] = Field(description="First-order indices, in names order.")
    S1_conf: list[float | None] = Field(description="Their 95 % bootstrap half widths.")
    ST: list[float | None] = Field(description="Total-order indices.")
    ST_conf: list[float | None]
    n_base: int
    n_dropped: int = Field(description="Base rows dropped because a run failed.")
    variance: float | None
    selected: list[str] = Field(description="Parameters kept by the screening for this output.")


class SensitivityProperties(_Open):
    kind: Literal["sensitivity"]
    names: list[str] = Field(description="The parameters analysed.")
    n_base: int = Field(description="Sobol' base count N.")
    n_simulations: int
    n_failed: int
    seed: int
    altitudes_m: list[float]
    selected: list[str] = Field(description="Union of the per-output selections: what a tube should vary.")
    outputs: dict[str, SobolOutput] = Field(
        description="landing_distance_m, and east_m@<h> / north_m@<h> per altitude."
    )


class SensitivityFeature(_Feature[None, SensitivityProperties]):
    """The indices are not a place: one Feature with a null geometry (RFC 7946 allows it)."""


class SensitivityResult(_Open):
    type: Literal["FeatureCollection"]
    features: list[SensitivityFeature]


# -- tube -------------------------------------------------------------------------------------------
class RingProperties(TimeWindowProperties):
    kind: Literal["ring"]
    altitude_m: float
    ring_area_m2: float
    mc_inside_share: float | None = Field(description="Share of the Monte Carlo points inside the ring.")
    area_over_mc_hull: float | None = Field(description="Ring area over the Monte Carlo convex hull's.")
    mc_hull_area_m2: float | None
    mc_points: int
    n_candidates: int = Field(description="Boundary candidates the ring was built from.")
    max_radius_m: float
    nominal_east_m: float
    nominal_north_m: float
    nominal_lonlat: Position
    n_vertices: int = Field(
        description="moead: vertices on the rings' common angular grid; faces: vertices of every exterior and hole."
    )
    n_parts: int | None = Field(default=None, description="faces: polygons of the region (a MultiPolygon when > 1).")
    n_holes: int | None = Field(default=None, description="faces: holes of the region (unreachable pockets).")


class RingLevelProperties(_Open):
    kind: Literal["ring_level"]
    altitude_m: float
    area_m2: float
    n_parts: int
    n_holes: int
    computed: bool = Field(description="True at a job altitude; else traced from the mesh moved linearly in altitude.")


class TubeNominalProperties(_Open):
    kind: Literal["nominal"]
    altitudes_m: list[float] = Field(description="Altitude of each position of the LineString.")


class TubeMonteCarloProperties(_Open):
    kind: Literal["montecarlo"]
    altitude_m: float
    n: int


class TubeLandingProperties(TimeWindowProperties):
    kind: Literal["landing"]
    altitude_m: float


class RingFeature(_Feature[PolygonGeometry | MultiPolygonGeometry, RingProperties]):
    """A ring: a Polygon (moead: 360 vertices star-shaped about O^H) or a MultiPolygon with holes (faces)."""


class RingLevelFeature(_Feature[PolygonGeometry | MultiPolygonGeometry, RingLevelProperties]):
    """faces: the region on the slider's fine altitude grid (docs/tube.md)."""


class TubeTrackFeature(_Feature[LineStringGeometry, TubeNominalProperties]):
    pass


class TubeCloudFeature(_Feature[MultiPointGeometry, TubeMonteCarloProperties]):
    pass


class TubeLandingFeature(_Feature[PointGeometry, TubeLandingProperties]):
    pass


class TubeResult(_Open):
    """A tube job: one ring per altitude (the ground ring is the landing footprint) with its
    crossing-time window, the faces method's ring levels for the slider, the nominal track, the Monte
    Carlo check's points and highest-density regions per altitude, the nominal landing, and one
    feature per hazard zone of ``job.zones``."""

    type: Literal["FeatureCollection"]
    features: list[
        RingFeature
        | RingLevelFeature
        | TubeTrackFeature
        | TubeCloudFeature
        | TubeLandingFeature
        | ProbabilityFeature
        | ZoneFeature
    ]


RESULT_MODELS: dict[str, type[BaseModel]] = {
    "simulate": SimulateResult,
    "montecarlo": MonteCarloResult,
    "sensitivity": SensitivityResult,
    "tube": TubeResult,
}
"""The result model of each job kind."""
