/* The background: the configured tile layer when its tiles load, else a vendored world layer.
 *
 * Offline (or behind a firewall) tiles never arrive. The page then must not keep asking for them,
 * nor credit a provider whose tiles are not on screen: one tile is probed first (and again each
 * minute while it fails), the layer is added only when it loads, the attribution on the first tile
 * shown, and a layer whose first tiles all fail is removed again. Under it, in a
 * pane below the tiles, lies Natural Earth's 1:50m countries (public domain, world-atlas package,
 * decoded by topojson-client), so coasts and borders show either way.
 */

import { state } from "./state.js";

var WORLD_URL = "/web/vendor/world-atlas/countries-50m.json";
var GIVE_UP_AFTER_ERRORS = 6;
var RETRY_MS = 60000;

export function setUpBasemap(map) {
  map.createPane("world");
  map.getPane("world").style.zIndex = 150;  // under the tile pane (200): tiles cover it when they load
  map.getPane("world").style.pointerEvents = "none";
  var world = addWorld(map);
  var url = state.config.tile_url;
  var status = { tiles: url ? "probing" : "none", loaded: 0, failed: 0, probes: 0, world: world };
  if (!url) return status;
  // One tile first: offline, that is the only request that fails, instead of a screenful of them.
  probe(map, url, status);
  return status;
}

function probeUrl(map, url) {
  var z = Math.max(0, Math.round(map.getZoom()));
  var p = map.project(map.getCenter(), z).divideBy(256).floor();
  return L.Util.template(url, { s: "a", z: z, x: p.x, y: p.y, r: "" });
}

function probe(map, url, status) {
  var img = new Image();
  status.probes += 1;
  img.onload = function () { addTiles(map, url, status); };
  img.onerror = function () {
    status.tiles = "unavailable";
    document.body.setAttribute("data-basemap", "offline");
    // Try again now and then: the network may come back while the page stays open.
    setTimeout(function () { if (status.tiles === "unavailable") probe(map, url, status); }, RETRY_MS);
  };
  img.src = probeUrl(map, url);
}

function addTiles(map, url, status) {
  var attribution = state.config.tile_attribution || "";
  var tiles = L.tileLayer(url, { maxZoom: 19, attribution: "" });
  status.tiles = "loading";
  document.body.removeAttribute("data-basemap");
  tiles.on("tileload", function () {
    status.loaded += 1;
    if (status.loaded === 1) {
      status.tiles = "ok";
      if (attribution) map.attributionControl.addAttribution(attribution);
    }
  });
  tiles.on("tileerror", function () {
    status.failed += 1;
    if (status.loaded === 0 && status.failed >= GIVE_UP_AFTER_ERRORS && map.hasLayer(tiles)) {
      status.tiles = "unavailable";
      map.removeLayer(tiles);
      document.body.setAttribute("data-basemap", "offline");
    }
  });
  tiles.addTo(map);
}

function addWorld(map) {
  var info = { loaded: false };
  fetch(WORLD_URL).then(function (r) { return r.ok ? r.json() : Promise.reject(new Error("HTTP " + r.status)); })
    .then(function (topo) {
      var land = topojson.feature(topo, topo.objects.countries);
      var borders = topojson.mesh(topo, topo.objects.countries, function (a, b) { return a !== b; });
      var renderer = L.canvas({ pane: "world", padding: 0.3 });
      L.geoJSON(land, {
        pane: "world", renderer: renderer, interactive: false,
        style: { stroke: false, fillColor: "#f4f1e8", fillOpacity: 1 },
      }).addTo(map);
      L.geoJSON(borders, {
        pane: "world", renderer: renderer, interactive: false,
        style: { color: "#9a8f7a", weight: 1, opacity: 0.9, dashArray: "5 3" },
      }).addTo(map);
      map.attributionControl.addAttribution("Natural Earth (public domain)");
      info.loaded = true;
      document.body.setAttribute("data-world", "1");
    })
    .catch(function (err) { console.warn("world layer not loaded: " + err); });
  return info;
}
