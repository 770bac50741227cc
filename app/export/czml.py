"""CZML for Cesium: the tube's rings at their altitudes and the nominal trajectory, time-tagged.

A CZML document is a JSON list of packets; the first (``id: document``) carries the clock. Times in a
result are seconds after deployment; CZML wants dates, so they are laid on an epoch: the deployment's
UTC when the result says it (``properties.deployment_utc`` of the collection), else a fixed stand-in
epoch, 2000-01-01T00:00:00Z, named in the document so nobody reads it as the real time.

- Each ring is a polygon at its altitude (``perPositionHeight``), coloured as on the map; when the
  ring carries its crossing window (``time_earliest_s`` .. ``time_latest_s``) the packet is available
  only over that window, so Cesium's timeline shows each ring while the capsule can be at it.
- The trajectory is a polyline with heights; with per-vertex times (``times_s``) a ``nominal-capsule``
  point also moves along it (a sampled position), and the clock spans the descent.
- Probability regions and hazard zones are drawn when the result has them; Monte Carlo clouds are
  left to KML (thousands of CZML points would make the file large and tell nothing new).
"""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from typing import Any

from app.export import features as feat
from app.export.palette import accent, altitude_colour, palettes, rgba

STAND_IN_EPOCH = datetime(2000, 1, 1, tzinfo=UTC)


def _iso(t: datetime) -> str:
    return t.astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z"


def epoch_of(collection: dict[str, Any]) -> tuple[datetime, bool]:
    """The deployment time the result states, or the stand-in epoch; True when it is the real time."""
    props = collection.get("properties") if isinstance(collection.get("properties"), dict) else {}
    raw = (props or {}).get("deployment_utc")
    if isinstance(raw, str):
        try:
            return datetime.fromisoformat(raw.replace("Z", "+00:00")).astimezone(UTC), True
        except ValueError:
            pass
    return STAND_IN_EPOCH, False


def _degrees_heights(ring: list[list[float]], height: float) -> list[float]:
    out: list[float] = []
    for p in ring[:-1] if len(ring) > 1 and ring[0] == ring[-1] else ring:
        out += [round(float(p[0]), 7), round(float(p[1]), 7), round(height, 1)]
    return out


def _description(feature: dict[str, Any]) -> str:
    rows = "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in feat.describe(feature))
    return f"<table>{rows}</table>"


def to_czml(collection: dict[str, Any], name: str = "reachable tube") -> list[dict[str, Any]]:
    """CZML packets of a result FeatureCollection (see the module notes).

    Returns
    -------
    list of dict
        The document packet first, then one packet per ring, region, zone and the trajectory.
    """
    feats = feat.features_of(collection)
    epoch, real = epoch_of(collection)
    ground = feat.ground_altitude_m(feats)
    std = palettes()["standard"]
    rings = [f for f in feats if feat.role(f) == "ring"]
    alts = [a for a in (feat.number(feat.props_of(f).get("altitude_m")) for f in rings) if a is not None]
    low, high = (min(alts), max(alts)) if alts else (0.0, 0.0)
    packets: list[dict[str, Any]] = []
    times: list[float] = []

    def interval(t0: float, t1: float) -> str:
        return f"{_iso(epoch + timedelta(seconds=t0))}/{_iso(epoch + timedelta(seconds=t1))}"

    for i, feature in enumerate(feats):
        props = feat.props_of(feature)
        role = feat.role(feature)
        geom = feature["geometry"]
        alt = feat.number(props.get("altitude_m"))
        if role in ("ring", "probability", "zone") and geom.get("type") in ("Polygon", "MultiPolygon"):
            polygons = geom["coordinates"] if geom["type"] == "MultiPolygon" else [geom["coordinates"]]
            if role == "ring":
                colour = altitude_colour(alt if alt is not None else low, low, high)
                fill = std["fill_opacity"] * 2
            elif role == "probability":
                colour, fill = accent("probability"), 0.15
            else:
                colour = accent("zone_reachable" if props.get("reachable") else "zone_unreachable")
                fill = 0.3
            height = alt if alt is not None and role != "zone" else (ground or 0.0)
            for j, polygon in enumerate(polygons):
                packet: dict[str, Any] = {
                    "id": f"{role}-{i}" + (f"-{j}" if len(polygons) > 1 else ""),
                    "name": feat.title(feature, ground),
                    "description": _description(feature),
                    "polygon": {
                        "positions": {"cartographicDegrees": _degrees_heights(polygon[0], height)},
                        "holes": {"cartographicDegrees": [_degrees_heights(h, height) for h in polygon[1:]]},
                        "perPositionHeight": True,
                        "material": {"solidColor": {"color": {"rgba": rgba(colour, fill)}}},
                        "outline": True,
                        "outlineColor": {"rgba": rgba(colour)},
                        "outlineWidth": 2,
                    },
                }
                if not polygon[1:]:
                    del packet["polygon"]["holes"]
                window = [feat.number(props.get(k)) for k in ("time_earliest_s", "time_latest_s")]
                if window[0] is not None and window[1] is not None:
                    packet["availability"] = interval(window[0], window[1])
                    times += [window[0], window[1]]
                packets.append(packet)
        elif role == "track" and geom.get("type") == "LineString":
            coords = geom["coordinates"]
            heights = feat.track_heights(feature) or [ground or 0.0] * len(coords)
            flat: list[float] = []
            for p, h in zip(coords, heights, strict=True):
                flat += [round(float(p[0]), 7), round(float(p[1]), 7), round(h, 1)]
            packets.append(
                {
                    "id": "nominal-trajectory",
                    "name": "Nominal trajectory",
                    "polyline": {
                        "positions": {"cartographicDegrees": flat},
                        "width": 2,
                        "material": {"solidColor": {"color": {"rgba": rgba(accent("track"))}}},
                    },
                }
            )
            track_t = feat.track_times(feature)
            if track_t is not None:
                sampled: list[float] = []
                for t, p, h in zip(track_t, coords, heights, strict=True):
                    sampled += [round(t, 3), round(float(p[0]), 7), round(float(p[1]), 7), round(h, 1)]
                times += [track_t[0], track_t[-1]]
                packets.append(
                    {
                        "id": "nominal-capsule",
                        "name": "Capsule (nominal)",
                        "availability": interval(track_t[0], track_t[-1]),
                        "position": {"epoch": _iso(epoch), "cartographicDegrees": sampled},
                        "point": {"pixelSize": 9, "color": {"rgba": rgba(accent("landing"))}},
                        "path": {"width": 1, "leadTime": 0, "trailTime": 1e6},
                    }
                )
        elif role == "landing" and geom.get("type") == "Point":
            lon, lat = geom["coordinates"][:2]
            packets.append(
                {
                    "id": "landing",
                    "name": feat.title(feature, ground),
                    "description": _description(feature),
                    "position": {"cartographicDegrees": [lon, lat, ground if ground is not None else 0.0]},
                    "point": {"pixelSize": 10, "color": {"rgba": rgba(accent("landing"))}},
                }
            )
    document: dict[str, Any] = {
        "id": "document",
        "name": name,
        "version": "1.0",
        "description": (
            "Times are seconds after deployment on "
            + (
                f"the deployment time {_iso(epoch)}."
                if real
                else f"the stand-in epoch {_iso(epoch)} (not a real time)."
            )
        ),
    }
    if times:
        start, stop = min(times), max(times)
        document["clock"] = {
            "interval": interval(start, stop),
            "currentTime": _iso(epoch + timedelta(seconds=start)),
            "multiplier": 10,
            "range": "LOOP_STOP",
            "step": "SYSTEM_CLOCK_MULTIPLIER",
        }
    return [document, *packets]
