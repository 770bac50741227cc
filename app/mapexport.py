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
import math
import re
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import folium
from branca.element import Figure, MacroElement
from jinja2 import Template

WEB_DIR = Path(__file__).resolve().parent.parent / "web"
LEAFLET_DIR = WEB_DIR / "vendor" / "leaflet"

# The same five viridis stops as web/app.js: low altitude = dark violet, high altitude = yellow.
ALTITUDE_PALETTE: tuple[str, ...] = ("#440154", "#3b528b", "#21918c", "#5ec962", "#fde725")

DEFAULT_ATTRIBUTION = "&copy; OpenStreetMap contributors"

# A script, stylesheet or image tag, or a CSS url(), that would fetch from the network.
_EXTERNAL_ASSET = re.compile(
    r"""<(?:script|link|img)\b[^>]*\b(?:src|href)\s*=\s*["']?(?:https?:)?//|url\(\s*["']?(?:https?:)?//""", re.I
)


@functools.cache
def _leaflet_assets() -> tuple[str, str, str]:
    """Leaflet JS, Leaflet CSS with its images inlined, and the grid script, read once."""
    js = (LEAFLET_DIR / "leaflet.js").read_text(encoding="utf-8")
    css = (LEAFLET_DIR / "leaflet.css").read_text(encoding="utf-8")

    def inline_image(match: re.Match[str]) -> str:
        data = (LEAFLET_DIR / match.group(1)).read_bytes()
        return "url(data:image/png;base64," + base64.b64encode(data).decode("ascii") + ")"

    css = re.sub(r"url\((images/[\w.-]+\.png)\)", inline_image, css)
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


def altitude_colour(altitude_m: float, low_m: float, high_m: float) -> str:
    """Colour of an altitude on the shared palette, linear between the lowest and highest ring."""
    t = 0.5 if high_m <= low_m else min(1.0, max(0.0, (altitude_m - low_m) / (high_m - low_m)))
    pos = t * (len(ALTITUDE_PALETTE) - 1)
    i = min(int(pos), len(ALTITUDE_PALETTE) - 2)
    frac = pos - i
    a, b = ALTITUDE_PALETTE[i], ALTITUDE_PALETTE[i + 1]
    rgb = [round(int(a[k : k + 2], 16) * (1 - frac) + int(b[k : k + 2], 16) * frac) for k in (1, 3, 5)]
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def _number(value: Any) -> float | None:
    """A finite float, or None for anything missing or not a number."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value) if math.isfinite(value) else None


def ring_label(props: dict[str, Any]) -> str:
    """Tooltip HTML for a ring: altitude, area and the Monte Carlo share inside."""
    parts = []
    alt = _number(props.get("altitude_m"))
    parts.append(f"<b>{alt:,.0f} m</b>" if alt is not None else "<b>ring</b>")
    area = _number(props.get("ring_area_m2"))
    if area is not None:
        parts.append(f"area {area / 1e6:,.3g} km²")
    share = _number(props.get("mc_inside_share"))
    if share is not None:
        parts.append(f"Monte Carlo inside {share * 100:.1f} %")
    ratio = _number(props.get("area_over_mc_hull"))
    if ratio is not None:
        parts.append(f"area / MC hull {ratio:.2f}")
    return "<br>".join(parts)


def _positions(geometry: dict[str, Any]) -> Iterable[Sequence[float]]:
    """Every [lon, lat] position of a GeoJSON geometry (nested coordinates flattened)."""

    def walk(node: Any) -> Iterable[Sequence[float]]:
        if isinstance(node, list | tuple) and node and isinstance(node[0], int | float):
            yield node
        elif isinstance(node, list | tuple):
            for child in node:
                yield from walk(child)

    return walk(geometry.get("coordinates", []))


def _bounds(features: Sequence[dict[str, Any]]) -> list[list[float]] | None:
    """[[south, west], [north, east]] over all features, or None when there is nothing to show."""
    lons: list[float] = []
    lats: list[float] = []
    for feature in features:
        for pos in _positions(feature.get("geometry") or {}):
            if len(pos) >= 2 and _number(pos[0]) is not None and _number(pos[1]) is not None:
                lons.append(float(pos[0]))
                lats.append(float(pos[1]))
    if not lons:
        return None
    return [[min(lats), min(lons)], [max(lats), max(lons)]]


def _kind(feature: dict[str, Any]) -> str:
    props = feature.get("properties") or {}
    geometry_type = (feature.get("geometry") or {}).get("type", "")
    kind = props.get("kind")
    if isinstance(kind, str):
        return kind
    # Untagged features still show: classify by geometry, as the browser page does.
    return {"Polygon": "ring", "LineString": "nominal", "MultiPoint": "montecarlo", "Point": "landing"}.get(
        geometry_type, "other"
    )


def _legend_html(items: Sequence[tuple[str, str]]) -> str:
    rows = "".join(
        f'<div><span style="display:inline-block;width:14px;height:10px;margin-right:6px;'
        f'border:2px solid {colour};background:{colour}33"></span>{html.escape(label)}</div>'
        for colour, label in items
    )
    return (
        '<div class="tubes-legend" style="position:fixed;bottom:28px;right:10px;z-index:1000;'
        "background:rgba(255,255,255,.92);padding:6px 10px;border-radius:4px;"
        'font:12px/1.5 system-ui,sans-serif;box-shadow:0 1px 4px rgba(0,0,0,.3)">'
        f"<b>Altitude</b>{rows}</div>"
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
    features = [f for f in feature_collection.get("features", []) if isinstance(f, dict) and f.get("geometry")]
    bounds = _bounds(features)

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

    rings = [
        f for f in features if _kind(f) in ("ring", "hull") and f["geometry"]["type"] in ("Polygon", "MultiPolygon")
    ]
    altitudes = [a for a in (_number((f.get("properties") or {}).get("altitude_m")) for f in rings) if a is not None]
    low, high = (min(altitudes), max(altitudes)) if altitudes else (0.0, 0.0)
    legend: list[tuple[str, str]] = []

    def by_altitude(feature: dict[str, Any]) -> float:
        alt = _number((feature.get("properties") or {}).get("altitude_m"))
        return -math.inf if alt is None else alt

    for ring in sorted(rings, key=by_altitude, reverse=True):
        props = ring.get("properties") or {}
        alt = _number(props.get("altitude_m"))
        colour = altitude_colour(alt if alt is not None else low, low, high)
        label = f"{alt:,.0f} m" if alt is not None else "ring"
        if _kind(ring) == "hull":
            label += " (MC hull)"
        legend.append((colour, label))
        style = {"color": colour, "weight": 2, "fillColor": colour, "fillOpacity": 0.12}
        if _kind(ring) == "hull":
            style["dashArray"] = "4 4"
        layer = folium.FeatureGroup(name=f"Ring {label}")
        folium.GeoJson(
            ring,
            style_function=lambda _f, s=style: s,
            tooltip=folium.Tooltip(ring_label(props)),
        ).add_to(layer)
        layer.add_to(fmap)

    clouds = [f for f in features if _kind(f) == "montecarlo"]
    if clouds:
        layer = folium.FeatureGroup(name="Monte Carlo cloud")
        for cloud in clouds:
            alt = _number((cloud.get("properties") or {}).get("altitude_m"))
            colour = altitude_colour(alt if alt is not None else low, low, high)
            folium.GeoJson(
                cloud,
                marker=folium.CircleMarker(radius=1.5, weight=0, fill=True, fill_opacity=0.6),
                style_function=lambda _f, c=colour: {"fillColor": c, "color": c},
            ).add_to(layer)
        layer.add_to(fmap)

    for nominal in (f for f in features if _kind(f) == "nominal"):
        folium.GeoJson(
            nominal,
            name="Nominal trajectory",
            style_function=lambda _f: {"color": "#111111", "weight": 2, "dashArray": "6 4"},
            tooltip=folium.Tooltip("Nominal trajectory"),
        ).add_to(fmap)

    for landing in (f for f in features if _kind(f) == "landing" and f["geometry"]["type"] == "Point"):
        lon, lat = landing["geometry"]["coordinates"][:2]
        folium.CircleMarker(
            location=[lat, lon],
            radius=6,
            color="#d62728",
            fill=True,
            fill_opacity=0.9,
            tooltip=f"Landing {lat:.5f}°, {lon:.5f}°",
        ).add_to(fmap)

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
