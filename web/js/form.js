/* The job form: filled from the case, read back into a spec, the cost estimate before Submit, and
 * every problem (the page's own checks or the server's 422) shown next to its field and at the button.
 */

import { state, say } from "./state.js";
import { API, apiKey, problemsOf, reason, request, jobIdOf } from "./api.js";
import { $, el, fmtDuration, fmtInt, parseList } from "./util.js";
import { applySounding, clearSounding } from "./profile.js";
import { dayFieldFor, readDayInputs } from "./dayinputs.js";

// The paper's five altitudes (section 5.1; app/engine/reach/settings.py PAPER_ALTITUDES_M): the
// default rings, down to the ground, which is the landing footprint a team needs first.
var PAPER_ALTITUDES_M = [9000, 7000, 5000, 3000, 1000];
var JOB_FIELDS = [
  ["budget", "job-budget", "Budget", 1], ["seed", "job-seed", "Seed", 0], ["n", "job-n", "Monte Carlo n", 1],
  ["population", "job-population", "Population", 4], ["generations", "job-generations", "Generations", 1],
];
// The deployment's place, state and time: [spec.deployment key, input id, label, min, max] (the spec's
// limits, app/spec/limits.py; the server checks them again and names the field).
var DEPLOYMENT_FIELDS = [
  ["latitude_deg", "dep-lat", "Latitude", -89, 89], ["longitude_deg", "dep-lon", "Longitude", -180, 180],
  ["altitude_m", "dep-alt", "Altitude", -500, 80000], ["speed_mps", "dep-speed", "Speed", 0, 1000],
  ["heading_deg", "dep-heading", "Heading", -360, 360], ["flight_path_angle_deg", "dep-fpa", "Flight-path angle", -90, 90],
];
// ISO 8601 with a zone: the server refuses a time without one (ambiguous by up to a day).
var UTC_PATTERN = /^\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}(:\d{2}(\.\d+)?)?(Z|[+-]\d{2}:?\d{2})$/i;
var KIND_LABELS = { tube: "tube", montecarlo: "Monte Carlo", sensitivity: "sensitivity", simulate: "simulate" };

/** The case's ring altitudes: the paper's that every descent in the box crosses, and the ground. */
export function defaultAltitudes(spec) {
  var top = Number((spec.deployment || {}).altitude_m), ground = Number(spec.ground_altitude_m);
  if (!isFinite(top) || !isFinite(ground) || top <= ground) return [];
  (spec.uncertainty || []).forEach(function (u) {
    if (u.name === "deployment_altitude_m" && isFinite(Number(u.half_width))) top -= Number(u.half_width);
  });
  var alts = PAPER_ALTITUDES_M.filter(function (h) { return h >= ground && h < top; });
  if (alts.indexOf(ground) < 0) alts.push(ground);
  return alts.sort(function (a, b) { return b - a; });
}

export function fillForm(spec) {
  var wind = spec.wind || {};
  $("wind-altitudes").value = (wind.altitudes_m || []).join(", ");
  $("wind-speed").value = (wind.speed_mps || []).join(", ");
  $("wind-direction").value = (wind.direction_from_deg || []).join(", ");
  var job = spec.job || {};
  var chosen = new Set(job.parameters || []);
  var tbody = $("uncertainty-table").querySelector("tbody");
  tbody.textContent = "";
  (spec.uncertainty || []).forEach(function (u, i) {
    var input = el("input", { type: "number", min: "0", step: "any", "data-index": String(i),
      "aria-label": u.name + " half width", id: "half-width-" + i });
    input.value = u.half_width;
    var opt = el("input", { type: "checkbox", "data-name": u.name, "aria-label": "vary " + u.name });
    opt.checked = chosen.has(u.name);
    tbody.appendChild(el("tr", {}, [
      el("td", { text: u.name + (u.unit ? " (" + u.unit + ")" : ""), title: u.distribution || "" }),
      el("td", {}, [input]),
      el("td", {}, [opt]),
    ]));
  });
  $("job-altitudes").value = (job.altitudes_m || defaultAltitudes(spec)).join(", ");
  // Job settings stay empty unless the case sets them: the server's defaults (its fast method) apply.
  JOB_FIELDS.forEach(function (f) { $(f[1]).value = job[f[0]] !== undefined ? job[f[0]] : ""; });
  $("job-method").value = job.method || "";
  $("job-tolerance").value = job.tolerance_m !== undefined ? job.tolerance_m : "";
  var dep = spec.deployment || {};
  DEPLOYMENT_FIELDS.forEach(function (f) { $(f[1]).value = dep[f[0]] !== undefined ? dep[f[0]] : ""; });
  $("dep-utc").value = dep.utc || "";
  clearSounding(true);
  $("case-name").textContent = spec.name || "";
  clearProblems();
}

export async function loadCase() {
  var res = await request("GET", API + "/cases/ce5");
  if (!res.ok || !res.data || typeof res.data !== "object") {
    say("Could not load the CE-5 case: " + reason(res), "error");
    return false;
  }
  state.spec = res.data;
  fillForm(state.spec);
  // Before any result is shown, look at where the case starts rather than at a fixed place.
  var dep = state.spec.deployment || {};
  if (!state.result && isFinite(dep.latitude_deg) && isFinite(dep.longitude_deg)) {
    state.map.setView([dep.latitude_deg, dep.longitude_deg], 10);
  }
  scheduleEstimate();
  return true;
}

// ---------------------------------------------------------------- problems next to their fields

export function clearProblems() {
  document.querySelectorAll("#job-form .invalid").forEach(function (n) {
    n.classList.remove("invalid");
    n.removeAttribute("aria-invalid");
  });
  document.querySelectorAll("#job-form .field-error").forEach(function (n) { n.remove(); });
  var box = $("submit-problems");
  box.hidden = true;
  box.textContent = "";
}

/** The form control a server location names, or null when the form has no such field. */
export function fieldFor(loc) {
  var l = loc.slice();
  if (l[0] === "kind") return $("job-kind");
  if (l[0] !== "spec") return null;
  var day = dayFieldFor(l);
  if (day) return day;
  if (l[1] === "wind") {
    return { altitudes_m: $("wind-altitudes"), speed_mps: $("wind-speed"), direction_from_deg: $("wind-direction") }[l[2]]
      || (l.length === 2 ? $("wind-speed") : null);
  }
  if (l[1] === "deployment") {
    if (l[2] === "utc") return $("dep-utc");
    var d = DEPLOYMENT_FIELDS.filter(function (x) { return x[0] === l[2]; })[0];
    return d ? $(d[1]) : null;
  }
  if (l[1] === "atmosphere") return $("sounding-file");
  if (l[1] === "uncertainty" && typeof l[2] === "number") {
    return document.querySelector("#uncertainty-table input[data-index='" + l[2] + "']");
  }
  if (l[1] === "job") {
    if (l[2] === "altitudes_m") return $("job-altitudes");
    if (l[2] === "parameters") return $("uncertainty-table");
    var f = JOB_FIELDS.filter(function (x) { return x[0] === l[2]; })[0];
    if (l[2] === "method") return $("job-method");
    if (l[2] === "tolerance_m") return $("job-tolerance");
    return f ? $(f[1]) : null;
  }
  return null;
}

function markField(input, text) {
  input.classList.add("invalid");
  input.setAttribute("aria-invalid", "true");
  var holder = input.closest("label, td, fieldset") || input.parentNode;
  var note = el("span", { className: "field-error", text: text });
  if (input.id) note.setAttribute("data-for", input.id);
  if (input.tagName === "TABLE") input.parentNode.insertBefore(note, input.nextSibling);
  else holder.appendChild(note);
}

/**
 * Show every problem at once: next to its field, and as a list at the Submit button (with the ones
 * that name no field of this form), scrolled into view. problems: [{field, path, msg}].
 */
export function showProblems(heading, problems) {
  clearProblems();
  var box = $("submit-problems");
  box.appendChild(el("b", { text: heading }));
  var list = el("ul");
  problems.forEach(function (p) {
    if (p.field) markField(p.field, p.msg);
    var item = el("li", { "data-path": p.path || "" }, [
      p.path ? el("code", { text: p.path }) : "", (p.path ? ": " : "") + p.msg,
    ]);
    if (p.field) {
      var go = el("button", { type: "button", className: "link", text: "show" });
      go.onclick = function () { p.field.scrollIntoView({ block: "center" }); if (p.field.focus) p.field.focus(); };
      item.appendChild(document.createTextNode(" "));
      item.appendChild(go);
    } else if (p.path) {
      item.appendChild(el("span", { className: "muted", text: " (not a field of this form)" }));
    }
    list.appendChild(item);
  });
  if (problems.length) box.appendChild(list);
  box.hidden = false;
  box.scrollIntoView({ block: "nearest" });
}

// ---------------------------------------------------------------- reading the form

/** The job body from the loaded case and the form: {body, problems}; problems name their field. */
export function readForm() {
  var problems = [];
  function bad(input, path, msg) { problems.push({ field: input, path: path, msg: msg }); }
  function numbers(id, path, label, opts) {
    var input = $(id), values = parseList(input.value);
    if (values.some(function (v) { return !isFinite(v); })) bad(input, path, label + " must be numbers separated by commas");
    else if (!values.length && !opts.optional) bad(input, path, label + " is empty");
    else if (opts.min !== undefined && values.some(function (v) { return v < opts.min; })) bad(input, path, label + " must be ≥ " + opts.min);
    return values;
  }
  function integer(id, path, label, min) {
    var input = $(id), text = input.value.trim();
    if (text === "") return undefined;
    var v = Number(text);
    if (!Number.isInteger(v) || v < min) { bad(input, path, label + " must be a whole number ≥ " + min); return undefined; }
    return v;
  }

  var kind = $("job-kind").value;
  var spec = JSON.parse(JSON.stringify(state.spec));
  var windAlts = numbers("wind-altitudes", "spec.wind.altitudes_m", "Wind altitudes", {});
  var speeds = numbers("wind-speed", "spec.wind.speed_mps", "Wind speed", { min: 0 });
  var dirs = numbers("wind-direction", "spec.wind.direction_from_deg", "Wind direction", {});
  if (!problems.length && (speeds.length !== windAlts.length || dirs.length !== windAlts.length)) {
    bad($("wind-speed"), "spec.wind", "Wind altitudes, speeds and directions need the same number of values (" +
      windAlts.length + ", " + speeds.length + ", " + dirs.length + ")");
  }
  var formWind = { altitudes_m: windAlts, speed_mps: speeds, direction_from_deg: dirs };
  spec.wind = Object.assign({}, spec.wind, formWind);
  delete spec.wind.provenance;  // the case's provenance is not the typed lists'; an import's comes back below
  applySounding(spec, formWind);

  spec.deployment = Object.assign({}, spec.deployment);
  DEPLOYMENT_FIELDS.forEach(function (f) {
    var input = $(f[1]), text = input.value.trim(), v = Number(text);
    if (text === "" || !isFinite(v)) bad(input, "spec.deployment." + f[0], f[2] + " is needed (a number)");
    else if (v < f[3] || v > f[4]) bad(input, "spec.deployment." + f[0], f[2] + " must lie in [" + f[3] + ", " + f[4] + "]");
    else spec.deployment[f[0]] = v;
  });
  var utc = $("dep-utc").value.trim();
  if (utc && !UTC_PATTERN.test(utc)) {
    bad($("dep-utc"), "spec.deployment.utc", "UTC time must be ISO 8601 with a zone, e.g. 2020-12-16T17:30:00Z");
  } else if (utc) spec.deployment.utc = utc;
  else delete spec.deployment.utc;

  document.querySelectorAll("#uncertainty-table input[type=number]").forEach(function (input) {
    var i = Number(input.getAttribute("data-index")), v = Number(input.value);
    if (input.value.trim() === "" || !isFinite(v) || v < 0) {
      bad(input, "spec.uncertainty[" + i + "].half_width", spec.uncertainty[i].name + " half width must be a number ≥ 0");
    } else spec.uncertainty[i].half_width = v;
  });
  var chosen = [];
  document.querySelectorAll("#uncertainty-table input[type=checkbox]").forEach(function (box) {
    if (box.checked) chosen.push(box.getAttribute("data-name"));
  });

  var job = Object.assign({}, spec.job || {});
  var alts = numbers("job-altitudes", "spec.job.altitudes_m", "Ring altitudes", { optional: true });
  if (alts.length) job.altitudes_m = alts; else delete job.altitudes_m;
  JOB_FIELDS.forEach(function (f) {
    var v = integer(f[1], "spec.job." + f[0], f[2], f[3]);
    if (v === undefined) delete job[f[0]]; else job[f[0]] = v;
  });
  // The method and the faces tolerance: empty is the server's default; the server checks the range
  // (0.1 m to 10 km) and which method a field belongs to, and names the field.
  var method = $("job-method").value;
  if (method) job.method = method; else delete job.method;
  var tol = $("job-tolerance").value.trim();
  if (tol === "") delete job.tolerance_m;
  else if (!isFinite(Number(tol)) || Number(tol) <= 0) bad($("job-tolerance"), "spec.job.tolerance_m", "Tolerance must be a number > 0 (metres)");
  else job.tolerance_m = Number(tol);
  if (chosen.length) job.parameters = chosen; else delete job.parameters;
  readDayInputs(spec, job, bad);
  if (Object.keys(job).length) spec.job = job; else delete spec.job;
  return { body: { kind: kind, spec: spec }, problems: problems };
}

// ---------------------------------------------------------------- cost before Submit

var estimateTimer = null, estimateSeq = 0;

export function scheduleEstimate() {
  clearTimeout(estimateTimer);
  estimateTimer = setTimeout(estimate, 350);
}

/** POST /jobs/estimate with the form's body; the line hides itself on a server without it (404/405). */
async function estimate() {
  var line = $("estimate"), defaults = $("job-defaults");
  if (!state.spec || state.estimateMissing) return;
  var read = readForm();
  if (read.problems.length) { line.hidden = false; line.textContent = "Cost: fix the form first."; return; }
  var seq = ++estimateSeq;
  var res = await request("POST", API + "/jobs/estimate", read.body);
  if (seq !== estimateSeq) return;  // a newer edit asked again
  if (res.status === 404 || res.status === 405) {
    state.estimateMissing = true;
    line.hidden = true;
    defaults.textContent = "";
    return;
  }
  line.hidden = false;
  if (res.status === 401 || res.status === 403) { line.textContent = "Cost: enter the API key to see it."; return; }
  if (!res.ok || !res.data) {
    var n = problemsOf(res).length;
    line.textContent = res.status === 422 ? "Cost: the server would refuse this job (" + n + " problem" + (n === 1 ? "" : "s") +
      "); Submit shows them at their fields." : "Cost: unknown (" + reason(res) + ").";
    return;
  }
  var d = res.data;
  state.lastEstimate = d;
  var upTo = d.simulations_bound === "at most" ? "up to " : "";
  line.textContent = "Cost: " + (d.simulations !== undefined ? upTo + fmtInt(d.simulations) + " simulations" : "?") +
    (d.budget ? " (budget " + fmtInt(d.budget) + ")" : "") +
    (d.estimated_s !== undefined && d.estimated_s !== null ? ", " + (upTo ? "at most about " : "about ") + fmtDuration(d.estimated_s) + " on this server" : "") + ".";
  defaults.textContent = "Empty fields take the server's defaults" +
    (d.method ? ": method " + (typeof d.method === "string" ? d.method : JSON.stringify(d.method)) : "") +
    (d.simulations !== undefined ? ", " + fmtInt(d.simulations) + " simulations" : "") + ".";
}

// ---------------------------------------------------------------- Submit

export function kindLabel(kind) { return KIND_LABELS[kind] || kind; }

export function setKindLabel() {
  $("submit-job").textContent = "Submit " + kindLabel($("job-kind").value) + " job";
}

/** Submit the form; returns the new job id, or null after showing every problem. */
export async function submitForm(loadCaseFirst) {
  if (!state.spec && !(await loadCaseFirst())) return null;
  var read = readForm();
  var keyInput = $("api-key");
  if (!apiKey()) {
    read.problems.push({ field: keyInput, path: "", msg: "Enter the API key before submitting: writing a job needs one." });
  }
  if (read.problems.length) {
    showProblems("Please fix " + read.problems.length + " problem" + (read.problems.length === 1 ? "" : "s") + ":", read.problems);
    return null;
  }
  clearProblems();
  var button = $("submit-job");
  button.disabled = true;
  $("submit-status").textContent = "Submitting…";
  var res = await request("POST", API + "/jobs", read.body);
  button.disabled = false;
  $("submit-status").textContent = "";
  if (res.status === 401 || res.status === 403) {
    showProblems("The API key was rejected (HTTP " + res.status + "): " + reason(res) + ". Check the key and submit again.",
      [{ field: keyInput, path: "", msg: "not accepted by the server" }]);
    return null;
  }
  if (res.status === 422) {
    var problems = problemsOf(res).map(function (p) { return { field: fieldFor(p.loc), path: p.path, msg: p.msg }; });
    showProblems("The job was not accepted (HTTP 422): " + problems.length + " problem" + (problems.length === 1 ? "" : "s") + ".", problems);
    return null;
  }
  if (res.status === 413) {
    showProblems("The job was not accepted (HTTP 413): the request is larger than the server takes (" + reason(res) + ").", []);
    return null;
  }
  if (res.status === 503) {
    var retry = res.headers.get("Retry-After");
    showProblems("The job queue is unavailable (HTTP 503): " + reason(res) + (retry ? " (retry in " + retry + " s)" : "") + ".", []);
    return null;
  }
  if (!res.ok) {
    showProblems(res.status === 0 ? "The server did not answer: " + res.text : "The job was not accepted (HTTP " + res.status + "): " + reason(res), []);
    return null;
  }
  var id = res.data && (res.data.id !== undefined || res.data.job_id !== undefined) ? jobIdOf(res.data) : null;
  if (!id) {
    var loc = res.headers.get("Location") || "";
    id = loc ? decodeURIComponent(loc.replace(/\/+$/, "").split("/").pop()) : null;
  }
  if (!id) { showProblems("The server accepted the job but did not say its id.", []); return null; }
  try { sessionStorage.setItem("tubes-api-key", apiKey()); } catch (_) { /* private mode */ }
  if (res.data && typeof res.data === "object") state.jobs.set(id, Object.assign({ id: id, kind: read.body.kind }, res.data));
  $("submit-status").textContent = "Job " + id.slice(0, 8) + " submitted: it opens on the map when it finishes.";
  return id;
}

