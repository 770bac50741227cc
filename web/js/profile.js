/* The day's sounding or forecast in the form: the file goes to POST /api/v1/winds/import, the profile
 * it returns (speed and direction against altitude) is drawn before Submit, and its wind and
 * atmosphere, each with the import's provenance, go into the submitted spec (form.js readForm).
 */

import { state } from "./state.js";
import { API, apiKey, problemsOf, reason } from "./api.js";
import { $, el, fmtInt, svg } from "./util.js";

var CHART = { width: 340, height: 230, left: 40, right: 8, top: 14, bottom: 30, gap: 30 };

/** The deployment's place, time and altitude and the case's ground, as query parameters of the import. */
function importParams(file) {
  var params = new URLSearchParams({ filename: file.name });
  var pairs = [["lat", "dep-lat"], ["lon", "dep-lon"], ["deployment_m", "dep-alt"]];
  pairs.forEach(function (p) {
    var v = $(p[1]).value.trim();
    if (v !== "" && isFinite(Number(v))) params.set(p[0], v);
  });
  var when = $("dep-utc").value.trim();
  if (when) params.set("time", when);
  var ground = state.spec && Number(state.spec.ground_altitude_m);
  if (isFinite(ground)) params.set("ground_m", String(ground));
  return params;
}

/** POST the file's bytes as they are; resolves {ok, status, data, text}. Never throws. */
async function postFile(file) {
  var headers = { "Accept": "application/json", "Content-Type": "application/octet-stream" };
  if (apiKey()) headers["Authorization"] = "Bearer " + apiKey();
  try {
    var response = await fetch(API + "/winds/import?" + importParams(file).toString(),
      { method: "POST", headers: headers, body: await file.arrayBuffer() });
    var text = await response.text(), data = null;
    try { data = text ? JSON.parse(text) : null; } catch (_) { data = null; }
    return { ok: response.ok, status: response.status, data: data, text: text };
  } catch (err) {
    return { ok: false, status: 0, data: null, text: String(err) };
  }
}

function setStatus(text, kind) {
  var line = $("sounding-status");
  line.textContent = text;
  line.className = "hint" + (kind === "error" ? " sounding-error" : "");
  line.hidden = !text;
}

/** Import the chosen file; on success the profile is drawn and kept for the next Submit. */
export async function importSounding() {
  var input = $("sounding-file"), file = input.files && input.files[0];
  if (!file) return;
  setStatus("Importing " + file.name + "…");
  var res = await postFile(file);
  if (!res.ok || !res.data || !res.data.wind) {
    clearSounding(false);
    var why = res.status === 401 || res.status === 403 ? "enter the API key first (importing needs one)"
      : res.status === 422 ? problemsOf(res).map(function (p) { return p.msg; }).join("; ") : reason(res);
    setStatus("Not imported: " + why, "error");
    input.setAttribute("aria-invalid", "true");
    return;
  }
  input.removeAttribute("aria-invalid");
  state.sounding = { file: file.name, wind: res.data.wind, atmosphere: res.data.atmosphere, provenance: res.data.provenance };
  var w = res.data.wind;
  $("wind-altitudes").value = w.altitudes_m.join(", ");
  $("wind-speed").value = w.speed_mps.join(", ");
  $("wind-direction").value = w.direction_from_deg.join(", ");
  drawProfile($("sounding-chart"), w);
  $("sounding-chart").hidden = false;
  $("clear-sounding").hidden = false;
  setStatus(describe(state.sounding));
  $("job-form").dispatchEvent(new Event("change"));  // a new cost estimate with the day's inputs
}

/** Forget the imported profile: the case's own atmosphere, the wind as typed. */
export function clearSounding(resetInput) {
  state.sounding = null;
  if (resetInput !== false) $("sounding-file").value = "";
  $("sounding-chart").hidden = true;
  $("sounding-chart").textContent = "";
  $("clear-sounding").hidden = true;
  setStatus("");
}

function describe(s) {
  var p = s.provenance || {}, where = p.station || p.dataset || {};
  var name = where.name || where.id || where.title || p.format || "";
  var atm = s.atmosphere && s.atmosphere.model === "profile" ? "the day's density (" + s.atmosphere.altitudes_m.length + " rows)"
    : "the standard atmosphere (the file has no usable pressure and temperature)";
  var warn = (p.warnings || []).length;
  return s.file + ": " + fmtInt(s.wind.altitudes_m.length) + " wind levels" + (name ? " from " + name : "") +
    (p.time_utc ? ", " + p.time_utc : "") + "; " + atm + (p.sha256 ? "; SHA-256 " + p.sha256.slice(0, 12) + "…" : "") +
    (warn ? "; " + warn + " warning" + (warn === 1 ? "" : "s") + ": " + p.warnings.join(" ") : "") + ".";
}

/** Whether the wind fields still hold the imported profile (then its provenance still applies). */
function windUnchanged(wind, form) {
  return ["altitudes_m", "speed_mps", "direction_from_deg"].every(function (k) {
    return wind[k].length === form[k].length && wind[k].every(function (v, i) { return Math.abs(v - form[k][i]) < 1e-9; });
  });
}

/**
 * The spec's wind and atmosphere with the imported profile: the atmosphere (and its provenance)
 * always, the wind's provenance only while the wind fields are the imported ones.
 */
export function applySounding(spec, formWind) {
  var s = state.sounding;
  if (!s) return spec;
  if (windUnchanged(s.wind, formWind)) spec.wind = Object.assign({}, s.wind, { provenance: s.provenance });
  spec.atmosphere = Object.assign({}, s.atmosphere, { provenance: s.provenance });
  return spec;
}

// ---------------------------------------------------------------- the chart (SVG, no library)

function ticks(lo, hi, n) {
  var span = hi - lo, step = Math.pow(10, Math.floor(Math.log10(span / n)));
  [1, 2, 5, 10].some(function (m) { if (span / (m * step) <= n) { step *= m; return true; } return false; });
  var out = [];
  for (var v = Math.ceil(lo / step) * step; v <= hi + 1e-9; v += step) out.push(Math.round(v * 1e6) / 1e6);
  return out;
}

/** Two panels sharing the altitude axis: speed (m/s, a line) and direction FROM (deg, dots: it wraps). */
export function drawProfile(box, wind) {
  box.textContent = "";
  var alt = wind.altitudes_m.map(function (h) { return h / 1000; });
  var lo = Math.min.apply(null, alt), hi = Math.max.apply(null, alt);
  if (hi - lo < 0.1) hi = lo + 0.1;
  var vmax = Math.max(5, Math.max.apply(null, wind.speed_mps)) * 1.05;
  var c = CHART, panel = (c.width - c.left - c.right - c.gap) / 2, plotH = c.height - c.top - c.bottom;
  var y = function (km) { return c.top + plotH * (1 - (km - lo) / (hi - lo)); };
  var root = svg("svg", { viewBox: "0 0 " + c.width + " " + c.height, class: "profile-chart", role: "img",
    "aria-label": "wind speed and direction against altitude" });
  var panels = [
    { x0: c.left, max: vmax, label: "speed, m/s", values: wind.speed_mps, id: "speed", ticks: ticks(0, vmax, 4) },
    { x0: c.left + panel + c.gap, max: 360, label: "from, °", values: wind.direction_from_deg.map(function (d) { return ((d % 360) + 360) % 360; }),
      id: "direction", ticks: [0, 90, 180, 270, 360] },
  ];
  ticks(lo, hi, 5).forEach(function (km) {
    root.appendChild(svg("text", { x: c.left - 4, y: y(km) + 3, "text-anchor": "end", class: "tick", text: String(km) }));
  });
  root.appendChild(svg("text", { x: 10, y: c.top + plotH / 2, class: "axis", transform: "rotate(-90 10 " + (c.top + plotH / 2) + ")",
    "text-anchor": "middle", text: "altitude, km" }));
  panels.forEach(function (p) {
    var x = function (v) { return p.x0 + panel * v / p.max; };
    root.appendChild(svg("rect", { x: p.x0, y: c.top, width: panel, height: plotH, class: "frame" }));
    p.ticks.forEach(function (t) {
      root.appendChild(svg("line", { x1: x(t), x2: x(t), y1: c.top, y2: c.top + plotH, class: "grid" }));
      root.appendChild(svg("text", { x: x(t), y: c.top + plotH + 12, "text-anchor": "middle", class: "tick", text: String(t) }));
    });
    root.appendChild(svg("text", { x: p.x0 + panel / 2, y: c.height - 4, "text-anchor": "middle", class: "axis", text: p.label }));
    var pts = p.values.map(function (v, i) { return x(v).toFixed(1) + "," + y(alt[i]).toFixed(1); });
    if (p.id === "speed") {
      root.appendChild(svg("polyline", { points: pts.join(" "), class: "profile-speed", "data-levels": String(pts.length) }));
    } else {
      var dots = svg("g", { class: "profile-direction", "data-levels": String(pts.length) });
      pts.forEach(function (xy) {
        var q = xy.split(",");
        dots.appendChild(svg("circle", { cx: q[0], cy: q[1], r: 1.8 }));
      });
      root.appendChild(dots);
    }
  });
  box.appendChild(root);
  box.appendChild(el("p", { className: "hint", text: "Altitudes above sea level, " + fmtInt(lo * 1000) + " to " +
    fmtInt(hi * 1000) + " m; direction the wind blows from." }));
}

/** Wire the file input and its Clear button (called once at start-up). */
export function setUpSounding() {
  $("sounding-file").addEventListener("change", function (event) {
    event.stopPropagation();  // not an edit of the job: the estimate follows the import instead
    importSounding();
  });
  $("clear-sounding").onclick = function () { clearSounding(true); $("job-form").dispatchEvent(new Event("change")); };
}

/** "Wind: Erenhot 2020-12-16T12:00:00Z (file.html); atmosphere: ...; deployed ..." from a result's properties. */
export function provenanceLine(fc) {
  var p = (fc && fc.properties) || {}, prov = p.provenance;
  if (!prov || typeof prov !== "object") return "";
  function one(x) {
    if (!x || typeof x !== "object") return "not stated";
    if (!x.file) return x.source || "not stated";
    var where = x.station || x.dataset || {};
    return (where.name || where.id || where.title || x.format || "") + (x.time_utc ? " " + x.time_utc : "") + " (" + x.file + ")";
  }
  return "Wind: " + one(prov.wind) + "; atmosphere: " + one(prov.atmosphere) +
    (typeof p.deployment_utc === "string" ? "; deployed " + p.deployment_utc : "");
}
