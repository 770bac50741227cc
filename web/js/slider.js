/* The altitude slider: the ring at any altitude between the computed ones, redrawn on every step.
 *
 * Two paths, by what the result carries:
 * - the faces method's level grid (kind "ring_level", docs/tube.md "The faces method"): the region
 *   the engine traced at each of ~17 levels, Polygon or MultiPolygon with holes. A shape may split or
 *   open and close holes between levels, so two levels cannot be blended vertex by vertex: the
 *   slider shows the level nearest its value (its steps are the levels when they are evenly spaced)
 *   with the engine's own area, parts and holes;
 * - the paper's method (moead): every ring on one angular grid, blended vertex by vertex between the
 *   two rings (or "ring_grid" rings) either side of the slider's altitude.
 */

import { state } from "./state.js";
import { PALETTES } from "./palette.js";
import { ringAreaFlat, equivalentRadius } from "./geo.js";
import { $, fmtAlt, fmtArea, fmtDistance, fmtInt, fmtShape, fmtT, num } from "./util.js";

/** [lon, lat] pairs as one flat Float64Array [lon0, lat0, lon1, lat1, ...]. */
function flatCoords(coords) {
  var xy = new Float64Array(2 * coords.length);
  for (var j = 0; j < coords.length; j++) { xy[2 * j] = coords[j][0]; xy[2 * j + 1] = coords[j][1]; }
  return xy;
}

/**
 * Index i of the pair of rings (i, i + 1) that brackets `alt`, inside the span: the first i with
 * rings[i + 1].alt >= alt, as geo.js's interpolateRing() picks it, found by bisection.
 */
function bracket(rings, alt) {
  var lo = 0, hi = rings.length - 2;
  while (lo < hi) {
    var mid = (lo + hi) >> 1;
    if (rings[mid + 1].alt >= alt) hi = mid; else lo = mid + 1;
  }
  return lo;
}

/**
 * The rings the slider blends: the result's fine altitude grid when it has one (kind "ring_grid"),
 * with the drawn rings at their own altitudes where they share its vertex grid; else the drawn rings.
 */
function sliderRings(res) {
  var grid = (res.gridRings || []).slice();
  var byAlt = new Map();
  grid.forEach(function (r) { byAlt.set(r.alt, r); });
  // Only a ring of one part without holes can be blended (its exterior is the whole of it).
  var simple = res.rings.filter(function (r) { return r.simple !== false; });
  if (grid.length) {
    simple.forEach(function (r) { if (r.coords.length === grid[0].coords.length) byAlt.set(r.alt, r); });
  } else {
    simple.forEach(function (r) { byAlt.set(r.alt, r); });
  }
  return Array.from(byAlt.values()).sort(function (a, b) { return a.alt - b.alt; });
}

/**
 * The blended ring's outline on its layer, redrawn in place: what layer.setLatLngs(latlngs) does
 * (Leaflet 1.9: Polyline._setLatLngs, _project, Polygon._clipPoints with noClip, _simplifyPoints,
 * SVG pointsToPath), but into objects made once here (the layer's LatLngs wrapper and bounds, one
 * Point per vertex, the pixel bounds), projecting with Leaflet's own arithmetic (Web Mercator,
 * map.latLngToLayerPoint's rounding) and simplifying in scratch arrays, so that a step leaves next
 * to no garbage: the simplified ring's one array and the path string.
 */
function BlendOutline(latlngs) {
  this.latlngs = latlngs;        // the blend writes into these LatLngs
  this.wrapped = [latlngs];      // Polygon._setLatLngs nests a flat ring
  this.bounds = L.latLngBounds(latlngs);
  this.pts = latlngs.map(function () { return L.point(0, 0); });
  this.raw = [this.pts];
  this.simple = [null];
  this.rawPx = L.bounds(L.point(0, 0), L.point(0, 0));
  this.px = L.bounds(L.point(0, 0), L.point(0, 0));
  this.kept = new Int32Array(latlngs.length);     // the simplification's scratch: indices into pts
  this.markers = new Uint8Array(latlngs.length);
}

/**
 * L.LineUtil.simplify(this.pts, tolerance) (Leaflet 1.9): the same radial-distance reduction, then
 * the same Douglas-Peucker recursion with Leaflet's own segment distance, on indices in the scratch
 * arrays, so that only the result is a new array (of the same Points, as Leaflet's is).
 */
BlendOutline.prototype.simplify = function (tolerance) {
  var pts = this.pts, n = pts.length, kept = this.kept, markers = this.markers, m = 0, prev = 0, i, dx, dy;
  if (!tolerance || !n) return pts.slice();
  var sq = tolerance * tolerance;
  kept[m++] = 0;
  for (i = 1; i < n; i++) {
    dx = pts[prev].x - pts[i].x;
    dy = pts[prev].y - pts[i].y;
    if (dx * dx + dy * dy > sq) { kept[m++] = i; prev = i; }
  }
  if (prev < n - 1) kept[m++] = n - 1;
  markers.fill(0, 0, m);
  markers[0] = markers[m - 1] = 1;
  var segment = L.LineUtil._sqClosestPointOnSegment;
  (function step(first, last) {
    var max = 0, index, d;
    for (var j = first + 1; j <= last - 1; j++) {
      d = segment(pts[kept[j]], pts[kept[first]], pts[kept[last]], true);
      if (d > max) { index = j; max = d; }
    }
    if (max > sq) {
      markers[index] = 1;
      step(first, index);
      step(index, last);
    }
  })(0, m - 1);
  var count = 0;
  for (i = 0; i < m; i++) count += markers[i];
  var out = new Array(count);
  for (i = 0, count = 0; i < m; i++) if (markers[i]) out[count++] = pts[kept[i]];
  return out;
};

/** map.latLngToLayerPoint(latlng) into `out`: the same operations in the same order, for Web Mercator. */
function mercatorInto(out, ll, proj, tr, scale, origin) {
  var d = Math.PI / 180, max = proj.MAX_LATITUDE, lat = Math.max(Math.min(max, ll.lat), -max), sin = Math.sin(lat * d);
  var x = proj.R * ll.lng * d, y = proj.R * Math.log((1 + sin) / (1 - sin)) / 2;
  x = scale * (tr._a * x + tr._b);
  y = scale * (tr._c * y + tr._d);
  out.x = Math.round(x) - origin.x;
  out.y = Math.round(y) - origin.y;
}

/** The box of items[0..n) written into lo and hi in place (keys a and b: lat/lng or x/y), as L.Bounds extends it. */
function spanInto(lo, hi, items, n, a, b) {
  var j, p;
  lo[a] = hi[a] = items[0][a];
  lo[b] = hi[b] = items[0][b];
  for (j = 1; j < n; j++) {
    p = items[j];
    lo[a] = Math.min(p[a], lo[a]);
    lo[b] = Math.min(p[b], lo[b]);
    hi[a] = Math.max(p[a], hi[a]);
    hi[b] = Math.max(p[b], hi[b]);
  }
}

BlendOutline.prototype.showOn = function (layer) {
  var ll = this.latlngs, n = ll.length, map = layer._map;
  // Polygon._convertLatLngs drops a last vertex equal to the first: a blend never makes one, but
  // should it, Leaflet's own setLatLngs draws it.
  if (n < 3 || ll[0].equals(ll[n - 1])) { layer.setLatLngs(ll); return; }
  var j, p;
  spanInto(this.bounds._southWest, this.bounds._northEast, ll, n, 'lat', 'lng');
  layer._latlngs = this.wrapped;
  layer._bounds = this.bounds;
  if (!map || !layer._path) return;  // off the map (its toggle): Leaflet projects it when it is added again
  var crs = map.options.crs, pts = this.pts, origin = map.getPixelOrigin();
  if (crs.projection === L.Projection.SphericalMercator && crs.transformation && crs.transformation._a !== undefined) {
    var scale = crs.scale(map.getZoom());
    for (j = 0; j < n; j++) mercatorInto(pts[j], ll[j], crs.projection, crs.transformation, scale, origin);
  } else {
    for (j = 0; j < n; j++) { p = map.latLngToLayerPoint(ll[j]); pts[j].x = p.x; pts[j].y = p.y; }
  }
  var min = this.rawPx.min, max = this.rawPx.max;
  spanInto(min, max, pts, n, 'x', 'y');
  var w = layer._clickTolerance();
  this.px.min.x = min.x - w;
  this.px.min.y = min.y - w;
  this.px.max.x = max.x + w;
  this.px.max.y = max.y + w;
  layer._rawPxBounds = this.rawPx;
  layer._pxBounds = this.px;
  // Polygon._clipPoints, noClip: the ring when its pixel bounds meet the renderer's (padded by the
  // stroke weight), else nothing ("M0 0"); then Polyline._simplifyPoints and SVG._updatePoly.
  var b = layer._renderer._bounds, wt = layer.options.weight, px = this.px;
  if (b && px.min.x <= b.max.x + wt && px.max.x >= b.min.x - wt && px.min.y <= b.max.y + wt && px.max.y >= b.min.y - wt) {
    this.simple[0] = this.simplify(layer.options.smoothFactor);
    layer._rings = layer._parts = this.simple;
    layer._path.setAttribute("d", L.SVG.pointsToPath(this.simple, true));
  } else {
    this.raw[0] = pts;  // (a pan's _simplifyPoints may have replaced it in place)
    layer._rings = this.raw;
    layer._parts = [];
    layer._path.setAttribute("d", "M0 0");
  }
};

export function setUpSlider(res) {
  var levels = (res.levels || []).slice().sort(function (a, b) { return a.alt - b.alt; });
  $("slider-toggle-label").textContent = levels.length >= 2 ? "ring at the slider's level" : "interpolated ring";
  if (levels.length >= 2) return setUpLevelSlider(res, levels);
  var slider = $("altitude-slider"), info = $("slider-info"), toggle = $("toggle-slider");
  var rings = sliderRings(res);
  var sameGrid = rings.length >= 2 && rings.every(function (r) { return r.coords.length === rings[0].coords.length; });
  slider.disabled = !sameGrid;
  toggle.disabled = !sameGrid;
  $("altitude-value").textContent = "";
  slider.oninput = null;
  if (!sameGrid) {
    info.textContent = rings.length < 2
      ? "Interpolation needs rings at two altitudes or more."
      : "These rings do not share a vertex grid, so they cannot be interpolated.";
    return;
  }
  var low = rings[0].alt, high = rings[rings.length - 1].alt;
  slider.min = String(low);
  slider.max = String(high);
  // 200 slider positions whatever the altitude span; an exact divisor, so both ends are reachable.
  slider.step = String((high - low) / 200);
  slider.value = String((low + high) / 2);

  // A step allocates next to nothing, so it does not bring on the garbage collector: every ring is
  // flattened once here, the blend is written into one scratch array and into the layer's own
  // LatLng objects (Leaflet keeps LatLng instances as they are), and the ring is not clipped to the
  // view (a few hundred vertices; clipping would copy them four times a step), and it is projected
  // into Points made once (BlendOutline). Chromium's sampling heap profiler, 360 vertices, the
  // benchmark's first 200 steps (the JIT cold): 130 kB a step at first, 46 kB with setLatLngs on the
  // layer's own LatLngs, 14 kB now: the path string, the simplified ring, and numbers the cold code
  // boxes.
  var n = rings[0].coords.length;
  var flats = rings.map(function (r) { return flatCoords(r.coords); });
  var cur = new Float64Array(2 * n);
  var latlngs = rings[0].coords.map(function (p) { return L.latLng(p[1], p[0]); });
  var layer = L.polygon(latlngs, {
    color: PALETTES.accents.slider, weight: 3, fill: false, dashArray: "8 5", className: "tube-slider-ring", noClip: true,
  });
  layer.bindTooltip("", { sticky: true });
  res.slider = layer;
  res.entries.push({ layer: layer, group: "slider", alt: null });
  layer.addTo(state.map);
  var outline = new BlendOutline(latlngs);
  var last = rings.length - 1;

  /** The ring at `alt` into `cur` and `latlngs`, the same blend as geo.js's interpolateRing(). */
  function blend(alt) {
    var i, t = 0, between = false;
    if (alt <= rings[0].alt) i = 0;
    else if (alt >= rings[last].alt) i = last;
    else {
      i = bracket(rings, alt);
      t = (alt - rings[i].alt) / (rings[i + 1].alt - rings[i].alt);
      between = true;
    }
    var a = flats[i], b = between ? flats[i + 1] : a;
    for (var j = 0; j < n; j++) {
      var x = a[2 * j] + t * (b[2 * j] - a[2 * j]), y = a[2 * j + 1] + t * (b[2 * j + 1] - a[2 * j + 1]);
      cur[2 * j] = x;
      cur[2 * j + 1] = y;
      latlngs[j].lng = x;
      latlngs[j].lat = y;
    }
    return { lower: rings[i], upper: between ? rings[i + 1] : rings[i], t: t };
  }

  function update() {
    var t0 = performance.now();
    var alt = Number(slider.value);
    var r = blend(alt);
    outline.showOn(layer);
    var area = ringAreaFlat(cur);
    $("altitude-value").textContent = fmtAlt(alt);
    var grid = r.lower.grid || r.upper.grid ? " (the result's fine altitude grid)" : "";
    var between = r.lower === r.upper
      ? "the computed ring at " + fmtAlt(r.lower.alt) + grid
      : "interpolated between " + fmtAlt(r.lower.alt) + " and " + fmtAlt(r.upper.alt) + grid;
    // Crossing time, when the rings carry it: linear in altitude like the ring itself.
    var tn = null;
    if (num(r.lower.t_nominal) !== null && num(r.upper.t_nominal) !== null) {
      tn = r.lower === r.upper ? r.lower.t_nominal : r.lower.t_nominal + r.t * (r.upper.t_nominal - r.lower.t_nominal);
    }
    info.textContent = "Ring area " + fmtArea(area) + ", radius ≈ " + fmtDistance(equivalentRadius(area)) + ", " +
      between + "." + (tn !== null ? " Nominal crossing " + fmtT(tn) + "." : "");
    layer.setTooltipContent("<b>" + fmtAlt(alt) + "</b> (interpolated)<br>area " + fmtArea(area) +
      (tn !== null ? "<br>nominal crossing " + fmtT(tn) : ""));
    state.timings.slider.push(performance.now() - t0);
    if (state.timings.slider.length > 1000) state.timings.slider.shift();
  }
  slider.oninput = update;
  update();
}

/**
 * The level grid's spacing in words and, when the levels are evenly spaced, the spacing itself (the
 * slider's step, so every position is a level): "500 m apart", or "437-500 m apart".
 */
function spacingOf(levels) {
  var gaps = [];
  for (var i = 1; i < levels.length; i++) gaps.push(levels[i].alt - levels[i - 1].alt);
  var lo = Math.min.apply(null, gaps), hi = Math.max.apply(null, gaps);
  var even = hi - lo <= 1e-6 * hi;
  return { step: even ? hi : null, text: (even || fmtInt(lo) === fmtInt(hi) ? fmtInt(hi) : fmtInt(lo) + "–" + fmtInt(hi)) + " m apart" };
}

/** Index of the level nearest `alt` (levels ascending), by bisection; a tie goes to the lower one. */
function nearestLevel(levels, alt) {
  var lo = 0, hi = levels.length - 1;
  while (hi - lo > 1) {
    var mid = (lo + hi) >> 1;
    if (levels[mid].alt <= alt) lo = mid; else hi = mid;
  }
  return Math.abs(levels[hi].alt - alt) < Math.abs(alt - levels[lo].alt) ? hi : lo;
}

/** The nominal crossing time at `alt`, linear between the drawn rings either side (they carry it; the levels do not). */
function crossingAt(res, alt) {
  var rings = res.rings.filter(function (r) { return num(r.t_nominal) !== null; })
    .sort(function (a, b) { return a.alt - b.alt; });
  if (!rings.length || alt < rings[0].alt || alt > rings[rings.length - 1].alt) return null;
  for (var i = 0; i < rings.length; i++) {
    if (rings[i].alt === alt) return rings[i].t_nominal;
    if (rings[i].alt > alt) {
      var a = rings[i - 1], b = rings[i], t = (alt - a.alt) / (b.alt - a.alt);
      return a.t_nominal + t * (b.t_nominal - a.t_nominal);
    }
  }
  return null;
}

/**
 * One level's outline as Leaflet draws it at the map's current view, the steps of layer.setLatLngs()
 * (Leaflet 1.9: Polyline._setLatLngs, _project, Polygon._clipPoints with noClip, _simplifyPoints,
 * SVG pointsToPath) run once and kept, so that showing the level again at this view only swaps them
 * in: no projection, no new Points, no path string, nothing for the garbage collector.
 */
function LevelPath(latlngs) {
  this.latlngs = latlngs;  // [[exterior, hole, ...], ...] of LatLngs
  this.converted = null;   // the layer's _latlngs and _bounds for them (as _setLatLngs makes them)
  this.bounds = null;
  this.zoom = null;        // the view it was projected at: zoom and pixel origin
  this.ox = null;
  this.oy = null;
}

/** Leaflet's _setLatLngs for these LatLngs, on `layer` (kept: a LatLng outline does not depend on the view). */
LevelPath.prototype.convert = function (layer) {
  if (!this.converted) {
    layer._setLatLngs(this.latlngs);
    this.converted = layer._latlngs;
    this.bounds = layer._bounds;
  }
};

LevelPath.prototype.current = function (map) {
  var o = map.getPixelOrigin();
  return this.zoom === map.getZoom() && this.ox === o.x && this.oy === o.y;
};

/** Project at the map's current view: Polyline._project (rings and pixel bounds), then the simplified rings and their path. */
LevelPath.prototype.project = function (layer) {
  var map = layer._map, raw = [], px = L.bounds([]), tol = layer.options.smoothFactor;
  this.converted.forEach(function (poly) {
    poly.forEach(function (ring) {
      var pts = new Array(ring.length);
      for (var i = 0; i < ring.length; i++) { pts[i] = map.latLngToLayerPoint(ring[i]); px.extend(pts[i]); }
      raw.push(pts);
    });
  });
  this.raw = raw;
  if (this.bounds.isValid() && px.isValid()) {
    var w = layer._clickTolerance();
    this.rawPx = px;
    this.px = L.bounds(px.min.subtract([w, w]), px.max.add([w, w]));
  } else {
    this.rawPx = this.px = null;  // Leaflet keeps the layer's previous ones; nothing is drawn either way
  }
  this.simple = raw.map(function (pts) { return L.LineUtil.simplify(pts, tol); });
  this.path = L.SVG.pointsToPath(this.simple, true);
  var o = map.getPixelOrigin();
  this.zoom = map.getZoom();
  this.ox = o.x;
  this.oy = o.y;
};

/**
 * Show this level on `layer`, leaving the layer as setLatLngs() would: its LatLngs and bounds, and
 * on the map its projected rings, pixel bounds, parts and SVG path, so that Leaflet's own redraws
 * (a pan's, a zoom's) carry on from them. The rings are the layer's own copies of the outer arrays:
 * Leaflet's _simplifyPoints replaces their elements in place.
 */
LevelPath.prototype.showOn = function (layer) {
  this.convert(layer);
  layer._latlngs = this.converted;
  layer._bounds = this.bounds;
  var map = layer._map;
  if (!map || !layer._path) return;  // off the map (its toggle): Leaflet projects it when it is added again
  if (!this.current(map)) this.project(layer);
  if (this.px) {
    layer._rawPxBounds = this.rawPx;
    layer._pxBounds = this.px;
  }
  // Polygon._clipPoints, noClip: the rings when the outline's pixel bounds meet the renderer's
  // (padded by the stroke weight), else nothing ("M0 0").
  var b = layer._renderer._bounds, w = layer.options.weight, px = layer._pxBounds;
  if (px && b && px.min.x <= b.max.x + w && px.max.x >= b.min.x - w && px.min.y <= b.max.y + w && px.max.y >= b.min.y - w) {
    layer._rings = layer._parts = this.simple.slice();
    layer._path.setAttribute("d", this.path);
  } else {
    layer._rings = this.raw.slice();
    layer._parts = [];
    layer._path.setAttribute("d", "M0 0");
  }
};

/** `node`'s text, written only when it changes (the page's own last write is `last`); returns the text. */
function writeText(node, text, last) {
  if (text !== last) node.textContent = text;
  return text;
}

/**
 * The faces method's path: the slider shows the engine's region at the level nearest its value.
 * Every level's Leaflet LatLngs (as a MultiPolygon, [[exterior, hole, ...], ...], whatever the
 * feature's type, so the layer's nesting never changes), its texts and its crossing time are made
 * once here; its projected outline and SVG path once per view (LevelPath), just after the result
 * is drawn and again after a zoom, or at the first step that needs it. A step then swaps the
 * level's outline into the one layer and writes the texts that changed: it allocates next to
 * nothing, so it neither brings on a garbage collection nor pays for one.
 */
function setUpLevelSlider(res, levels) {
  var slider = $("altitude-slider"), info = $("slider-info"), toggle = $("toggle-slider"), value = $("altitude-value");
  slider.disabled = false;
  toggle.disabled = false;
  value.textContent = "";
  var low = levels[0].alt, high = levels[levels.length - 1].alt, spacing = spacingOf(levels);
  slider.min = String(low);
  slider.max = String(high);
  // Evenly spaced levels: one slider position per level. Otherwise 200 positions, each showing the
  // level nearest it (the info text then says which).
  slider.step = String(spacing.step !== null ? spacing.step : (high - low) / 200);
  var middle = levels[nearestLevel(levels, (low + high) / 2)].alt;
  slider.value = String(spacing.step !== null ? middle : (low + high) / 2);
  var grid = "the engine's level grid, " + fmtInt(levels.length) + " levels " + spacing.text;
  var drawn = levels.map(function (lv) {
    var tn = crossingAt(res, lv.alt);
    var size = "Ring area " + fmtArea(lv.area) + ", radius ≈ " + fmtDistance(equivalentRadius(lv.area)) + " (equal area), " +
      fmtShape(lv.parts, lv.holes);
    var when = tn !== null ? " Nominal crossing " + fmtT(tn) + "." : "";
    var tail = (lv.computed ? " (a job altitude; " + grid + ")." : " (" + grid + ").") + when;
    return {
      level: lv,
      outline: new LevelPath(lv.polys.map(function (poly) { return poly.map(function (ring) { return ring.map(function (q) { return L.latLng(q[1], q[0]); }); }); })),
      value: fmtAlt(lv.alt),
      size: size,
      tail: tail,
      // The text on the level itself; between levels (uneven ones) it also says the slider's altitude.
      info: size + ", traced at " + fmtAlt(lv.alt) + tail,
      tooltip: "<b>" + fmtAlt(lv.alt) + "</b> (traced" + (lv.computed ? ", a job altitude" : "") + ")<br>area " + fmtArea(lv.area) +
        "<br>" + fmtShape(lv.parts, lv.holes) + (tn !== null ? "<br>nominal crossing " + fmtT(tn) : ""),
    };
  });
  var layer = L.polygon(drawn[0].outline.latlngs, {
    color: PALETTES.accents.slider, weight: 3, fill: false, dashArray: "8 5", className: "tube-slider-ring", noClip: true,
  });
  layer.bindTooltip("", { sticky: true });
  res.slider = layer;
  res.entries.push({ layer: layer, group: "slider", alt: null });
  layer.addTo(state.map);
  var shown = -1, lastValue = "", lastInfo = "";

  // Project every level not yet projected at this view: once the result is on the screen (a task
  // after its first frame: 17 levels of a few hundred vertices take a few ms) and again after every
  // zoom or view reset (a pan keeps the projection). A step that comes first projects its own level.
  var pending = false;
  function warm() {
    pending = false;
    if (res.cancelled || !layer._map) return;
    for (var k = 0; k < drawn.length; k++) {
      var o = drawn[k].outline;
      if (o.current(state.map)) continue;
      var keep = [layer._latlngs, layer._bounds];
      o.convert(layer);
      o.project(layer);
      layer._latlngs = keep[0];  // convert() may have run _setLatLngs: the layer keeps its own level
      layer._bounds = keep[1];
    }
  }
  function schedule() {
    if (pending) return;
    pending = true;
    requestAnimationFrame(function () { setTimeout(warm, 0); });
  }
  // While the layer is on the map (its toggle, a new result removes it): back on it, the view may
  // have changed meanwhile.
  state.map.on("zoomend viewreset", schedule);
  layer.on("add", function () { state.map.on("zoomend viewreset", schedule); schedule(); });
  layer.on("remove", function () { state.map.off("zoomend viewreset", schedule); });

  function update() {
    var t0 = performance.now();
    var alt = Number(slider.value), k = nearestLevel(levels, alt), d = drawn[k], lv = d.level;
    if (k !== shown) {  // a position that picks the level already drawn redraws nothing but the text
      d.outline.showOn(layer);
      layer.setTooltipContent(d.tooltip);
      shown = k;
    }
    lastValue = writeText(value, d.value, lastValue);
    // On a level (to within rounding: a step of 437.5 m, say): its altitude; else which level it shows.
    var onLevel = Math.abs(lv.alt - alt) < 0.5;
    lastInfo = writeText(info, onLevel ? d.info : d.size + ", the level nearest " + fmtAlt(alt) + ", traced at " + d.value + d.tail, lastInfo);
    state.timings.slider.push(performance.now() - t0);
    if (state.timings.slider.length > 1000) state.timings.slider.shift();
  }
  slider.oninput = update;
  update();
  schedule();
}
