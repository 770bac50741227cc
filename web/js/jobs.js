/* The job list (status, progress, cost, elapsed time, ETA, Cancel), polling, and opening a job. */

import { stopFollowing } from "./track.js";
import { state, say } from "./state.js";
import { API, apiKey, jobIdOf, reason, request } from "./api.js";
import { showResult } from "./layers.js";
import { isPhone, setPanelFolded } from "./controls.js";
import { $, el, fmtDuration, fmtInt, fmtT, num } from "./util.js";
import { provenanceLine } from "./profile.js";

var POLL_ACTIVE_MS = 1500;   // while a job runs, so the progress bar moves
var POLL_IDLE_MS = 10000;    // otherwise, to notice jobs submitted elsewhere (CLI, other tabs)
// The job we wait for is asked for by id this often: its first ring must be on screen within 1 s
// of the result being ready (the status is a cached read on the server, cheap to ask).
var POLL_PENDING_MS = 250;

function jobItem(id) {
  var li = state.jobItems.get(id);
  if (li) return li;
  var open = el("button", { type: "button", text: "Open", className: "job-open" });
  open.onclick = function () { openJob(id); };
  var cancel = el("button", { type: "button", text: "Cancel", className: "job-cancel", title: "cancel this job (needs the API key)" });
  cancel.onclick = function () { cancelJob(id); };
  li = el("li", { "data-job-id": id }, [
    el("div", { className: "job-head" }, [
      el("span", { className: "job-id", text: id.slice(0, 8), title: id }),
      el("span", { className: "job-kind" }),
      el("span", { className: "status" }),
      open, cancel,
    ]),
    el("div", { className: "bar" }, [el("div")]),
    el("div", { className: "job-stage" }),
    el("div", { className: "job-cost" }),
    el("div", { className: "job-error" }),
  ]);
  state.jobItems.set(id, li);
  return li;
}

/** Seconds the job has run (or waited), counted on from the last poll so the figure ticks. */
function elapsed(job, id) {
  var t = job.timings || {}, since = (performance.now() - (state.polledAt.get(id) || performance.now())) / 1000;
  var active = job.status === "running" || job.status === "queued";
  if (num(t.run_s) !== null) return { label: job.status === "running" ? "running" : "ran", s: t.run_s + (active ? since : 0) };
  if (num(t.queued_s) !== null) return { label: "queued", s: t.queued_s + (active ? since : 0) };
  return null;
}

/** "1,234 / 20,000 simulations · running 1 min 05 s · ETA 40 s": what the job costs and how long. */
function costLine(job, id) {
  var parts = [];
  var used = num(job.simulations_used), budget = num(job.budget);
  if (used !== null || budget !== null) {
    parts.push((used !== null ? fmtInt(used) : "?") + " / " + (budget !== null ? fmtInt(budget) : "no cap") + " simulations");
  }
  var e = elapsed(job, id);
  if (e) parts.push(e.label + " " + fmtDuration(e.s));
  if (job.status === "running" || job.status === "queued") {
    var eta = num(job.eta_s);
    if (eta !== null) {
      var since = (performance.now() - (state.polledAt.get(id) || performance.now())) / 1000;
      parts.push("ETA " + fmtDuration(Math.max(0, eta - since)));
    }
  }
  return parts.join(" · ");
}

export function renderJobs() {
  var list = $("job-list");
  var jobs = Array.from(state.jobs.values());
  // Newest first (the server lists that way; jobs we just submitted must slot in too).
  function created(job) { return String((job.timings && job.timings.created_at) || job.created_at || ""); }
  jobs.sort(function (a, b) { return created(b).localeCompare(created(a)); });
  jobs.forEach(function (job, index) {
    var id = jobIdOf(job), li = jobItem(id);
    var progress = Math.max(0, Math.min(1, Number(job.progress) || 0));
    if (job.status === "succeeded") progress = 1;
    li.querySelector(".job-kind").textContent = job.kind || "";
    var status = li.querySelector(".status");
    status.textContent = job.status || "?";
    status.className = "status " + (job.status || "");
    li.querySelector(".bar > div").style.width = (100 * progress).toFixed(1) + "%";
    li.setAttribute("data-progress", progress.toFixed(3));
    li.setAttribute("data-status", job.status || "");
    li.querySelector(".bar").title = (100 * progress).toFixed(0) + " %";
    var active = job.status === "running" || job.status === "queued";
    li.querySelector(".job-stage").textContent = active
      ? (100 * progress).toFixed(0) + " %" + (job.stage ? " · " + job.stage : "") : (job.stage || "");
    li.querySelector(".job-cost").textContent = costLine(job, id);
    li.querySelector(".job-cancel").hidden = !active;
    li.querySelector(".job-error").textContent = job.status === "failed" ? (job.error || "failed, no message")
      : (li.getAttribute("data-note") || "");
    li.classList.toggle("current", id === state.currentId);
    if (list.children[index] !== li) list.insertBefore(li, list.children[index] || null);
  });
  $("jobs-status").textContent = jobs.length ? "" : "No jobs yet.";
}

function remember(job) {
  var id = jobIdOf(job);
  state.jobs.set(id, job);
  state.polledAt.set(id, performance.now());
  return id;
}

async function cancelJob(id) {
  var li = jobItem(id);
  if (!apiKey()) {
    li.setAttribute("data-note", "Enter the API key (below) to cancel.");
    renderJobs();
    return;
  }
  var res = await request("DELETE", API + "/jobs/" + encodeURIComponent(id));
  if (res.ok && res.data) {
    remember(res.data);
    li.setAttribute("data-note", "");
    if (state.pendingOpen === id) state.pendingOpen = null;
  } else {
    li.setAttribute("data-note", "Cancel refused: " + reason(res));
  }
  renderJobs();
}

function anyActive() {
  return Array.from(state.jobs.values()).some(function (j) { return j.status === "queued" || j.status === "running"; });
}

async function refreshJobs() {
  var res = await request("GET", API + "/jobs");
  if (!res.ok) {
    $("jobs-status").textContent = "Cannot list jobs: " + reason(res);
    return;
  }
  var d = res.data;
  var list = Array.isArray(d) ? d : (d && (d.items || d.jobs || d.data || d.results)) || [];
  list.forEach(function (job) { if (job && (job.id !== undefined || job.job_id !== undefined)) remember(job); });
  renderJobs();
}

/**
 * Poll the list, and the job we are waiting for by id (it may be off the list's first page).
 * Only one poll runs at a time; a call during a poll asks for another one right after it.
 */
export async function poll() {
  clearTimeout(state.pollTimer);
  if (state.polling) { state.pollAgain = true; return; }
  state.polling = true;
  try {
    await pollOnce();
  } finally {
    state.polling = false;
  }
  var again = state.pollAgain;
  state.pollAgain = false;
  var wait = again ? 0 : state.pendingOpen ? POLL_PENDING_MS : anyActive() ? POLL_ACTIVE_MS : POLL_IDLE_MS;
  state.pollTimer = setTimeout(poll, wait);
}

var lastListAt = -Infinity;

async function pollOnce() {
  // While waiting for one job, the whole list is refreshed at the usual pace only.
  if (!state.pendingOpen || performance.now() - lastListAt >= POLL_ACTIVE_MS) {
    lastListAt = performance.now();
    await refreshJobs();
  }
  if (state.pendingOpen) {
    var id = state.pendingOpen;
    var res = await request("GET", API + "/jobs/" + encodeURIComponent(id));
    if (res.ok && res.data) {
      remember(res.data);
      renderJobs();
      if (res.data.status !== "queued" && res.data.status !== "running" && state.pendingOpen === id) {
        state.pendingOpen = null;
        state.timings.resultSeen = performance.now();
        openJob(id, res.data);
      }
    } else if (res.status === 404) {
      state.pendingOpen = null;
      say("Job " + id + " has disappeared from the server.", "error");
    }
  }
}

export function waitFor(id) {
  state.pendingOpen = id;
  renderJobs();
  poll();
}

/** Open a job on the map, or say plainly why it cannot be shown (yet). */
export async function openJob(id, known) {
  stopFollowing();  // a job opened by hand ends following a track
  id = String(id).trim();
  if (!id) { say("Enter a job id to open.", "error"); return; }
  var job = known;
  if (!job) {
    var res = await request("GET", API + "/jobs/" + encodeURIComponent(id));
    if (res.status === 404) { say("There is no job with id " + id + ".", "error"); return; }
    if (!res.ok || !res.data) { say("Could not look up job " + id + ": " + reason(res), "error"); return; }
    job = res.data;
    remember(job);
    renderJobs();
  }
  var pct = Math.round(100 * (Number(job.progress) || 0));
  if (job.status === "queued" || job.status === "running") {
    say("Job " + id + " is still " + job.status + " (" + pct + " %" + (job.stage ? ", " + job.stage : "") +
      "). It will open here when it finishes.", "info");
    waitFor(id);
    return;
  }
  if (job.status === "failed") { say("Job " + id + " failed: " + (job.error || "no error message recorded") + ".", "error"); return; }
  if (job.status === "cancelled") { say("Job " + id + " was cancelled; it has no result.", "error"); return; }
  if (job.status !== "succeeded") { say("Job " + id + " is " + job.status + "; nothing to show.", "error"); return; }

  say("Loading the result of job " + id + "…", "info");
  var result = await request("GET", API + "/jobs/" + encodeURIComponent(id) + "/result");
  if (!result.ok) { say("Could not load the result of job " + id + ": " + reason(result), "error"); return; }
  if (!result.data || result.data.type !== "FeatureCollection") {
    say("Job " + id + " (" + (job.kind || "?") + ") has no map result to draw.", "error");
    return;
  }
  state.currentId = id;
  // On a phone the result is on the map: fold the panel sheet away so it does not cover the tube.
  if (isPhone()) setPanelFolded(true);
  var res = showResult(result.data, Object.assign({ id: id }, job));
  showResultPanel(id, job, result.data, res);
  renderJobs();
  history.replaceState(null, "", "#job=" + encodeURIComponent(id));
  var drawn = res.entries.length || res.kinds.size;
  var sensitivity = result.data.features && result.data.features.some(function (f) { return (f.properties || {}).kind === "sensitivity"; });
  if (sensitivity) say("Showing job " + id + ": Sobol indices in the panel (a sensitivity result has no map geometry).", "ok");
  else if (drawn) say("Showing job " + id + ".", "ok");
  else say("Job " + id + " finished, but its result has nothing to draw.", "info");
}

function showResultPanel(id, job, fc, res) {
  $("result-section").hidden = false;
  $("result-section").open = true;
  $("result-title").textContent = "· " + (job.kind || "job") + " " + id.slice(0, 8);
  var base = API + "/jobs/" + encodeURIComponent(id);
  [["download-geojson", "/result", ".geojson"], ["download-kml", "/result?format=kml", ".kml"],
   ["download-czml", "/result?format=czml", ".czml"], ["open-maphtml", "/map.html", "-map.html"]].forEach(function (d) {
    $(d[0]).href = base + d[1];
    $(d[0]).setAttribute("download", "job-" + id + d[2]);
  });
  $("result-summary").textContent = summaryOf(job, fc, res);
}

/** One line a team reads first: where and when it lands, or how big the ground ring is. */
function summaryOf(job, fc, res) {
  var parts = [];
  var ground = res.rings.filter(function (r) { return r.alt === res.ground; })[0];
  if (ground) parts.push("Ground ring (landing footprint) " + (ground.area / 1e6).toPrecision(3) + " km²");
  if (res.landing) {
    parts.push("nominal landing " + res.landing.lat.toFixed(5) + ", " + res.landing.lon.toFixed(5) +
      (res.landing.time_s !== null ? " at " + fmtT(res.landing.time_s) + " after deployment" : ""));
  }
  var sims = num(job.simulations_used);
  if (sims !== null) parts.push(fmtInt(sims) + (sims === 1 ? " simulation" : " simulations"));
  if (job.timings && num(job.timings.run_s) !== null) parts.push("ran " + fmtDuration(job.timings.run_s));
  var day = provenanceLine(fc);  // where the wind and the air came from, and the deployment time
  return parts.join("; ") + (parts.length ? "." : "") + (day ? " " + day + "." : "");
}

/** Tick elapsed times and ETAs between polls. */
export function startClock() {
  setInterval(function () {
    state.jobs.forEach(function (job, id) {
      if (job.status === "running" || job.status === "queued") {
        var li = state.jobItems.get(id);
        if (li) li.querySelector(".job-cost").textContent = costLine(job, id);
      }
    });
  }, 1000);
}
