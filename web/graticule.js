/* A light longitude/latitude grid for Leaflet, so the map stays readable with no basemap (offline).
 *
 * Shared by the live page (web/index.html) and the standalone export (app/mapexport.py inlines this
 * file), so both look the same. Plain script, no module: it defines window.TubesGraticule.
 */
(function () {
  "use strict";

  // Grid steps in degrees, coarse to fine; we pick the first one giving at most ~8 lines across.
  var STEPS = [10, 5, 2, 1, 0.5, 0.2, 0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001];

  function pickStep(spanDeg) {
    for (var i = 0; i < STEPS.length; i++) {
      if (spanDeg / STEPS[i] >= 3) return STEPS[i];
    }
    return STEPS[STEPS.length - 1];
  }

  function fmt(value, step, pos, neg) {
    var digits = Math.max(0, Math.ceil(-Math.log10(step)));
    return Math.abs(value).toFixed(digits) + "\u00b0" + (value >= 0 ? pos : neg);
  }

  // The labels' look travels with the script, so the standalone export needs no extra stylesheet.
  var CSS = ".graticule-label{color:#4a5560;font:11px/1.2 system-ui,sans-serif;white-space:nowrap;" +
    "text-shadow:0 0 2px #fff,0 0 2px #fff;pointer-events:none}" +
    ".graticule-label-lat{transform:translate(4px,-14px)}.graticule-label-lon{transform:translate(4px,4px)}";

  function injectCss() {
    if (document.getElementById("tubes-graticule-css")) return;
    var style = document.createElement("style");
    style.id = "tubes-graticule-css";
    style.textContent = CSS;
    document.head.appendChild(style);
  }

  /** Attach a graticule to `map`; returns the layer group (add/remove it like any layer). */
  function attach(map, L) {
    injectCss();
    var group = L.layerGroup();
    var lineStyle = { color: "#7a8794", weight: 0.6, opacity: 0.7, interactive: false, className: "graticule-line" };

    function redraw() {
      group.clearLayers();
      var b = map.getBounds();
      var south = Math.max(-85, b.getSouth()), north = Math.min(85, b.getNorth());
      var west = b.getWest(), east = b.getEast();
      var step = pickStep(Math.min(north - south, east - west));
      var lat, lon;
      for (lat = Math.ceil(south / step) * step; lat <= north; lat += step) {
        group.addLayer(L.polyline([[lat, west], [lat, east]], lineStyle));
        group.addLayer(L.marker([lat, west], {
          interactive: false, keyboard: false,
          icon: L.divIcon({ className: "graticule-label graticule-label-lat", html: fmt(lat, step, "N", "S"), iconSize: null }),
        }));
      }
      for (lon = Math.ceil(west / step) * step; lon <= east; lon += step) {
        group.addLayer(L.polyline([[south, lon], [north, lon]], lineStyle));
        group.addLayer(L.marker([north, lon], {
          interactive: false, keyboard: false,
          icon: L.divIcon({ className: "graticule-label graticule-label-lon", html: fmt(lon, step, "E", "W"), iconSize: null }),
        }));
      }
    }

    map.on("moveend zoomend resize", function () { if (map.hasLayer(group)) redraw(); });
    group.on("add", redraw);
    group.addTo(map);
    return group;
  }

  window.TubesGraticule = { attach: attach, pickStep: pickStep };
})();
