/* The day's inputs that are places and states rather than numbers: hazard zones (uploaded as GeoJSON
 * or drawn on the map) and a tracked state (typed or pasted as JSON). They go into the submitted spec
 * as `spec.job.zones` (a FeatureCollection of named Polygons) and `spec.state`, the shapes issue 14
 * defines; the server checks them, and its 422s come back to these two fields (fieldFor in form.js).
 *
 * Zones are checked here only as far as the page can without guessing: a Polygon or MultiPolygon,
 * closed rings of at least four positions, a name. Self-intersection and the rest are the server's.
 */

import { state } from "./state.js";
import { isPhone, setPanelFolded } from "./controls.js";
import { openRing, toLatLngs } from "./geo.js";
import { $, el, escapeHtml } from "./util.js";

var MAX_ZONES = 1000;  // the spec's limit (app/spec): more is refused there anyway
var zones = [];        // [{name, geometry}] in input order
var preview = null;    // L.layerGroup of the zones as outlines, under any result
var drawing = null;    // {points: [[lat, lon]], line: L.polyline, unfold} while a zone is being drawn

function closedRing(ring) {
  if (!Array.isArray(ring) || ring.length < 3) return null;
  var out = ring.map(function (q) { return [Number(q[0]), Number(q[1])]; });
  if (out.some(function (q) { return !isFinite(q[0]) || !isFinite(q[1]); })) return null;
  var a = out[0], b = out[out.length - 1];
  if (a[0] !== b[0] || a[1] !== b[1]) out.push([a[0], a[1]]);
  return out.length >= 4 ? out : null;
}

/**
 * Zones from a GeoJSON text: a FeatureCollection, a Feature or a bare geometry.
 * Returns {zones, problems}: each problem names the feature it is about.
 */
export function parseZones(text, fallbackName) {
  var doc;
  try { doc = JSON.parse(text); } catch (e) { return { zones: [], problems: ["not JSON: " + e.message] }; }
  var feats = doc && doc.type === "FeatureCollection" ? doc.features
    : doc && doc.type === "Feature" ? [doc] : doc && doc.type ? [{ type: "Feature", geometry: doc, properties: {} }] : null;
  if (!Array.isArray(feats)) return { zones: [], problems: ["expected a GeoJSON FeatureCollection of Polygons"] };
  var out = [], problems = [];
  feats.forEach(function (f, i) {
    var g = (f && f.geometry) || {}, p = (f && f.properties) || {};
    var name = typeof p.name === "string" && p.name.trim() ? p.name.trim() : (fallbackName || "zone") + " " + (i + 1);
    var polys = g.type === "Polygon" ? [g.coordinates] : g.type === "MultiPolygon" ? g.coordinates : null;
    if (!Array.isArray(polys)) { problems.push("features[" + i + "]: a " + (g.type || "feature without geometry") + ", not a Polygon"); return; }
    var rings = polys.map(function (poly) { return Array.isArray(poly) ? poly.map(closedRing) : [null]; });
    if (rings.some(function (poly) { return !poly.length || poly.some(function (r) { return r === null; }); })) {
      problems.push("features[" + i + "] (" + name + "): every ring needs at least three distinct positions [lon, lat]");
      return;
    }
    out.push({ name: name, geometry: g.type === "Polygon" ? { type: "Polygon", coordinates: rings[0] } : { type: "MultiPolygon", coordinates: rings } });
  });
  return { zones: out, problems: problems };
}

/** The zones as the spec takes them, or null when there are none. */
export function zonesCollection() {
  if (!zones.length) return null;
  return {
    type: "FeatureCollection",
    features: zones.map(function (z) { return { type: "Feature", geometry: z.geometry, properties: { name: z.name } }; }),
  };
}

function redraw() {
  if (preview) state.map.removeLayer(preview);
  preview = L.layerGroup(zones.map(function (z) {
    var polys = z.geometry.type === "Polygon" ? [z.geometry.coordinates] : z.geometry.coordinates;
    var latlngs = polys.map(function (poly) { return poly.map(function (r) { return toLatLngs(openRing(r)); }); });
    return L.polygon(latlngs, { color: "#7a1fa2", weight: 2, dashArray: "5 4", fillOpacity: 0.05, className: "zone-input" })
      .bindTooltip("Zone to check: " + escapeHtml(z.name));
  })).addTo(state.map);
  var list = $("zone-list");
  list.textContent = "";
  zones.forEach(function (z, i) {
    var remove = el("button", { type: "button", className: "link", text: "remove", "aria-label": "remove zone " + z.name });
    remove.onclick = function () { zones.splice(i, 1); redraw(); };
    list.appendChild(el("li", {}, [z.name + " ", remove]));
  });
  $("zone-count").textContent = zones.length ? zones.length + " zone" + (zones.length > 1 ? "s" : "") : "none";
}

function note(text, isError) {
  var box = $("zone-note");
  box.textContent = text;
  box.className = isError ? "field-error" : "hint";
}

async function loadZoneFile(input) {
  var file = input.files && input.files[0];
  if (!file) return;
  var got = parseZones(await file.text(), file.name.replace(/\.[^.]*$/, ""));
  if (zones.length + got.zones.length > MAX_ZONES) got.problems.push("at most " + MAX_ZONES + " zones");
  else zones = zones.concat(got.zones);
  note(got.problems.length ? file.name + ": " + got.problems.join("; ") : "Read " + got.zones.length + " zone(s) from " + file.name, got.problems.length > 0);
  input.value = "";
  redraw();
}

// ---------------------------------------------------------------- drawing a zone on the map

function stopDrawing(keep) {
  if (!drawing) return;
  state.map.off("click", drawing.onClick);
  state.map.doubleClickZoom.enable();
  state.map.removeLayer(drawing.line);
  var pts = drawing.points, unfold = drawing.unfold;
  drawing = null;
  document.body.removeAttribute("data-drawing");
  $("zone-draw").textContent = "Draw a zone";
  $("draw-bar").hidden = true;
  // On a phone the sheet comes back, with the zone list and what became of the drawing.
  if (unfold) setPanelFolded(false);
  if (!keep) { note("Drawing cancelled", false); return; }
  if (pts.length < 3) { note("A zone needs at least three points", true); return; }
  var name = $("zone-name").value.trim() || "zone " + (zones.length + 1);
  var ring = pts.map(function (p) { return [p[1], p[0]]; });
  ring.push(ring[0].slice());
  zones.push({ name: name, geometry: { type: "Polygon", coordinates: [ring] } });
  $("zone-name").value = "";
  note("Added " + name, false);
  redraw();
}

function drawHint() {
  var n = drawing.points.length, verb = isPhone() ? "Tap" : "Click";
  $("draw-hint").textContent = n === 0 ? verb + " the map at each corner of the zone"
    : n + " corner" + (n > 1 ? "s" : "") + (n < 3 ? ": " + verb.toLowerCase() + " " + (3 - n) + " more at least" : ": Finish, or add more");
  $("zone-finish").disabled = n < 3;
}

function startDrawing() {
  if (drawing) { stopDrawing(false); return; }
  drawing = { points: [], line: L.polyline([], { color: "#7a1fa2", weight: 2, dashArray: "2 4" }).addTo(state.map) };
  drawing.onClick = function (e) {
    drawing.points.push([e.latlng.lat, e.latlng.lng]);
    drawing.line.setLatLngs(drawing.points.concat(drawing.points.length > 2 ? [drawing.points[0]] : []));
    drawHint();
  };
  // The read-off click (copy a point) stays off while drawing: body[data-drawing] tells controls.js.
  document.body.setAttribute("data-drawing", "1");
  state.map.doubleClickZoom.disable();
  state.map.on("click", drawing.onClick);
  $("zone-draw").textContent = "Cancel drawing";
  // On a phone the panel sheet covers the map's lower half: fold it away while the corners are tapped.
  if (isPhone() && !document.body.classList.contains("panel-folded")) {
    drawing.unfold = true;
    setPanelFolded(true);
  }
  $("draw-bar").hidden = false;
  drawHint();
  note((isPhone() ? "Tap" : "Click") + " the map at each corner, then Finish", false);
}

// ---------------------------------------------------------------- the tracked state

/** spec.state from the text box: undefined when empty, else the parsed object (or a problem). */
export function readState(bad) {
  var box = $("state-json"), text = box.value.trim();
  if (!text) return undefined;
  var s;
  try { s = JSON.parse(text); } catch (e) { bad(box, "spec.state", "Tracked state: not JSON (" + e.message + ")"); return undefined; }
  if (!s || typeof s !== "object" || Array.isArray(s)) { bad(box, "spec.state", "Tracked state: a JSON object, as the hint shows"); return undefined; }
  var v = s.velocity_enu_mps;
  if (v !== undefined && !(Array.isArray(v) && v.length === 3 && v.every(function (x) { return typeof x === "number" && isFinite(x); }))) {
    bad(box, "spec.state.velocity_enu_mps", "Tracked state: velocity_enu_mps must be three numbers [east, north, up]");
  }
  return s;
}

/** Put the zones and the tracked state into the spec being submitted. */
export function readDayInputs(spec, job, bad) {
  var fc = zonesCollection();
  if (fc) job.zones = fc; else delete job.zones;
  var s = readState(bad);
  if (s !== undefined) spec.state = s; else delete spec.state;
}

/** The form control for a server location under spec.job.zones or spec.state, else null. */
export function dayFieldFor(loc) {
  if (loc[0] !== "spec") return null;
  if (loc[1] === "state") return $("state-json");
  if (loc[1] === "job" && loc[2] === "zones") return $("zone-file");
  return null;
}

export function setUpDayInputs() {
  $("zone-file").addEventListener("change", function (e) { loadZoneFile(e.target); });
  $("zone-draw").addEventListener("click", startDrawing);
  $("zone-finish").addEventListener("click", function () { stopDrawing(true); });
  $("zone-cancel").addEventListener("click", function () { stopDrawing(false); });
  $("zone-clear").addEventListener("click", function () { zones = []; note("", false); redraw(); });
  redraw();
}
