"""Standalone HTML map of a job result, for mailing or archiving.

`build_map_html` turns a result FeatureCollection (the agreed tube / Monte Carlo / simulate GeoJSON)
into one self-contained folium page: Leaflet's script and stylesheet (with its images as data URIs)
and the coordinate grid are inlined from the vendored copy in ``web/``, so the file opens with no
network. Only the basemap, when a tile URL is given, is fetched from outside.

Pure: no I/O beyond reading the vendored assets, nothing done at import.
"""

from __future__ import annotations

import base64
import functools
import html
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import folium
from branca.element import Figure, MacroElement
from jinja2 import Template

from app.export.features import bounds as feature_bounds
from app.export.features import describe, features_of, ground_altitude_m, number, props_of, role, title
from app.export.palette import accent, altitude_colour, palettes, stops

__all__ = ["ALTITUDE_PALETTE", "DEFAULT_ATTRIBUTION", "altitude_colour", "build_map_html", "ring_label"]

WEB_DIR = Path(__file__).resolve().parent.parent / "web"
LEAFLET_DIR = WEB_DIR / "vendor" / "leaflet"

# The map's palette (web/js/palette.js), as the live page, KML and CZML use it.
ALTITUDE_PALETTE: tuple[str, ...] = stops("standard")

DEFAULT_ATTRIBUTION = "&copy; OpenStreetMap contributors"

# A script, stylesheet or image tag, or a CSS url(), that would fetch from the network.
_EXTERNAL_ASSET = re.compile(
    r"""<(?:script|link|img)\b[^>]*\b(?:src|href)\s*=\s*["']?(?:https?:)?//|url\(\s*["']?(?:https?:)?//""", re.I
)


def _data_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


@functools.cache
def _leaflet_assets() -> tuple[str, str, str]:
    """Leaflet JS (its default marker icon inlined), Leaflet CSS with its images inlined, and the grid script."""
    js = (LEAFLET_DIR / "leaflet.js").read_text(encoding="utf-8")
    css = (LEAFLET_DIR / "leaflet.css").read_text(encoding="utf-8")
    css = re.sub(r"url\((images/[\w.-]+\.png)\)", lambda m: f"url({_data_uri(LEAFLET_DIR / m.group(1))})", css)
    # Leaflet finds its marker images by a path read from the stylesheet, which a data URI breaks:
    # give the default icon its images inline, so any marker shows offline (no broken image).
    images = LEAFLET_DIR / "images"
    js += (
        "\nL.Icon.Default.mergeOptions({"
        f"iconUrl:'{_data_uri(images / 'marker-icon.png')}',"
        f"iconRetinaUrl:'{_data_uri(images / 'marker-icon-2x.png')}',"
        f"shadowUrl:'{_data_uri(images / 'marker-shadow.png')}'}});"
        "L.Icon.Default.prototype.options.imagePath='';\n"
    )
    grid = (WEB_DIR / "graticule.js").read_text(encoding="utf-8")
    for name, text in (("leaflet.js", js), ("graticule.js", grid)):
        if "</script" in text.lower():  # would end our inline <script> early
            raise RuntimeError(f"{name} cannot be inlined: it contains a closing script tag")
    return js, css, grid


class _Graticule(MacroElement):
    """The shared coordinate grid (web/graticule.js), attached once the map variable exists."""

    _template = Template(
        "{% macro script(this, kwargs) %}TubesGraticule.attach({{ this._parent.get_name() }}, L);{% endmacro %}"
    )


def ring_label(props: dict[str, Any]) -> str:
    """Tooltip HTML for a feature: its title and the readable rows (altitude, area, radius, share, times)."""
    feature = {"type": "Feature", "geometry": None, "properties": props}
    rows = [f"{html.escape(k)} {html.escape(v)}" for k, v in describe(feature) if k != "Altitude"]
    alt = number(props.get("altitude_m"))
    head = f"<b>{alt:,.0f} m</b>" if alt is not None else "<b>ring</b>"
    return "<br>".join([head, *rows])


def _legend_html(items: Sequence[tuple[str, str, str, str]]) -> str:
    def swatch(colour: str, line: str) -> str:
        border = {"solid": "solid", "dashed": "dashed", "dotted": "dotted"}.get(line, "solid")
        return (
            f'<span style="display:inline-block;width:14px;height:10px;margin-right:6px;'
            f'border:2px {border} {colour};background:{colour}33"></span>'
        )

    rows = "".join(
        f'<div class="legend-{html.escape(kind)}">{swatch(colour, line)}{html.escape(label)}</div>'
        for colour, label, line, kind in items
    )
    return (
        '<div class="tubes-legend" style="position:fixed;bottom:28px;right:10px;z-index:1000;'
        "background:rgba(255,255,255,.92);padding:6px 10px;border-radius:4px;max-height:45vh;overflow:auto;"
        'font:12px/1.5 system-ui,sans-serif;box-shadow:0 1px 4px rgba(0,0,0,.3)">'
        f"<b>Legend</b>{rows}</div>"
    )


def build_map_html(
    feature_collection: dict[str, Any],
    tile_url: str | None,
    *,
    title: str = "Reachable tube",
    attribution: str = DEFAULT_ATTRIBUTION,
) -> str:
    """Render a result FeatureCollection as one self-contained HTML page.

    Parameters
    ----------
    feature_collection
        GeoJSON FeatureCollection ([lon, lat]) as returned by ``GET /api/v1/jobs/{id}/result``:
        ring/hull Polygons with ``altitude_m``, a nominal LineString, Monte Carlo MultiPoints and a
        landing Point, in any subset.
    tile_url
        Basemap URL template (``{z}/{x}/{y}``); None or "" gives a plain background with a grid.
    title, attribution
        Page title and basemap attribution.

    Returns
    -------
    str
        The HTML document. It references no external script or stylesheet.
    """
    features = features_of(feature_collection)
    box = feature_bounds(features)
    bounds = None if box is None else [[box[1], box[0]], [box[3], box[2]]]

    fmap = folium.Map(
        location=[0.0, 0.0]
        if bounds is None
        else [(bounds[0][0] + bounds[1][0]) / 2, (bounds[0][1] + bounds[1][1]) / 2],
        zoom_start=2 if bounds is None else 10,
        tiles=None,
        control_scale=True,
    )
    # folium links Leaflet, jQuery, Bootstrap and Font Awesome from CDNs; we use none of the extras
    # and inline Leaflet itself below, so the page works offline.
    fmap.default_js = []
    fmap.default_css = []
    # folium >= 1.0 inlines a glyphicons stylesheet (for Awesome Markers, which we do not use) whose
    # @font-face URLs point at a CDN; an empty sheet keeps the page free of outside references.
    fmap.glyphicons_css = ""
    leaflet_js, leaflet_css, grid_js = _leaflet_assets()
    root = fmap.get_root()
    assert isinstance(root, Figure)  # a folium Map's root is always its Figure
    root.header.add_child(folium.Element(f"<title>{html.escape(title)}</title>"), name="title")
    root.header.add_child(folium.Element(f"<style>{leaflet_css}</style>"), name="leaflet_css", index=0)
    root.header.add_child(folium.Element(f"<script>{leaflet_js}</script>"), name="leaflet_js", index=0)
    root.header.add_child(folium.Element(f"<script>{grid_js}</script>"), name="graticule_js")

    if tile_url:
        folium.TileLayer(tiles=tile_url, attr=attribution, name="Basemap", overlay=False).add_to(fmap)
    _draw(fmap, features)
    legend = _legend_rows(features)
    if legend:
        root.html.add_child(folium.Element(_legend_html(legend)), name="legend")
    if bounds is None:
        root.html.add_child(
            folium.Element(
                '<div class="tubes-empty" style="position:fixed;top:10px;left:60px;z-index:1000;'
                'background:#fff;padding:6px 10px">This result has nothing to draw.</div>'
            ),
            name="empty",
        )
    else:
        fmap.fit_bounds(bounds, padding=(20, 20))
    folium.LayerControl(collapsed=False).add_to(fmap)
    _Graticule().add_to(fmap)

    page = root.render()
    if _EXTERNAL_ASSET.search(page):
        raise RuntimeError("standalone map would load a script, stylesheet, image or font from the network")
    return page


def _altitude_range(features: Sequence[dict[str, Any]]) -> tuple[float, float]:
    alts = [a for a in (number(props_of(f).get("altitude_m")) for f in features if role(f) in _TINTED) if a is not None]
    return (min(alts), max(alts)) if alts else (0.0, 0.0)


_TINTED = ("ring", "hull", "ellipse", "cloud", "mean", "point")
# Drawn bottom to top: clouds under outlines, the tube's rings over the Monte Carlo layers.
_ORDER = ("zone", "cloud", "hull", "ellipse", "probability", "ring", "mean", "point", "track", "observed", "landing")


def _altitude_key(feature: dict[str, Any]) -> float:
    # Highest first, so the ground ring (the landing footprint) is drawn last, on top.
    alt = number(props_of(feature).get("altitude_m"))
    return -(alt if alt is not None else -1e9)


def _draw(fmap: folium.Map, features: Sequence[dict[str, Any]]) -> None:
    """Add every feature to the map, grouped in one toggleable layer per kind (rings: per altitude)."""
    low, high = _altitude_range(features)
    ground = ground_altitude_m(features)
    std = palettes()["standard"]
    groups: dict[str, folium.FeatureGroup] = {}

    def group(name: str, show: bool = True) -> folium.FeatureGroup:
        if name not in groups:
            groups[name] = folium.FeatureGroup(name=name, show=show)
        return groups[name]

    def colour_of(feature: dict[str, Any]) -> str:
        alt = number(props_of(feature).get("altitude_m"))
        return altitude_colour(alt if alt is not None else low, low, high)

    for kind in _ORDER:
        for feature in sorted((f for f in features if role(f) == kind), key=_altitude_key):
            props = props_of(feature)
            name = title(feature, ground)
            text = f"<b>{html.escape(name)}</b><br>" + ring_label(props).split("<br>", 1)[-1]

            def tip(text: str = text) -> folium.Tooltip:
                # A new one per layer: a folium element has one parent, a shared one breaks the page.
                return folium.Tooltip(text)

            colour = colour_of(feature)
            geometry = feature["geometry"]
            if kind in ("ring", "hull", "ellipse", "probability", "zone"):
                style: dict[str, Any] = {"color": colour, "weight": std["weight"], "fillColor": colour}
                style["fillOpacity"] = std["fill_opacity"]
                layer_name = name
                if kind == "hull":
                    style.update(dashArray="4 4", weight=1.5, fillOpacity=0.04)
                    layer_name = "Monte Carlo hulls"
                elif kind == "ellipse":
                    style.update(dashArray="1 4", weight=1.5, fillOpacity=0.0)
                    layer_name = "Monte Carlo ellipses"
                elif kind == "probability":
                    style.update(color=accent("probability"), fillColor=accent("probability"), fillOpacity=0.1)
                    layer_name = "Probability regions"
                elif kind == "zone":
                    zc = accent("zone_reachable" if props.get("reachable") else "zone_unreachable")
                    style.update(color=zc, fillColor=zc, fillOpacity=0.25)
                    layer_name = "Hazard zones"
                folium.GeoJson(feature, style_function=lambda _f, s=style: s, tooltip=tip()).add_to(group(layer_name))
            elif kind == "cloud" and geometry.get("type") in ("MultiPoint", "Point"):
                pts = geometry["coordinates"] if geometry["type"] == "MultiPoint" else [geometry["coordinates"]]
                layer = group("Monte Carlo cloud")
                for lon, lat, *_ in pts:
                    folium.CircleMarker(
                        [lat, lon], radius=1.5, weight=0, fill=True, fill_color=colour, fill_opacity=0.6
                    ).add_to(layer)
            elif kind == "mean" and geometry.get("type") == "Point":
                lon, lat = geometry["coordinates"][:2]
                layer = group("Monte Carlo mean and CEP")
                cep = number(props.get("cep_m"))
                if cep is not None:
                    folium.Circle(
                        [lat, lon], radius=cep, color=accent("cep"), weight=1.5, fill=False, tooltip=tip()
                    ).add_to(layer)
                folium.CircleMarker([lat, lon], radius=3, color=accent("cep"), fill=True, tooltip=tip()).add_to(layer)
            elif kind in ("point", "observed", "landing") and geometry.get("type") == "Point":
                lon, lat = geometry["coordinates"][:2]
                fill = {"point": "#111111", "observed": accent("observed"), "landing": accent("landing")}[kind]
                folium.CircleMarker(
                    [lat, lon],
                    radius=6 if kind == "landing" else 3,
                    color="#ffffff" if kind == "landing" else fill,
                    weight=2 if kind == "landing" else 1,
                    fill=True,
                    fill_color=fill,
                    fill_opacity=1.0,
                    tooltip=f"{name} {lat:.5f}°, {lon:.5f}°" if kind == "landing" else tip(),
                ).add_to(group({"point": "Nominal points", "observed": "Track", "landing": "Landing point"}[kind]))
            elif kind in ("track", "observed"):
                line = {"color": accent("track" if kind == "track" else "observed"), "weight": 2, "dashArray": "6 4"}
                folium.GeoJson(
                    feature, style_function=lambda _f, s=line: s, tooltip=folium.Tooltip(html.escape(name))
                ).add_to(group(name))
    for layer in groups.values():
        layer.add_to(fmap)


def _legend_rows(features: Sequence[dict[str, Any]]) -> list[tuple[str, str, str, str]]:
    """(colour, label, line style, kind) per ring altitude, then one row per other kind present."""
    low, high = _altitude_range(features)
    ground = ground_altitude_m(features)
    rows: list[tuple[str, str, str, str]] = []
    has_rings = any(role(f) == "ring" for f in features)
    # Highest first, one row per altitude: rings, or (for a Monte Carlo job) its convex hulls.
    shown = [f for f in features if role(f) == "ring" or (not has_rings and role(f) == "hull")]
    shown = [f for f in shown if props_of(f).get("kind") != "concave_hull"]
    for f in sorted(shown, key=_altitude_key):
        alt = number(props_of(f).get("altitude_m"))
        colour = altitude_colour(alt if alt is not None else low, low, high)
        label = f"{alt:,.0f} m" if alt is not None else "ring"
        if role(f) == "hull":
            label += " (MC hull)"
        elif alt is not None and alt == ground:
            label += " (ground)"
        rows.append((colour, label, "solid" if role(f) == "ring" else "dashed", role(f)))
    present = {role(f) for f in features}
    extras = (
        ("ellipse", altitude_colour(high, low, high), "Monte Carlo ellipses 50/95/99.7 % (altitude colour)", "dotted"),
        ("mean", accent("cep"), "CEP circle", "solid"),
        ("probability", accent("probability"), "probability regions", "solid"),
        ("zone", accent("zone_reachable"), "hazard zone (reachable)", "solid"),
        ("track", accent("track"), "nominal trajectory", "dashed"),
        ("landing", accent("landing"), "landing point", "solid"),
    )
    rows += [(colour, label, line, kind) for kind, colour, label, line in extras if kind in present]
    return rows
