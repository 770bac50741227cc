"""What a result Feature is, and how to say it to a person: shared by KML, CZML and the standalone map.

Every job kind's result is a GeoJSON FeatureCollection, but the kinds name their features differently
(a tube's cloud is ``montecarlo``, a Monte Carlo job's is ``montecarlo_cloud``). `role` maps them all
onto one vocabulary, so each output draws a cloud as a cloud whatever job made it:

========== =====================================================================================
role       features
========== =====================================================================================
ring       tube rings (``kind: ring``), Polygon or MultiPolygon with ``altitude_m``
hull       Monte Carlo hulls (``convex_hull``, ``concave_hull``, ``hull``)
ellipse    Monte Carlo chi-square ellipses (``ellipse`` with ``probability``)
probability highest-density regions (``probability`` with ``level``), issue 14
zone       hazard zones (``zone`` with ``name``, ``reachable``, ``probability``), issue 14
cloud      Monte Carlo points (``montecarlo``, ``montecarlo_cloud``), MultiPoint
mean       the cloud's mean (Point with ``cep_m``): the CEP circle's centre
track      the nominal trajectory (``nominal`` LineString), with altitudes when known
point      the nominal point at one altitude (``nominal`` Point of a Monte Carlo job)
observed   a tracked state or the track so far (``track``, ``state``), issue 14
landing    the nominal landing point
========== =====================================================================================
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

HULL_KINDS = ("hull", "convex_hull", "concave_hull")
CLOUD_KINDS = ("montecarlo", "montecarlo_cloud")


def number(value: Any) -> float | None:
    """A finite float, or None for anything missing or not a number."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value) if math.isfinite(value) else None


def features_of(collection: dict[str, Any]) -> list[dict[str, Any]]:
    """The Features of a FeatureCollection that have a geometry (others have nothing to draw)."""
    if not isinstance(collection, dict) or collection.get("type") != "FeatureCollection":
        return []
    return [f for f in collection.get("features") or [] if isinstance(f, dict) and isinstance(f.get("geometry"), dict)]


def props_of(feature: dict[str, Any]) -> dict[str, Any]:
    props = feature.get("properties")
    return props if isinstance(props, dict) else {}


def role(feature: dict[str, Any]) -> str:
    """The feature's role on a map (see the module table); "other" when it is none of them."""
    props = props_of(feature)
    gtype = (feature.get("geometry") or {}).get("type", "")
    kind = props.get("kind")
    if not isinstance(kind, str):
        # Untagged data still shows: classify by geometry, as the browser page does.
        return {"Polygon": "ring", "MultiPolygon": "ring", "LineString": "track", "MultiPoint": "cloud"}.get(
            gtype, "landing" if gtype == "Point" else "other"
        )
    if kind == "ring":
        return "ring"
    if kind in HULL_KINDS:
        return "hull"
    if kind in CLOUD_KINDS:
        return "cloud"
    if kind == "nominal":
        return "track" if gtype in ("LineString", "MultiLineString") else "point"
    if kind in ("track", "state"):
        return "observed"
    if kind in ("ellipse", "probability", "zone", "mean", "landing"):
        return kind
    return "other"


def positions(geometry: dict[str, Any]) -> Iterable[Sequence[float]]:
    """Every position of a GeoJSON geometry (nested coordinates flattened)."""

    def walk(node: Any) -> Iterable[Sequence[float]]:
        if isinstance(node, list | tuple) and node and isinstance(node[0], int | float):
            yield node
        elif isinstance(node, list | tuple):
            for child in node:
                yield from walk(child)

    return walk(geometry.get("coordinates", []))


def bounds(features: Iterable[dict[str, Any]]) -> tuple[float, float, float, float] | None:
    """(west, south, east, north) in degrees over all features, or None when there is nothing."""
    lons: list[float] = []
    lats: list[float] = []
    for feature in features:
        for pos in positions(feature.get("geometry") or {}):
            if len(pos) >= 2 and number(pos[0]) is not None and number(pos[1]) is not None:
                lons.append(float(pos[0]))
                lats.append(float(pos[1]))
    if not lons:
        return None
    return min(lons), min(lats), max(lons), max(lats)


def track_heights(feature: dict[str, Any]) -> list[float] | None:
    """Altitude (m) of every vertex of a track: its third coordinates, or its ``altitudes_m`` property."""
    coords = (feature.get("geometry") or {}).get("coordinates") or []
    if coords and all(len(p) > 2 and number(p[2]) is not None for p in coords):
        return [float(p[2]) for p in coords]
    alts = props_of(feature).get("altitudes_m")
    if isinstance(alts, list) and len(alts) == len(coords) and all(number(a) is not None for a in alts):
        return [float(a) for a in alts]
    return None


def track_times(feature: dict[str, Any]) -> list[float] | None:
    """Seconds after deployment of every vertex of a track (``times_s``), when the result has them."""
    coords = (feature.get("geometry") or {}).get("coordinates") or []
    times = props_of(feature).get("times_s")
    if isinstance(times, list) and len(times) == len(coords) and all(number(t) is not None for t in times):
        return [float(t) for t in times]
    return None


def ground_altitude_m(features: Sequence[dict[str, Any]]) -> float | None:
    """The ground's altitude (m) as far as a result tells it.

    A landing point's own ``altitude_m`` is the last integration sample, a few metres below the
    ground on a tube's track; the ground is what the job said: an explicit ``ground_altitude_m``, a
    Monte Carlo cloud flagged ``landing``, or the lowest ring within 25 m above the landing sample.
    """
    landing_alt = None
    for f in features:
        props = props_of(f)
        explicit = number(props.get("ground_altitude_m"))
        if explicit is not None:
            return explicit
        if role(f) == "cloud" and props.get("landing") is True and number(props.get("altitude_m")) is not None:
            return float(props["altitude_m"])
        if role(f) == "landing":
            landing_alt = number(props.get("altitude_m"))
    if landing_alt is None:
        return None
    rings = [number(props_of(f).get("altitude_m")) for f in features if role(f) == "ring"]
    near = [a for a in rings if a is not None and 0 <= a - landing_alt <= 25.0]
    if near:
        return min(near)
    # A simulate job's landing carries the case's ground; a tube's a sample just below it.
    return landing_alt if float(landing_alt).is_integer() else None


def fmt_m(value: float) -> str:
    return f"{value:,.0f} m"


def fmt_area(m2: float) -> str:
    return f"{m2 / 1e6:,.3g} km²" if m2 >= 1e5 else f"{m2:,.0f} m²"


def fmt_time(seconds: float) -> str:
    """Time after deployment as ``T+m:ss`` (whole seconds)."""
    minutes, secs = divmod(round(abs(seconds)), 60)
    return f"T{'-' if seconds < 0 else '+'}{minutes}:{secs:02d}"


def equivalent_radius_m(area_m2: float) -> float:
    """Radius of the circle with the same area: a ring's size in one number."""
    return math.sqrt(max(area_m2, 0.0) / math.pi)


def describe(feature: dict[str, Any]) -> list[tuple[str, str]]:
    """Rows (label, value) a person reads about a feature: the same in KML, CZML and the standalone map."""
    props = props_of(feature)
    rows: list[tuple[str, str]] = []
    alt = number(props.get("altitude_m"))
    r = role(feature)
    if alt is not None and r != "landing":
        rows.append(("Altitude", fmt_m(alt)))
    if r == "probability" and number(props.get("level")) is not None:
        rows.append(("Probability region", f"{100 * float(props['level']):g} %"))
    if r == "ellipse" and number(props.get("probability")) is not None:
        rows.append(("Ellipse", f"{100 * float(props['probability']):g} %"))
    if r == "zone":
        rows.append(("Zone", str(props.get("name", "unnamed"))))
        if isinstance(props.get("reachable"), bool):
            rows.append(("Reachable", "yes" if props["reachable"] else "no"))
        p = number(props.get("probability"))
        if p is not None:
            ci = props.get("probability_ci")
            ci_text = (
                f" (95 %: {100 * ci[0]:.2g}–{100 * ci[1]:.2g} %)"
                if isinstance(ci, list) and len(ci) == 2 and all(number(c) is not None for c in ci)
                else ""
            )
            rows.append(("Landing probability", f"{100 * p:.2g} %{ci_text}"))
        closest = number(props.get("closest_m"))
        if closest is not None:
            rows.append(("Closest approach", fmt_m(closest)))
    area = number(props.get("ring_area_m2"))
    if area is None:
        area = number(props.get("area_m2"))
    if area is not None:
        rows.append(("Area", fmt_area(area)))
        rows.append(("Equivalent radius", fmt_m(equivalent_radius_m(area))))
    radius = number(props.get("max_radius_m"))
    if radius is not None:
        rows.append(("Largest radius from nominal", fmt_m(radius)))
    for key, label in (("semi_major_m", "Semi-major axis"), ("semi_minor_m", "Semi-minor axis")):
        if number(props.get(key)) is not None:
            rows.append((label, fmt_m(float(props[key]))))
    if number(props.get("cep_m")) is not None:
        rows.append(("CEP (50 % circle)", fmt_m(float(props["cep_m"]))))
    share = number(props.get("mc_inside_share"))
    if share is not None:
        rows.append(("Monte Carlo inside", f"{100 * share:.1f} %"))
    ratio = number(props.get("area_over_mc_hull"))
    if ratio is not None:
        rows.append(("Area / Monte Carlo hull", f"{ratio:.2f}"))
    times = [number(props.get(k)) for k in ("time_earliest_s", "time_nominal_s", "time_latest_s")]
    if any(t is not None for t in times):
        rows.append(("Crossing time", " / ".join("–" if t is None else fmt_time(t) for t in times)))
    elif number(props.get("time_s")) is not None:
        rows.append(("Time after deployment", fmt_time(float(props["time_s"]))))
    # The UTC twins (app/engine/day.py) when the spec gave deployment.utc.
    for key, label in (("time_nominal_utc", "Nominal crossing (UTC)"), ("time_utc", "Time (UTC)")):
        if isinstance(props.get(key), str):
            rows.append((label, str(props[key])))
            break
    n = number(props.get("n_points"))
    if n is None:
        n = number(props.get("n"))
    if r == "cloud" and n is not None:
        rows.append(("Monte Carlo points", f"{n:,.0f}"))
    return rows


def title(feature: dict[str, Any], ground_m: float | None = None) -> str:
    """A short name for a feature: "Ring 5,000 m", "Landing point (ground 1,000 m)", "Zone Lake"."""
    props = props_of(feature)
    alt = number(props.get("altitude_m"))
    at = f" {fmt_m(alt)}" if alt is not None else ""
    r = role(feature)
    if r == "ring":
        return f"Ring{at}" + (" (ground: landing footprint)" if ground_m is not None and alt == ground_m else "")
    if r == "hull":
        return f"{str(props.get('kind', 'hull')).replace('_', ' ').capitalize()}{at}"
    if r == "ellipse":
        p = number(props.get("probability"))
        return f"{100 * p:g} % ellipse{at}" if p is not None else f"Ellipse{at}"
    if r == "probability":
        p = number(props.get("level"))
        return f"{100 * p:g} % region{at}" if p is not None else f"Probability region{at}"
    if r == "zone":
        return f"Zone {props.get('name', '')}".strip()
    if r == "cloud":
        return f"Monte Carlo{at}"
    if r == "mean":
        return f"Monte Carlo mean{at}"
    if r == "track":
        return "Nominal trajectory"
    if r == "point":
        return f"Nominal point{at}"
    if r == "observed":
        return "Tracked state" if (feature.get("geometry") or {}).get("type") == "Point" else "Track so far"
    if r == "landing":
        return "Nominal landing point" + (f" (ground {fmt_m(ground_m)})" if ground_m is not None else "")
    return str(props.get("name") or props.get("kind") or "feature")
