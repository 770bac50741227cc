"""KML 2.2 for Google Earth: the tube as coloured rings at their altitudes, in folders, with a camera.

What a recovery team sees when it opens the file: a camera (``LookAt``) looking down at the tube
from the south-west; one folder per layer (the tube's rings, probability regions, hazard zones, the
nominal trajectory and landing, Monte Carlo); each ring at its altitude (``altitudeMode`` absolute),
coloured by altitude with the map's palette (KML colours are ``aabbggrr``); the trajectory in 3-D;
the Monte Carlo cloud as one styled, hidden layer per altitude instead of thousands of pushpins;
descriptions as small HTML tables with units, not ``key=value`` dumps.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any
from xml.sax.saxutils import escape

from app.export import features as feat
from app.export.palette import accent, altitude_colour, kml_colour, palettes

# Folder order, and the roles each folder holds.
FOLDERS: tuple[tuple[str, tuple[str, ...], bool], ...] = (
    ("Reachable tube", ("ring",), True),
    ("Probability regions", ("probability",), True),
    ("Hazard zones", ("zone",), True),
    ("Nominal trajectory and landing", ("track", "landing", "observed"), True),
    ("Monte Carlo", ("cloud", "hull", "ellipse", "mean", "point"), False),
)
# Google Earth's own small dot: it ships with every Google Earth, so no download is needed to show it.
DOT_ICON = "http://maps.google.com/mapfiles/kml/shapes/shaded_dot.png"
EARTH_RADIUS_M = 6_371_008.8


def _coords(positions: Sequence[Sequence[float]], heights: Sequence[float] | float | None = None) -> str:
    out = []
    for i, p in enumerate(positions):
        h = heights if isinstance(heights, int | float) else (heights[i] if heights is not None else None)
        if h is None and len(p) > 2:
            h = p[2]
        out.append(f"{p[0]:.7f},{p[1]:.7f}" + (f",{h:.2f}" if h is not None else ""))
    return " ".join(out)


def _description(feature: dict[str, Any]) -> str:
    rows = "".join(f"<tr><th align='left'>{escape(k)}</th><td>{escape(v)}</td></tr>" for k, v in feat.describe(feature))
    return f"<description><![CDATA[<table>{rows}</table>]]></description>" if rows else ""


def _style(style_id: str, line: str, width: float, poly: str | None = None, icon: str | None = None) -> str:
    # Children in the schema's order: IconStyle, LabelStyle, LineStyle, PolyStyle.
    parts = [f'<Style id="{style_id}">']
    if icon:
        parts.append(
            f"<IconStyle><color>{icon}</color><scale>0.35</scale><Icon><href>{DOT_ICON}</href></Icon></IconStyle>"
            "<LabelStyle><scale>0</scale></LabelStyle>"
        )
    parts.append(f"<LineStyle><color>{line}</color><width>{width:g}</width></LineStyle>")
    parts.append(
        f"<PolyStyle><color>{poly}</color><outline>1</outline></PolyStyle>"
        if poly
        else "<PolyStyle><fill>0</fill></PolyStyle>"
    )
    parts.append("</Style>")
    return "".join(parts)


def circle(lon: float, lat: float, radius_m: float, n: int = 72) -> list[list[float]]:
    """A closed, counter-clockwise ring of `n` vertices `radius_m` about a point (local flat earth)."""
    k_lat = 180 / (math.pi * EARTH_RADIUS_M)
    k_lon = k_lat / math.cos(math.radians(lat))
    ring = [
        [lon + radius_m * math.cos(2 * math.pi * i / n) * k_lon, lat + radius_m * math.sin(2 * math.pi * i / n) * k_lat]
        for i in range(n)
    ]
    return [*ring, ring[0]]


def _polygon(polygon: list[Any], altitude: float | None, extrude: bool) -> str:
    mode = "<altitudeMode>absolute</altitudeMode>" if altitude is not None else "<tessellate>1</tessellate>"
    ext = "<extrude>1</extrude>" if extrude and altitude is not None else ""
    rings = [
        f"<{tag}><LinearRing><coordinates>{_coords(ring, altitude)}</coordinates></LinearRing></{tag}>"
        for tag, ring in zip(["outerBoundaryIs"] + ["innerBoundaryIs"] * (len(polygon) - 1), polygon, strict=True)
    ]
    return f"<Polygon>{ext}{mode}{''.join(rings)}</Polygon>"


def _geometry(feature: dict[str, Any], extrude: bool) -> str | None:
    geom = feature["geometry"]
    gtype, coords = geom.get("type"), geom.get("coordinates") or []
    props = feat.props_of(feature)
    alt = feat.number(props.get("altitude_m"))
    r = feat.role(feature)
    # Zones lie on the ground; everything else at the altitude it belongs to.
    at = None if r in ("zone", "landing") else alt
    if gtype == "Polygon" and coords:
        return _polygon(coords, at, extrude and r == "ring")
    if gtype == "MultiPolygon" and coords:
        return (
            "<MultiGeometry>" + "".join(_polygon(p, at, extrude and r == "ring") for p in coords) + "</MultiGeometry>"
        )
    if gtype == "LineString" and coords:
        heights = feat.track_heights(feature)
        if heights is None:
            return f"<LineString><tessellate>1</tessellate><coordinates>{_coords(coords)}</coordinates></LineString>"
        return (
            "<LineString><altitudeMode>absolute</altitudeMode>"
            f"<coordinates>{_coords(coords, heights)}</coordinates></LineString>"
        )
    mode = "<altitudeMode>absolute</altitudeMode>" if at is not None else ""
    if gtype == "Point" and coords and r == "mean" and feat.number(props.get("cep_m")) is not None:
        # The CEP circle about the mean: half the Monte Carlo points fall inside it.
        ring = circle(float(coords[0]), float(coords[1]), float(props["cep_m"]))
        return (
            f"<MultiGeometry><Point>{mode}<coordinates>{_coords([coords], at)}</coordinates></Point>"
            f"{_polygon([ring], at, False)}</MultiGeometry>"
        )
    if gtype == "Point" and coords:
        return f"<Point>{mode}<coordinates>{_coords([coords], at)}</coordinates></Point>"
    if gtype == "MultiPoint" and coords:
        pts = "".join(f"<Point>{mode}<coordinates>{_coords([p], at)}</coordinates></Point>" for p in coords)
        return f"<MultiGeometry>{pts}</MultiGeometry>"
    return None


def _look_at(box: tuple[float, float, float, float], altitudes: Sequence[float]) -> str:
    """A camera tilted 55 degrees looking north-north-east, far enough back to see the whole tube."""
    west, south, east, north = box
    lat = (south + north) / 2
    lon = (west + east) / 2
    width_m = math.radians(east - west) * EARTH_RADIUS_M * math.cos(math.radians(lat))
    height_m = math.radians(north - south) * EARTH_RADIUS_M
    span = max(width_m, height_m, 2000.0)
    top = max(altitudes, default=0.0)
    bottom = min(altitudes, default=0.0)
    target = (top + bottom) / 2
    rng = 1.6 * span + (top - bottom)
    return (
        f"<LookAt><longitude>{lon:.7f}</longitude><latitude>{lat:.7f}</latitude>"
        f"<altitude>{target:.0f}</altitude><heading>30</heading><tilt>55</tilt><range>{rng:.0f}</range>"
        "<altitudeMode>absolute</altitudeMode></LookAt>"
    )


def to_kml(collection: dict[str, Any], name: str = "reachable tube", *, extrude: bool = False) -> str:
    """KML 2.2 document of a result FeatureCollection.

    Parameters
    ----------
    collection
        A job result (any kind; features without geometry, such as Sobol indices, are left out).
    name
        The document's name in Google Earth's sidebar.
    extrude
        Draw each ring as a curtain down to the ground (``extrude``) instead of a floating outline.

    Returns
    -------
    str
        The KML text (UTF-8 XML).
    """
    feats = feat.features_of(collection)
    ground = feat.ground_altitude_m(feats)
    tinted = [f for f in feats if feat.role(f) in ("ring", "hull", "ellipse", "probability", "cloud", "mean", "point")]
    alts = [a for a in (feat.number(feat.props_of(f).get("altitude_m")) for f in tinted) if a is not None]
    low, high = (min(alts), max(alts)) if alts else (0.0, 0.0)
    std = palettes()["standard"]
    styles: dict[str, str] = {}

    def fixed_style(sid: str, colour: str, width: float, fill: float | None = None, dot: bool = False) -> str:
        if sid not in styles:
            styles[sid] = _style(
                sid,
                kml_colour(colour),
                width,
                kml_colour(colour, fill) if fill is not None else None,
                kml_colour(colour) if dot else None,
            )
        return sid

    def altitude_style(prefix: str, alt: float | None, width: float, fill: float | None, dot: bool = False) -> str:
        colour = altitude_colour(alt if alt is not None else low, low, high)
        return fixed_style(f"{prefix}-{colour[1:]}", colour, width, fill, dot)

    def style_of(feature: dict[str, Any]) -> str:
        props = feat.props_of(feature)
        alt = feat.number(props.get("altitude_m"))
        r = feat.role(feature)
        if r == "ring":
            return altitude_style("ring", alt, 2 * std["weight"], std["fill_opacity"] * 2)
        if r == "hull":
            return altitude_style("hull", alt, 1.5, None)
        if r == "ellipse":
            return altitude_style("ellipse", alt, 1.5, None)
        if r == "probability":
            return fixed_style("probability", accent("probability"), 2, 0.15)
        if r == "zone":
            colour = accent("zone_reachable" if props.get("reachable") else "zone_unreachable")
            return fixed_style("zone-" + ("reachable" if props.get("reachable") else "safe"), colour, 2, 0.3)
        if r in ("cloud", "mean", "point"):
            return altitude_style("dot", alt, 1, None, dot=True)
        if r == "observed":
            return fixed_style("observed", accent("observed"), 3, dot=True)
        if r == "landing":
            return fixed_style("landing", accent("landing"), 2, dot=True)
        return fixed_style("track", accent("track"), 2.5)

    folders = []
    for folder_name, roles, visible in FOLDERS:
        members = sorted(
            (f for f in feats if feat.role(f) in roles),
            # The ground ring (the landing footprint) first: it is the one a team opens first.
            key=lambda f: feat.number(feat.props_of(f).get("altitude_m")) or 0.0,
        )
        marks = []
        for feature in members:
            body = _geometry(feature, extrude)
            if body is None:
                continue
            marks.append(
                f"<Placemark><name>{escape(feat.title(feature, ground))}</name>"
                f"{'' if visible else '<visibility>0</visibility>'}"
                f"{_description(feature)}<styleUrl>#{style_of(feature)}</styleUrl>{body}</Placemark>"
            )
        if marks:
            vis = "" if visible else "<visibility>0</visibility>"
            folders.append(f"<Folder><name>{escape(folder_name)}</name>{vis}{''.join(marks)}</Folder>")
    box = feat.bounds(feats)
    camera = _look_at(box, alts + ([ground] if ground is not None else [])) if box else ""
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2"><Document>'
        f"<name>{escape(name)}</name>{camera}{''.join(styles.values())}{''.join(folders)}</Document></kml>\n"
    )
