/* Following a track live (issue 14 point 2): the states seen so far, the latest tube, and the
 * earlier tubes faded under it.
 *
 * The page reads GET /api/v1/tracks/{id} every TRACK_POLL_MS while it follows (the track document is
 * small: states, one line per re-prediction). When a newer re-prediction has succeeded its result is
 * drawn with the track so far added as `kind: "track"` / `kind: "state"` features (layers.js draws
 * those as "tracked states"), and the rings of the tube it replaces stay on the map as faded outlines,
 * so the team sees the tube shrink as the capsule comes down.
 */

import { state, say } from "./state.js";
import { API, reason, request } from "./api.js";
import { showResult } from "./layers.js";
import { isPhone, setPanelFolded } from "./controls.js";
import { openRing, toLatLngs } from "./geo.js";
import { $, fmtAlt } from "./util.js";

var TRACK_POLL_MS = 1500;
var follow = null;  // {id, timer, shownJob, faded: L.layerGroup, fadedJobs: [id]}

function trackFeatures(states) {
  var pts = states.filter(function (s) { return isFinite(s.longitude_deg) && isFinite(s.latitude_deg); });
  var feats = pts.map(function (s, i) {
    return {
      type: "Feature",
      geometry: { type: "Point", coordinates: [s.longitude_deg, s.latitude_deg, s.altitude_m] },
      properties: { kind: "state", altitude_m: s.altitude_m, time_s: s.time_s, index: i },
    };
  });
  if (pts.length > 1) {
    feats.push({
      type: "Feature",
      geometry: { type: "LineString", coordinates: pts.map(function (s) { return [s.longitude_deg, s.latitude_deg, s.altitude_m]; }) },
      properties: { kind: "track" },
    });
  }
  return feats;
}

/** The rings of a result as faded outlines (an earlier re-prediction). */
function fade(fc) {
  (fc.features || []).forEach(function (f) {
    var p = f.properties || {}, g = f.geometry || {};
    if (p.kind !== "ring" || (g.type !== "Polygon" && g.type !== "MultiPolygon")) return;
    var polys = g.type === "Polygon" ? [g.coordinates] : g.coordinates;
    var latlngs = polys.map(function (poly) { return poly.map(function (r) { return toLatLngs(openRing(r)); }); });
    follow.faded.addLayer(L.polygon(g.type === "Polygon" ? latlngs[0] : latlngs, {
      color: "#7d8a96", weight: 1, opacity: 0.55, fill: false, dashArray: "3 3", interactive: false, className: "tube-faded",
    }));
  });
}

async function refresh() {
  if (!follow) return;
  var id = follow.id;
  var res = await request("GET", API + "/tracks/" + encodeURIComponent(id));
  if (!follow || follow.id !== id) return;
  if (res.status === 404) { say("There is no track with id " + id + ".", "error"); stopFollowing(); return; }
  if (!res.ok || !res.data) { say("Could not read track " + id + ": " + reason(res), "error"); schedule(); return; }
  var doc = res.data, states = doc.states || [];
  var latest = doc.latest_tube, running = (doc.jobs || []).filter(function (j) { return j.status === "queued" || j.status === "running"; });
  $("track-status").textContent = states.length + " state" + (states.length === 1 ? "" : "s") +
    (states.length ? ", last at " + fmtAlt(states[states.length - 1].altitude_m) : "") +
    (running.length ? "; re-predicting" : "") + (latest ? "; tube of state " + (latest.state_index + 1) : "");
  if (latest && latest.id !== follow.shownJob) {
    var result = await request("GET", API + "/jobs/" + encodeURIComponent(latest.id) + "/result");
    if (!follow || follow.id !== id) return;
    if (result.ok && result.data && result.data.type === "FeatureCollection") {
      if (follow.shown) { fade(follow.shown); follow.fadedJobs.push(follow.shownJob); }
      var fc = { type: "FeatureCollection", features: (result.data.features || []).concat(trackFeatures(states)) };
      // On a phone the first tube of the track folds the panel sheet away (as opening a job does), so
      // it does not cover the tube; later tubes leave the sheet as the user has it.
      if (!follow.shownJob && isPhone()) setPanelFolded(true);
      showResult(fc, { id: latest.id, kind: "tube" });
      follow.shownJob = latest.id;
      follow.shown = result.data;
      state.currentId = latest.id;
      document.body.setAttribute("data-track-job", latest.id);
      say("Following track " + id + ": the tube from state " + (latest.state_index + 1) + " of " + states.length +
        (follow.fadedJobs.length ? ", " + follow.fadedJobs.length + " earlier tube" + (follow.fadedJobs.length > 1 ? "s" : "") + " faded" : "") + ".", "ok");
    }
  } else if (!latest) {
    say("Following track " + id + ": " + (states.length ? "waiting for the first re-prediction." : "no state yet."), "info");
  }
  schedule();
}

function schedule() {
  if (!follow) return;
  clearTimeout(follow.timer);
  follow.timer = setTimeout(refresh, TRACK_POLL_MS);
}

export function stopFollowing() {
  if (!follow) return;
  clearTimeout(follow.timer);
  state.map.removeLayer(follow.faded);
  follow = null;
  $("track-status").textContent = "";
  document.body.removeAttribute("data-track-job");
}

/** Follow a track: draw its latest tube now and whenever a newer one is ready. */
export function followTrack(id) {
  id = String(id || "").trim();
  if (!id) { say("Enter a track id to follow.", "error"); return; }
  stopFollowing();
  follow = { id: id, timer: null, shownJob: null, shown: null, faded: L.layerGroup().addTo(state.map), fadedJobs: [] };
  history.replaceState(null, "", "#track=" + encodeURIComponent(id));
  refresh();
}
