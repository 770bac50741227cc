/* What makes the map readable off: cursor position, click to copy, distance and bearing, north
 * arrow, metric and nautical scale bars, the legend. Each is a Leaflet control or a map handler. */

import { state } from "./state.js";
import { distanceBearing, insideRegion } from "./geo.js";
import { $, el, svg, copyText, escapeHtml, fmtAlt, fmtDistance, fmtLatLon } from "./util.js";

// ---------------------------------------------------------------- cursor position

export function addCursorReadout(map) {
  var control = L.control({ position: "bottomleft" });
  control.onAdd = function () {
    var box = L.DomUtil.create("div", "tubes-cursor");
    box.id = "cursor-readout";
    box.textContent = isPhone() ? "Tap the map for coordinates (copied)." : "Move over the map for coordinates; click to copy a point.";
    return box;
  };
  control.addTo(map);
  map.on("mousemove", function (e) { showCursor(e.latlng); });
  return control;
}

export function isPhone() { return window.matchMedia("(max-width: 700px)").matches; }

/** Fold the phone's panel sheet away (true) or bring it back; the map takes the freed space. */
export function setPanelFolded(folded) {
  document.body.classList.toggle("panel-folded", folded);
  var button = $("panel-toggle");
  button.setAttribute("aria-expanded", String(!folded));
  button.textContent = folded ? "☰ Panel" : "✕ Map";
  if (state.map) state.map.invalidateSize();
}

export function showCursor(latlng) {
  var p = fmtLatLon(latlng.lat, wrapLon(latlng.lng));
  var box = $("cursor-readout");
  box.textContent = "";
  box.appendChild(el("span", { className: "cursor-decimal", text: p.decimal }));
  box.appendChild(el("span", { className: "cursor-dm", text: p.dm }));
}

function wrapLon(lon) { return ((lon + 540) % 360) - 180; }

// ---------------------------------------------------------------- click to copy

/**
 * Rings (of the shown result) that contain a point: what a team asks of a point on the map. A ring
 * of several parts holds the point when one part does, and a point in a hole is outside.
 */
function ringsAt(latlng) {
  var res = state.result;
  if (!res) return [];
  var pt = [latlng.lng, latlng.lat];
  return res.rings.filter(function (r) { return insideRegion(pt, r.polys); })
    .map(function (r) { return r.alt; }).sort(function (a, b) { return a - b; });
}

export function addClickToCopy(map) {
  map.on("click", async function (e) {
    if (state.measuring || document.body.hasAttribute("data-drawing")) return;
    showCursor(e.latlng);  // on a phone there is no hover: a tap says where
    var lon = wrapLon(e.latlng.lng), p = fmtLatLon(e.latlng.lat, lon);
    var inside = ringsAt(e.latlng);
    var copied = await copyText(p.plain);
    var html = "<div class='copy-popup'><b>" + (copied ? "Copied" : "Point") + "</b> " + escapeHtml(p.plain) +
      "<br>" + escapeHtml(p.decimal) + "<br>" + escapeHtml(p.dm) +
      (state.result && state.result.rings.length
        ? "<br>" + (inside.length ? "inside the rings at " + inside.map(fmtAlt).join(", ") : "outside every ring")
        : "") + "</div>";
    L.popup({ autoPan: false, className: "tubes-copy" }).setLatLng(e.latlng).setContent(html).openOn(map);
    state.lastCopied = copied ? p.plain : null;
  });
}

// ---------------------------------------------------------------- distance and bearing

export function addMeasureTool(map) {
  var line = null, marks = [], start = null;
  var control = L.control({ position: "topleft" });
  control.onAdd = function () {
    var box = L.DomUtil.create("div", "leaflet-bar tubes-measure");
    var button = L.DomUtil.create("a", "", box);
    button.href = "#";
    button.id = "measure-button";
    button.title = "Distance and bearing: click two points (Esc to stop)";
    button.setAttribute("role", "button");
    button.setAttribute("aria-pressed", "false");
    // A ruler drawn inline: an emoji would need a font the machine may not have.
    button.appendChild(svg("svg", { width: 18, height: 18, viewBox: "0 0 18 18", "aria-hidden": "true" }, [
      svg("path", { d: "M2 12 L12 2 L16 6 L6 16 Z", fill: "none", stroke: "#1d2329", "stroke-width": 1.5 }),
      svg("path", { d: "M5 9 l2 2 M7 7 l1.5 1.5 M9 5 l2 2 M11 3 l1.5 1.5", stroke: "#1d2329", "stroke-width": 1.2 }),
    ]));
    button.setAttribute("aria-label", "measure distance and bearing");
    var out = L.DomUtil.create("div", "measure-result", box);
    out.id = "measure-result";
    out.setAttribute("aria-live", "polite");
    L.DomEvent.disableClickPropagation(box);
    L.DomEvent.on(button, "click", function (ev) { L.DomEvent.preventDefault(ev); toggle(); });
    return box;
  };
  control.addTo(map);

  function clear() {
    if (line) map.removeLayer(line);
    marks.forEach(function (m) { map.removeLayer(m); });
    line = null; marks = []; start = null;
  }
  function toggle(on) {
    state.measuring = on === undefined ? !state.measuring : on;
    $("measure-button").setAttribute("aria-pressed", String(state.measuring));
    $("measure-button").classList.toggle("active", state.measuring);
    map.getContainer().classList.toggle("measuring", state.measuring);
    if (!state.measuring) { clear(); $("measure-result").textContent = ""; }
    else $("measure-result").textContent = "Click the first point.";
  }
  function label(a, b) {
    var db = distanceBearing(a, b);
    return fmtDistance(db.distance_m) + ", bearing " + db.bearing_deg.toFixed(1).padStart(5, "0") + "° true";
  }
  map.on("click", function (e) {
    if (!state.measuring) return;
    if (!start || marks.length >= 2) {
      clear();
      start = e.latlng;
      marks.push(L.circleMarker(start, { radius: 4, color: "#000", fillColor: "#fff", fillOpacity: 1, className: "measure-point" }).addTo(map));
      line = L.polyline([start, start], { color: "#000", weight: 2, dashArray: "4 4", className: "measure-line", interactive: false }).addTo(map);
      return;
    }
    line.setLatLngs([start, e.latlng]);
    marks.push(L.circleMarker(e.latlng, { radius: 4, color: "#000", fillColor: "#fff", fillOpacity: 1, className: "measure-point" }).addTo(map));
    var text = label(start, e.latlng);
    line.bindTooltip(text, { permanent: true, direction: "center", className: "measure-label" }).openTooltip();
    state.lastMeasure = distanceBearing(start, e.latlng);
    $("measure-result").textContent = text;
  });
  map.on("mousemove", function (e) {
    if (state.measuring && start && marks.length === 1) {
      line.setLatLngs([start, e.latlng]);
      $("measure-result").textContent = label(start, e.latlng);
    }
  });
  document.addEventListener("keydown", function (e) { if (e.key === "Escape" && state.measuring) toggle(false); });
  return { toggle: toggle };
}

// ---------------------------------------------------------------- north arrow

export function addNorthArrow(map) {
  var control = L.control({ position: "topright" });
  control.onAdd = function () {
    var box = L.DomUtil.create("div", "tubes-north");
    box.title = "North is up (Web Mercator map)";
    box.appendChild(svg("svg", { width: 30, height: 40, viewBox: "0 0 30 40", "aria-label": "north arrow", role: "img" }, [
      svg("path", { d: "M15 3 L24 30 L15 24 L6 30 Z", fill: "#1d2329", stroke: "#fff", "stroke-width": 1.5 }),
      svg("path", { d: "M15 3 L15 24 L6 30 Z", fill: "#fff", opacity: 0.55 }),
      svg("text", { x: 15, y: 39, "text-anchor": "middle", "font-size": 10, "font-weight": 700, fill: "#1d2329", text: "N" }),
    ]));
    return box;
  };
  control.addTo(map);
}

// ---------------------------------------------------------------- scale bars

var NICE = [1, 2, 3, 5];

/** Largest 1/2/3/5 x 10^k not above x. */
function niceBelow(x) {
  var p = Math.pow(10, Math.floor(Math.log10(x))), best = p;
  NICE.forEach(function (n) { if (n * p <= x) best = n * p; });
  return best;
}

/** Metric and nautical scale bars (Leaflet's own has metric and statute miles only). */
export function addScaleBars(map, maxWidthPx) {
  var control = L.control({ position: "bottomleft" });
  var metric, nautical;
  control.onAdd = function () {
    var box = L.DomUtil.create("div", "leaflet-control-scale tubes-scale");
    metric = L.DomUtil.create("div", "leaflet-control-scale-line scale-metric", box);
    nautical = L.DomUtil.create("div", "leaflet-control-scale-line scale-nautical", box);
    map.on("move zoom resize", update);
    map.whenReady(update);
    return box;
  };
  function update() {
    var y = map.getSize().y / 2;
    var metres = map.distance(map.containerPointToLatLng([0, y]), map.containerPointToLatLng([maxWidthPx, y]));
    if (!(metres > 0)) return;
    var m = niceBelow(metres);
    metric.style.width = Math.round(maxWidthPx * m / metres) + "px";
    metric.textContent = m >= 1000 ? m / 1000 + " km" : m + " m";
    var nm = niceBelow(metres / 1852);
    nautical.style.width = Math.round(maxWidthPx * nm * 1852 / metres) + "px";
    nautical.textContent = nm + " NM";
  }
  control.addTo(map);
  return control;
}

// ---------------------------------------------------------------- legend

var legendControl = null;

/** Replace the legend. rows: {colour, label, kind: "ring" | other, line: "dashed" | "dot" | "fill" | ...}. */
export function showLegend(map, rows) {
  if (legendControl) { map.removeControl(legendControl); legendControl = null; }
  if (!rows.length) return;
  legendControl = L.control({ position: "bottomright" });
  legendControl.onAdd = function () {
    var box = L.DomUtil.create("details", "tubes-legend");
    box.id = "legend";
    // On a phone the legend starts folded, so it does not cover the tube.
    box.open = !window.matchMedia("(max-width: 700px)").matches;
    box.appendChild(el("summary", { text: "Legend" }));
    rows.forEach(function (r) {
      var sw = el("span", { className: "swatch" + (r.line ? " swatch-" + r.line : "") });
      sw.style.borderColor = r.colour;
      sw.style.background = r.line === "dot" ? r.colour : r.line === "dashed" || r.line === "dotted" ? "transparent" : r.colour + "33";
      box.appendChild(el("div", { className: r.kind === "ring" ? "legend-ring" : "legend-line", "data-kind": r.kind }, [sw, r.label]));
    });
    L.DomEvent.disableClickPropagation(box);
    L.DomEvent.disableScrollPropagation(box);
    return box;
  };
  legendControl.addTo(map);
}
