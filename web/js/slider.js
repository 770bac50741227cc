/* The altitude slider: the ring at any altitude between the computed ones, redrawn on every step.
 *
 * Valid while every ring shares one angular grid (the engine's contract today); the tube helper may
 * later give the result a fine altitude grid of rings, which this blends the same way, only closer.
 */

import { state } from "./state.js";
import { PALETTES } from "./palette.js";
import { interpolateRing, ringArea, toLatLngs, equivalentRadius } from "./geo.js";
import { $, fmtAlt, fmtArea, fmtDistance, fmtT, num } from "./util.js";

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

  var layer = L.polygon([[0, 0]], {
    color: PALETTES.accents.slider, weight: 3, fill: false, dashArray: "8 5", className: "tube-slider-ring",
  });
  layer.bindTooltip("", { sticky: true });
  res.slider = layer;
  res.entries.push({ layer: layer, group: "slider", alt: null });
  layer.addTo(state.map);

  function update() {
    var t0 = performance.now();
    var alt = Number(slider.value);
    var r = interpolateRing(rings, alt);
    layer.setLatLngs(toLatLngs(r.coords));
    var area = ringArea(r.coords);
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
