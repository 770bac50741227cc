/* The altitude slider: the ring at any altitude between the computed ones, redrawn on every step.
 *
 * Valid while every ring shares one angular grid (the engine's contract today); the tube helper may
 * later give the result a fine altitude grid of rings, which this blends the same way, only closer.
 */

import { state } from "./state.js";
import { PALETTES } from "./palette.js";
import { ringAreaFlat, equivalentRadius } from "./geo.js";
import { $, fmtAlt, fmtArea, fmtDistance, fmtT, num } from "./util.js";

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
  if (grid.length) {
    res.rings.forEach(function (r) { if (r.coords.length === grid[0].coords.length) byAlt.set(r.alt, r); });
  } else {
    res.rings.forEach(function (r) { byAlt.set(r.alt, r); });
  }
  return Array.from(byAlt.values()).sort(function (a, b) { return a.alt - b.alt; });
}

export function setUpSlider(res) {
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
  // view (a few hundred vertices; clipping would copy them four times a step). Chromium's sampling
  // heap profiler, 360 vertices: 130 kB a step before, 39 kB now, nearly all of it Leaflet's own
  // projection (a new Point per vertex) and path string; the collections it causes came every ~200
  // steps and now every ~400-1000 (bench/web_map.py --trace lists them).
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
    layer.setLatLngs(latlngs);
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
