/* The browser map: submit jobs, watch them run, and read their results off the map.
 *
 * ES modules, no build step, no framework; talks only to the API it was served by:
 *   GET  /api/v1/config              basemap tile URL ("" = none)
 *   GET  /api/v1/cases/ce5           the default spec, to fill the form
 *   POST /api/v1/jobs/estimate       the cost of the form's job before Submit (hidden if absent)
 *   POST /api/v1/jobs                submit {"kind": ..., "spec": {...case, "job": {...}}}
 *   GET  /api/v1/jobs[/{id}]         job list / one job (status, progress 0..1, stage, eta_s)
 *   DELETE /api/v1/jobs/{id}         cancel
 *   GET  /api/v1/jobs/{id}/result    GeoJSON FeatureCollection ([lon, lat]); ?format=kml|czml
 *   POST /api/v1/winds/import        the day's sounding or forecast file -> wind + atmosphere + provenance
 * Modules: form (the job form and its problems), profile (the day's sounding and its chart), jobs (list, polling, opening), layers (drawing a
 * result), slider, sensitivity (charts), controls (cursor, copy, measure, north, scales, legend),
 * basemap (tiles or the offline world), palette (shared with the Python exports).
 */

import { state, say } from "./state.js";
import { API, reason, request } from "./api.js";
import { setUpBasemap } from "./basemap.js";
import {
  addClickToCopy, addCursorReadout, addMeasureTool, addNorthArrow, addScaleBars, setPanelFolded,
} from "./controls.js";
import { loadCase, scheduleEstimate, setKindLabel, submitForm } from "./form.js";
import { setUpDayInputs } from "./dayinputs.js";
import { followTrack } from "./track.js";
import { openJob, poll, renderJobs, startClock, waitFor } from "./jobs.js";
import { interpolateRing, ringArea, distanceBearing } from "./geo.js";
import { showResult } from "./layers.js";
import { setUpSounding } from "./profile.js";
import { $ } from "./util.js";

function setUpMap() {
  // Quarter zoom steps, so a tube fills the view instead of a power-of-two fraction of it.
  var map = L.map("map", { zoomControl: true, worldCopyJump: true, zoomSnap: 0.25 }).setView([42.05, 111.4], 9);
  state.map = map;
  state.basemap = setUpBasemap(map);
  addScaleBars(map, 140);
  window.TubesGraticule.attach(map, L);
  addNorthArrow(map);
  addMeasureTool(map);
  addCursorReadout(map);
  addClickToCopy(map);
  // Thousands of Monte Carlo dots go on one canvas in a pane under the rings, which stay SVG paths
  // (crisp, hoverable, easy to test); the pane lets pointer events through to them.
  map.createPane("cloud");
  map.getPane("cloud").style.zIndex = 350;
  map.getPane("cloud").style.pointerEvents = "none";
  state.cloudRenderer = L.canvas({ padding: 0.2, pane: "cloud" });
}

/** Save a result file with the key attached, saying plainly when the server refuses. */
async function download(event) {
  event.preventDefault();
  var link = event.currentTarget, name = link.getAttribute("download") || "result";
  var headers = {}, key = $("api-key").value.trim();
  if (key) headers["Authorization"] = "Bearer " + key;
  var response;
  try {
    response = await fetch(link.href, { headers: headers });
  } catch (err) {
    say("Could not download " + name + ": the server did not answer (" + err + ").", "error");
    return;
  }
  if (!response.ok) {
    var text = await response.text(), data = null;
    try { data = JSON.parse(text); } catch (_) { data = null; }
    say("Could not download " + name + ": " + reason({ status: response.status, data: data, text: text }), "error");
    return;
  }
  var url = URL.createObjectURL(await response.blob());
  var a = document.createElement("a");
  a.href = url;
  a.download = name;
  document.body.appendChild(a);
  a.click();
  a.remove();
  setTimeout(function () { URL.revokeObjectURL(url); }, 10000);
}

function setContrast(on) {
  state.contrast = on;
  document.body.classList.toggle("contrast", on);
  try { localStorage.setItem("tubes-contrast", on ? "1" : ""); } catch (_) { /* private mode */ }
  if (state.shown) showResult(state.shown.fc, state.shown.job);
}

function setUpPanelFold() {
  // On a phone the panel is a sheet over the map's lower half; this folds it away and back.
  $("panel-toggle").onclick = function () { setPanelFolded(!document.body.classList.contains("panel-folded")); };
}

async function start() {
  var cfg = await request("GET", API + "/config");
  if (cfg.ok && cfg.data) state.config = cfg.data;
  else say("Could not read the map settings (" + reason(cfg) + "); showing no basemap.", "error");
  setUpMap();
  setUpPanelFold();
  setUpDayInputs();

  try { $("api-key").value = sessionStorage.getItem("tubes-api-key") || ""; } catch (_) { /* private mode */ }
  var contrast = false;
  try { contrast = localStorage.getItem("tubes-contrast") === "1"; } catch (_) { /* private mode */ }
  $("toggle-contrast").checked = contrast;
  if (contrast) setContrast(true);
  $("toggle-contrast").onchange = function () { setContrast($("toggle-contrast").checked); };
  $("load-case").onclick = function () { loadCase().then(function (ok) { if (ok) say("CE-5 case loaded.", "ok"); }); };
  $("job-form").onsubmit = async function (event) {
    event.preventDefault();
    var id = await submitForm(loadCase);
    if (id) { renderJobs(); waitFor(id); }
  };
  $("job-form").addEventListener("input", scheduleEstimate);
  $("job-form").addEventListener("change", scheduleEstimate);
  $("job-kind").addEventListener("change", setKindLabel);
  setUpSounding();
  setKindLabel();
  $("open-form").onsubmit = function (e) { e.preventDefault(); openJob($("open-id").value); };
  $("follow-button").onclick = function () { followTrack($("open-id").value); };
  $("refresh-jobs").onclick = function () { poll(); };
  ["download-geojson", "download-kml", "download-czml", "open-maphtml"].forEach(function (id) { $(id).onclick = download; });
  startClock();

  var hash = /^#job=(.+)$/.exec(location.hash), trackHash = /^#track=(.+)$/.exec(location.hash);
  await Promise.all([loadCase(), poll()]);
  if (hash) openJob(decodeURIComponent(hash[1]));
  else if (trackHash) followTrack(decodeURIComponent(trackHash[1]));
  document.body.setAttribute("data-ready", "1");  // lets tests (and people) know start-up is done
}

// Exposed for the browser tests and the console; nothing else on the page uses it.
window.TubesApp = {
  state: state, interpolateRing: interpolateRing, ringArea: ringArea, distanceBearing: distanceBearing,
  openJob: openJob, showResult: showResult, renderJobs: renderJobs,
};
start();
