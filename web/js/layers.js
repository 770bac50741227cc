/* Drawing a result: every job kind's GeoJSON on the map, with toggles, tooltips and a legend.
 *
 * The kinds name their features differently (a tube's cloud is "montecarlo", a Monte Carlo job's
 * "montecarlo_cloud"); roleOf() maps them onto one vocabulary, the same as app/export/features.py,
 * so a cloud is drawn as a cloud whatever job made it. Layers are kept as entries {layer, alt, group}:
 * a layer shows when its altitude's toggle and its group's toggle are both on.
 */

import { state } from "./state.js";
import { PALETTES, colourAt } from "./palette.js";
import { equivalentRadius, openRing, regionArea, toLatLngs } from "./geo.js";
import { showLegend } from "./controls.js";
import { setUpSlider } from "./slider.js";
import { showSensitivity, hideSensitivity } from "./sensitivity.js";
import { $, el, escapeHtml, fmtAlt, fmtArea, fmtDistance, fmtInt, fmtLatLon, fmtShape, fmtShare, fmtT, num } from "./util.js";

var ACCENTS = PALETTES.accents;
// Group -> the checkbox that shows or hides it (the altitude toggles are built per result).
export var GROUP_TOGGLES = {
  cloud: "toggle-montecarlo", track: "toggle-nominal", landing: "toggle-landing", hull: "toggle-hulls",
  ellipse: "toggle-ellipses", probability: "toggle-probability", zone: "toggle-zones", observed: "toggle-observed",
  slider: "toggle-slider",
};
var HULL_KINDS = ["hull", "convex_hull", "concave_hull"];
var CLOUD_KINDS = ["montecarlo", "montecarlo_cloud"];

/** The feature's role on the map (see app/export/features.py for the table). */
export function roleOf(feature) {
  var props = feature.properties || {}, type = (feature.geometry || {}).type;
  var kind = props.kind;
  if (typeof kind !== "string") {
    return { Polygon: "ring", MultiPolygon: "ring", LineString: "track", MultiPoint: "cloud", Point: "landing" }[type] || "other";
  }
  if (kind === "ring") return "ring";
  if (kind === "ring_grid") return "ring_grid";
  if (kind === "ring_level") return "ring_level";
  if (HULL_KINDS.indexOf(kind) >= 0) return "hull";
  if (CLOUD_KINDS.indexOf(kind) >= 0) return "cloud";
  if (kind === "nominal") return type === "LineString" || type === "MultiLineString" ? "track" : "point";
  if (kind === "track" || kind === "state") return "observed";
  if (["ellipse", "probability", "zone", "mean", "landing", "sensitivity"].indexOf(kind) >= 0) return kind;
  return "other";
}

/**
 * The ground's altitude as far as the result tells it. A tube's landing point carries the last
 * integration sample (a few metres below the ground), so the ground is an explicit
 * ground_altitude_m, a Monte Carlo cloud flagged landing, or the ring just above the landing sample.
 */
export function groundAltitude(features) {
  var landingAlt = null;
  for (var i = 0; i < features.length; i++) {
    var f = features[i], p = f.properties || {}, r = roleOf(f);
    if (num(p.ground_altitude_m) !== null) return p.ground_altitude_m;
    if (r === "cloud" && p.landing === true && num(p.altitude_m) !== null) return p.altitude_m;
    if (r === "landing") landingAlt = num(p.altitude_m);
  }
  if (landingAlt === null) return null;
  var near = features.filter(function (f) { return roleOf(f) === "ring"; })
    .map(function (f) { return num((f.properties || {}).altitude_m); })
    .filter(function (a) { return a !== null && a - landingAlt >= 0 && a - landingAlt <= 25; });
  if (near.length) return Math.min.apply(null, near);
  return Number.isInteger(landingAlt) ? landingAlt : null;
}

function palette() { return state.contrast ? PALETTES.contrast : PALETTES.standard; }

export function clearResult() {
  var res = state.result;
  if (!res) return;
  res.cancelled = true;
  res.entries.forEach(function (e) { state.map.removeLayer(e.layer); });
  showLegend(state.map, []);
  state.result = null;
  $("altitude-toggles").textContent = "";
  hideSensitivity();
}

/** Show or hide every layer as its altitude and group toggles say. */
export function refreshVisibility() {
  var res = state.result;
  if (!res) return;
  res.entries.forEach(function (e) {
    var on = !res.groupOff.has(e.group) && (e.alt === null || !res.altOff.has(e.alt));
    if (on && !state.map.hasLayer(e.layer)) e.layer.addTo(state.map);
    else if (!on && state.map.hasLayer(e.layer)) state.map.removeLayer(e.layer);
  });
}

function add(res, layer, group, alt) {
  res.entries.push({ layer: layer, group: group, alt: alt === undefined ? null : alt });
  layer.addTo(state.map);
  return layer;
}

// ---------------------------------------------------------------- tooltips

function timesLine(p) {
  var e = num(p.time_earliest_s), n = num(p.time_nominal_s), l = num(p.time_latest_s);
  if (e === null && n === null && l === null) return "";
  var parts = [];
  if (e !== null && l !== null) parts.push(fmtT(e) + " – " + fmtT(l));
  if (n !== null) parts.push("nominal " + fmtT(n));
  // The UTC twin of the nominal crossing (app/engine/day.py) when the spec gave deployment.utc.
  var when = typeof p.time_nominal_utc === "string" ? p.time_nominal_utc : p.utc_nominal;
  var utc = typeof when === "string" ? " (" + escapeHtml(when) + ")" : "";
  return "<br>crossing " + parts.join(", ") + utc;
}

/**
 * A polygon feature's parts and holes: its n_parts / n_holes properties (the faces method's), else
 * counted from the geometry. `polys` is [[exterior, hole, ...], ...].
 */
export function shapeOf(p, polys) {
  var holes = polys.reduce(function (sum, poly) { return sum + poly.length - 1; }, 0);
  return {
    parts: num(p.n_parts) !== null ? p.n_parts : polys.length,
    holes: num(p.n_holes) !== null ? p.n_holes : holes,
  };
}

function polygonTooltip(role, p, label, area, shape) {
  var html = "<b>" + escapeHtml(label) + "</b>";
  if (role === "ring" || role === "hull" || role === "probability") {
    html += "<br>area " + fmtArea(area) + " · radius ≈ " + fmtDistance(equivalentRadius(area)) + " (equal area)";
    // A region of several parts or with holes says so: its area is the parts' less the holes'.
    if (shape.parts !== 1 || shape.holes !== 0) html += "<br>" + fmtShape(shape.parts, shape.holes);
    if (num(p.max_radius_m) !== null) html += "<br>farthest " + fmtDistance(p.max_radius_m) + " from the nominal point";
  }
  if (role === "ring") {
    html += "<br>Monte Carlo inside " + fmtShare(p.mc_inside_share);
    if (num(p.area_over_mc_hull) !== null) html += "<br>area / MC hull " + p.area_over_mc_hull.toFixed(2);
  }
  if (role === "ellipse" && num(p.semi_major_m) !== null) {
    html += "<br>semi-axes " + fmtInt(p.semi_major_m) + " m × " + fmtInt(p.semi_minor_m) + " m" +
      (num(p.azimuth_deg) !== null ? ", major axis " + p.azimuth_deg.toFixed(0) + "°" : "");
  }
  if (role === "zone") {
    if (typeof p.reachable === "boolean") html += "<br>" + (p.reachable ? "reachable by the ground ring" : "not reachable");
    if (num(p.probability) !== null) {
      var ci = Array.isArray(p.probability_ci) && p.probability_ci.length === 2
        ? " (95 %: " + (100 * p.probability_ci[0]).toPrecision(2) + "–" + (100 * p.probability_ci[1]).toPrecision(2) + " %)" : "";
      html += "<br>landing probability " + (100 * p.probability).toPrecision(2) + " %" + ci +
        (num(p.n_samples) !== null ? " of " + fmtInt(p.n_samples) + " runs" : "");
    }
    if (num(p.closest_m) !== null) html += "<br>closest approach " + fmtDistance(p.closest_m);
    if (Array.isArray(p.altitudes_over_m) && p.altitudes_over_m.length) {
      html += "<br>tube over it at " + p.altitudes_over_m.map(fmtAlt).join(", ");
    }
  }
  return html + timesLine(p);
}

function polygonLabel(role, p, alt, ground) {
  var at = alt !== null ? fmtAlt(alt) : "";
  if (role === "ring") return (at || "ring") + (alt !== null && alt === ground ? " (ground: landing footprint)" : "");
  if (role === "hull") return at + " " + String(p.kind || "hull").replace("_", " ") + " (Monte Carlo)";
  if (role === "ellipse") return (num(p.probability) !== null ? +(100 * p.probability).toFixed(2) + " % ellipse " : "ellipse ") + at;
  if (role === "probability") return (num(p.level) !== null ? +(100 * p.level).toFixed(2) + " % region " : "region ") + at;
  if (role === "zone") return "Zone " + (p.name || "");
  return at || role;
}

// ---------------------------------------------------------------- the nominal trajectory

/** Altitude of each vertex of a track: its third coordinates or its altitudes_m property. */
function trackHeights(f) {
  var c = f.geometry.coordinates, p = f.properties || {};
  if (c.length && c.every(function (q) { return num(q[2]) !== null; })) return c.map(function (q) { return q[2]; });
  if (Array.isArray(p.altitudes_m) && p.altitudes_m.length === c.length) return p.altitudes_m;
  return null;
}

function trackTimes(f) {
  var p = f.properties || {};
  return Array.isArray(p.times_s) && p.times_s.length === f.geometry.coordinates.length ? p.times_s : null;
}

/** Positions along a track where `values` (times or heights, monotonic) pass each of `levels`. */
function ticksAlong(coords, values, levels) {
  var out = [];
  levels.forEach(function (level) {
    for (var i = 0; i + 1 < values.length; i++) {
      var a = values[i], b = values[i + 1];
      if ((a - level) * (b - level) <= 0 && a !== b) {
        var t = (level - a) / (b - a), p = coords[i], q = coords[i + 1];
        out.push({ level: level, lon: p[0] + t * (q[0] - p[0]), lat: p[1] + t * (q[1] - p[1]) });
        return;
      }
    }
  });
  return out;
}

function drawTrack(res, f) {
  var coords = f.geometry.coordinates, heights = trackHeights(f), times = trackTimes(f);
  var line = L.polyline(toLatLngs(coords), {
    color: ACCENTS.track, weight: 2, dashArray: "6 4", className: "tube-nominal",
  }).bindTooltip("Nominal trajectory", { sticky: true });
  // The tooltip says the altitude and time of the nearest vertex: a hover reads the track off.
  line.on("mousemove", function (e) {
    var best = 0, bestD = Infinity;
    for (var i = 0; i < coords.length; i++) {
      var d = (coords[i][0] - e.latlng.lng) ** 2 + (coords[i][1] - e.latlng.lat) ** 2;
      if (d < bestD) { bestD = d; best = i; }
    }
    line.setTooltipContent("<b>Nominal trajectory</b>" + (heights ? "<br>altitude " + fmtAlt(heights[best]) : "") +
      (times ? "<br>" + fmtT(times[best]) + " after deployment" : ""));
  });
  add(res, line, "track");
  res.kinds.add("track");
  // Ticks: every minute of flight when the track has times, else every 1,000 m of altitude.
  var ticks = [];
  if (times) {
    // About eight ticks whatever the descent's length: 30 s, 1, 2, 3, 5 or 10 min apart.
    var span = times[times.length - 1] - times[0], levels = [];
    var step = [30, 60, 120, 180, 300, 600].filter(function (s) { return span / s <= 8; })[0] || 600;
    for (var t = Math.ceil(times[0] / step) * step; t <= times[times.length - 1]; t += step) if (t > times[0]) levels.push(t);
    ticks = ticksAlong(coords, times, levels).map(function (k) { return Object.assign(k, { text: fmtT(k.level) }); });
    res.trackTicks = "time";
    res.tickStep_s = step;
  } else if (heights) {
    var hi = Math.max.apply(null, heights), lo = Math.min.apply(null, heights), hl = [];
    for (var h = Math.floor(hi / 1000) * 1000; h > lo; h -= 1000) if (h < hi) hl.push(h);
    ticks = ticksAlong(coords, heights, hl).map(function (k) { return Object.assign(k, { text: fmtAlt(k.level) }); });
    res.trackTicks = "altitude";
  }
  ticks.forEach(function (k) {
    add(res, L.marker([k.lat, k.lon], {
      interactive: false, keyboard: false,
      icon: L.divIcon({ className: "track-tick", html: "<span>" + escapeHtml(k.text) + "</span>", iconSize: [8, 8] }),
    }), "track");
  });
}

function drawLanding(res, f, ground) {
  var ll = [f.geometry.coordinates[1], f.geometry.coordinates[0]];
  var p = f.properties || {}, pos = fmtLatLon(ll[0], ll[1]);
  var html = "<b>Nominal landing point</b>" + (ground !== null ? " on the ground, " + fmtAlt(ground) : "") +
    "<br>" + escapeHtml(pos.decimal) + "<br>" + escapeHtml(pos.dm) +
    (num(p.time_s) !== null ? "<br>" + fmtT(p.time_s) + " after deployment" +
      (typeof p.time_utc === "string" ? " (" + escapeHtml(p.time_utc) + ")" : "") : "") + timesLine(p);
  add(res, L.circleMarker(ll, {
    radius: 6, color: "#fff", weight: 2, fillColor: ACCENTS.landing, fillOpacity: 1, className: "tube-landing",
  }).bindTooltip(html), "landing");
  res.kinds.add("landing");
  res.landing = { lat: ll[0], lon: ll[1], time_s: num(p.time_s) };
}

// ---------------------------------------------------------------- the whole result

/** Draw a result FeatureCollection: any subset of rings, regions, zones, hulls, cloud, track, landing. */
export function showResult(fc, job) {
  clearResult();
  var t0 = performance.now();
  state.shown = { fc: fc, job: job };
  var all = fc && Array.isArray(fc.features) ? fc.features : [];
  var features = all.filter(function (f) { return f && f.geometry && f.geometry.coordinates; });
  var res = {
    entries: [], rings: [], kinds: new Set(), altOff: new Set(), groupOff: new Set(), slider: null,
    alts: [], ground: groundAltitude(features), cancelled: false,
  };
  state.result = res;
  var pal = palette();

  var tinted = features.filter(function (f) {
    return ["ring", "hull", "ellipse", "probability", "cloud", "mean", "point"].indexOf(roleOf(f)) >= 0;
  });
  var alts = tinted.map(function (f) { return num((f.properties || {}).altitude_m); }).filter(function (a) { return a !== null; });
  // The colour scale spans the altitudes shown (with none, every colour is the middle one).
  var low = alts.length ? Math.min.apply(null, alts) : 0, high = alts.length ? Math.max.apply(null, alts) : 0;
  function colour(alt) { return colourAt(pal.stops, alt === null ? low : alt, low, high); }
  var legendRows = [];
  var altitudeRows = new Map();  // alt -> {colour, parts: [text]} for the per-altitude toggles

  function noteAltitude(alt, text) {
    if (alt === null) return;
    if (!altitudeRows.has(alt)) altitudeRows.set(alt, { colour: colour(alt), parts: [] });
    if (text) altitudeRows.get(alt).parts.push(text);
  }

  // Bottom to top: zones, hulls, ellipses, probability regions, then the rings from the highest
  // down, so that the ground ring (the landing footprint) lies on top of everything.
  var order = { zone: 0, hull: 1, ellipse: 2, probability: 3, ring: 4 };
  var polygons = features.filter(function (f) {
    var t = f.geometry.type;
    return order[roleOf(f)] !== undefined && (t === "Polygon" || t === "MultiPolygon");
  }).sort(function (a, b) {
    var ra = order[roleOf(a)], rb = order[roleOf(b)];
    if (ra !== rb) return ra - rb;
    var aa = num((a.properties || {}).altitude_m), ab = num((b.properties || {}).altitude_m);
    return (ab === null ? -1e9 : ab) - (aa === null ? -1e9 : aa);
  });

  polygons.forEach(function (f) {
    var p = f.properties || {}, role = roleOf(f), alt = num(p.altitude_m);
    var multi = f.geometry.type === "MultiPolygon";
    var polys = multi ? f.geometry.coordinates : [f.geometry.coordinates];
    // Every ring of every part, open: the exteriors and their holes.
    var open = polys.map(function (poly) { return poly.map(openRing); });
    var area = num(p.ring_area_m2) !== null ? p.ring_area_m2 : num(p.area_m2) !== null ? p.area_m2 : regionArea(open);
    var shape = shapeOf(p, open);
    var label = polygonLabel(role, p, alt, res.ground);
    var c = colour(alt), style;
    var isGround = role === "ring" && alt !== null && alt === res.ground;
    if (role === "ring") {
      style = { color: c, weight: pal.weight + (isGround ? 1 : 0), fillColor: c, fillOpacity: pal.fill_opacity,
                className: "tube-ring" + (isGround ? " tube-ring-ground" : "") };
    } else if (role === "hull") {
      var concave = p.kind === "concave_hull";
      style = { color: c, weight: 1.5, fillColor: c, fillOpacity: 0.04, dashArray: concave ? "1 4" : "4 4",
                className: "tube-hull" + (concave ? " tube-hull-concave" : "") };
    } else if (role === "ellipse") {
      style = { color: c, weight: 1.5, fill: false, dashArray: "8 3 2 3", className: "mc-ellipse" };
    } else if (role === "probability") {
      var level = num(p.level) || 0.5;
      style = { color: ACCENTS.probability, weight: 1.5, fillColor: ACCENTS.probability,
                fillOpacity: level <= 0.5 ? 0.28 : level <= 0.95 ? 0.16 : 0.08, className: "tube-probability" };
    } else {
      var zc = p.reachable ? ACCENTS.zone_reachable : ACCENTS.zone_unreachable;
      style = { color: zc, weight: 2, fillColor: zc, fillOpacity: p.reachable ? 0.3 : 0.12, className: "tube-zone" };
    }
    // Leaflet reads [[ring], [ring]] as several polygons but [ring, ring] as one with a hole.
    var latlngs = open.map(function (poly) { return poly.map(toLatLngs); });
    var layer = L.polygon(multi ? latlngs : latlngs[0], style);
    layer.bindTooltip(polygonTooltip(role, p, label, area, shape), { sticky: true });
    add(res, layer, role === "zone" ? "zone" : role, role === "zone" ? null : alt);
    res.kinds.add(role);
    if (role === "ring") {
      var odd = shape.parts !== 1 || shape.holes !== 0;
      noteAltitude(alt, fmtArea(area) + (odd ? " (" + fmtShape(shape.parts, shape.holes) + ")" : "") +
        " · MC " + fmtShare(p.mc_inside_share));
      legendRows.push({ colour: c, label: label, kind: "ring", alt: alt });
      if (alt !== null) {
        // `polys` (every part with its holes) is what a point is inside of; `coords`, the exterior,
        // is what the paper's slider blends, and only a ring of one part without holes (`simple`) has one.
        res.rings.push({ alt: alt, coords: open[0][0], polys: open, simple: open.length === 1 && open[0].length === 1,
                         area: area, parts: shape.parts, holes: shape.holes, colour: c,
                         t_nominal: num(p.time_nominal_s), t_earliest: num(p.time_earliest_s), t_latest: num(p.time_latest_s) });
      }
    } else if (role === "hull") {
      noteAltitude(alt, (p.kind === "concave_hull" ? "concave " : "hull ") + fmtArea(area));
      if (!features.some(function (g) { return roleOf(g) === "ring"; }) && p.kind !== "concave_hull") {
        legendRows.push({ colour: c, label: (alt !== null ? fmtAlt(alt) : "hull") + " (hull)", kind: "ring", alt: alt });
      }
    } else {
      noteAltitude(alt, null);
    }
  });
  var firstRingDrawn = performance.now();

  features.forEach(function (f) {
    var role = roleOf(f), g = f.geometry, p = f.properties || {}, alt = num(p.altitude_m);
    if (role === "track" && g.type === "LineString") drawTrack(res, f);
    else if (role === "landing" && g.type === "Point") drawLanding(res, f, res.ground);
    else if (role === "mean" && g.type === "Point" && num(p.cep_m) !== null) {
      var ll = [g.coordinates[1], g.coordinates[0]];
      add(res, L.circle(ll, { radius: p.cep_m, color: ACCENTS.cep, weight: 1.5, fill: false, className: "mc-cep" })
        .bindTooltip("<b>CEP " + fmtAlt(p.cep_m) + "</b> about the Monte Carlo mean at " +
          (alt !== null ? fmtAlt(alt) : "?") + "<br>half the runs are inside this circle", { sticky: true }), "ellipse", alt);
      add(res, L.circleMarker(ll, { radius: 2.5, color: ACCENTS.cep, fillOpacity: 1, weight: 1, className: "mc-mean" }), "ellipse", alt);
      res.kinds.add("cep");
      noteAltitude(alt, "CEP " + fmtInt(p.cep_m) + " m");
    } else if (role === "point" && g.type === "Point") {
      add(res, L.circleMarker([g.coordinates[1], g.coordinates[0]], {
        radius: 3, color: "#fff", weight: 1, fillColor: ACCENTS.track, fillOpacity: 1, className: "mc-nominal",
      }).bindTooltip("Nominal point at " + (alt !== null ? fmtAlt(alt) : "?")), "track", alt);
      res.kinds.add("track");
    } else if (role === "observed") {
      var obs = g.type === "Point"
        ? L.circleMarker([g.coordinates[1], g.coordinates[0]], { radius: 5, color: ACCENTS.observed, fillOpacity: 1, className: "tube-observed" })
        : L.polyline(toLatLngs(g.type === "LineString" ? g.coordinates : [].concat.apply([], g.coordinates)),
          { color: ACCENTS.observed, weight: 3, className: "tube-observed" });
      add(res, obs.bindTooltip("<b>" + (g.type === "Point" ? "Tracked state" : "Track so far") + "</b>" +
        (alt !== null ? "<br>" + fmtAlt(alt) : "") + (num(p.time_s) !== null ? "<br>" + fmtT(p.time_s) : "")), "observed");
      res.kinds.add("observed");
    }
  });

  // A fine altitude grid of rings (kind "ring_grid", from the tube method) is for the slider only:
  // it is blended between its own neighbours, never drawn or listed.
  res.gridRings = features.filter(function (f) {
    return roleOf(f) === "ring_grid" && f.geometry.type === "Polygon" && num((f.properties || {}).altitude_m) !== null;
  }).map(function (f) {
    var p = f.properties;
    return { alt: p.altitude_m, coords: openRing(f.geometry.coordinates[0]), t_nominal: num(p.time_nominal_s), grid: true };
  });
  // The faces method's level grid (kind "ring_level"): the region traced by the engine at each level,
  // Polygon or MultiPolygon with holes. Slider data too, never drawn or listed: the slider shows the level.
  res.levels = features.filter(function (f) {
    var t = f.geometry.type;
    return roleOf(f) === "ring_level" && (t === "Polygon" || t === "MultiPolygon") && num((f.properties || {}).altitude_m) !== null;
  }).map(function (f) {
    var p = f.properties, polys = f.geometry.type === "MultiPolygon" ? f.geometry.coordinates : [f.geometry.coordinates];
    var open = polys.map(function (poly) { return poly.map(openRing); }), shape = shapeOf(p, open);
    return { alt: p.altitude_m, polys: open, area: num(p.area_m2) !== null ? p.area_m2 : regionArea(open),
             parts: shape.parts, holes: shape.holes, computed: p.computed === true };
  });

  // The clouds (thousands of points) are drawn after the first paint, so the rings show at once.
  var clouds = features.filter(function (f) { return roleOf(f) === "cloud" && (f.geometry.type === "MultiPoint" || f.geometry.type === "Point"); });
  clouds.forEach(function (f) {
    var alt = num((f.properties || {}).altitude_m), n = f.geometry.type === "Point" ? 1 : f.geometry.coordinates.length;
    noteAltitude(alt, fmtInt(n) + " MC points");
  });
  if (clouds.length) res.kinds.add("cloud");

  buildAltitudeToggles(res, altitudeRows);
  bindGroupToggles(res);
  setUpSlider(res);
  if (res.slider) legendRows.push({ colour: ACCENTS.slider, label: "slider altitude", line: "dashed", kind: "slider" });
  if (res.kinds.has("probability")) legendRows.push({ colour: ACCENTS.probability, label: "probability regions (50/95/99.7 %)", kind: "probability" });
  if (res.kinds.has("zone")) legendRows.push({ colour: ACCENTS.zone_reachable, label: "hazard zone (reachable)", kind: "zone" });
  if (res.kinds.has("ellipse")) legendRows.push({ colour: colour(high), label: "Monte Carlo ellipses", line: "dashed", kind: "ellipse" });
  if (res.kinds.has("cep")) legendRows.push({ colour: ACCENTS.cep, label: "CEP circle (50 %)", line: "dashed", kind: "cep" });
  if (res.kinds.has("track")) legendRows.push({ colour: ACCENTS.track, label: "nominal trajectory" + (res.trackTicks === "time" ? " (ticks: time after deployment)" : res.trackTicks === "altitude" ? " (ticks: altitude)" : ""), line: "dashed", kind: "track" });
  if (res.kinds.has("observed")) legendRows.push({ colour: ACCENTS.observed, label: "tracked states", line: "dashed", kind: "observed" });
  if (res.kinds.has("landing")) legendRows.push({ colour: ACCENTS.landing, label: "landing point", line: "dot", kind: "landing" });
  if (res.kinds.has("cloud")) legendRows.push({ colour: colour(low), label: "Monte Carlo points", line: "dot", kind: "cloud" });
  showLegend(state.map, legendRows);
  fitTo(res, clouds);

  state.timings.drawMs = performance.now() - t0;
  state.timings.firstRingMs = firstRingDrawn - t0;
  requestAnimationFrame(function () {
    state.timings.firstRing = performance.now();
    state.timings.firstRingEpochMs = Date.now();
    if (!res.cancelled) setTimeout(function () { drawClouds(res, clouds, colour); }, 0);
  });

  var sens = all.filter(function (f) { return roleOf(f) === "sensitivity"; });
  if (sens.length) showSensitivity(sens[0].properties || {});
  return res;
}

function drawClouds(res, clouds, colour) {
  if (res.cancelled) return;
  clouds.forEach(function (f) {
    var alt = num((f.properties || {}).altitude_m), c = colour(alt);
    var pts = f.geometry.type === "Point" ? [f.geometry.coordinates] : f.geometry.coordinates;
    var group = L.layerGroup(pts.map(function (q) {
      return L.circleMarker([q[1], q[0]], {
        renderer: state.cloudRenderer, radius: 1.6, stroke: false, fillColor: c, fillOpacity: 0.65, interactive: false,
      });
    }));
    res.entries.push({ layer: group, group: "cloud", alt: alt });
  });
  refreshVisibility();
  document.body.setAttribute("data-cloud", "1");
}

function fitTo(res, clouds) {
  var bounds = L.latLngBounds([]);
  res.entries.forEach(function (e) {
    if (e.layer.getBounds) bounds.extend(e.layer.getBounds());
    else if (e.layer.getLatLng) bounds.extend(e.layer.getLatLng());
  });
  clouds.forEach(function (f) {
    var pts = f.geometry.type === "Point" ? [f.geometry.coordinates] : f.geometry.coordinates;
    pts.forEach(function (q) { bounds.extend([q[1], q[0]]); });
  });
  if (bounds.isValid()) state.map.fitBounds(bounds, { padding: [24, 24] });
}

function buildAltitudeToggles(res, rows) {
  var box = $("altitude-toggles");
  box.textContent = "";
  Array.from(rows.keys()).sort(function (a, b) { return b - a; }).forEach(function (alt) {
    var row = rows.get(alt);
    var input = el("input", { type: "checkbox", "data-altitude": String(alt) });
    input.checked = true;
    input.onchange = function () {
      if (input.checked) res.altOff.delete(alt); else res.altOff.add(alt);
      refreshVisibility();
    };
    var sw = el("span", { className: "swatch" });
    sw.style.borderColor = row.colour;
    var text = fmtAlt(alt) + (alt === res.ground ? " (ground)" : "") + (row.parts.length ? " · " + row.parts.join(" · ") : "");
    box.appendChild(el("label", { className: "check" }, [input, sw, text]));
  });
}

function bindGroupToggles(res) {
  Object.keys(GROUP_TOGGLES).forEach(function (group) {
    var box = $(GROUP_TOGGLES[group]);
    if (!box) return;
    var present = group === "slider" ? true : group === "ellipse" ? res.kinds.has("ellipse") || res.kinds.has("cep") : res.kinds.has(group);
    box.checked = true;
    box.disabled = !present;
    if (group !== "slider") box.closest("label").hidden = !present && ["hull", "ellipse", "probability", "zone", "observed"].indexOf(group) >= 0;
    box.onchange = function () {
      if (box.checked) res.groupOff.delete(group); else res.groupOff.add(group);
      refreshVisibility();
    };
  });
}
