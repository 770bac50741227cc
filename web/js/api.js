/* The API this page was served by: requests that never throw, and readable reasons for refusals. */

import { $ } from "./util.js";

export var API = "/api/v1";

export function apiKey() { return $("api-key").value.trim(); }

/** fetch + JSON, never throwing: {ok, status, data, text, headers}; status 0 = no answer at all. */
export async function request(method, path, body) {
  var headers = { "Accept": "application/json" };
  if (body !== undefined) headers["Content-Type"] = "application/json";
  // Reads carry the key too when there is one: a server may be set to require it for GETs.
  var key = apiKey();
  if (key) headers["Authorization"] = "Bearer " + key;
  var response;
  try {
    response = await fetch(path, {
      method: method, headers: headers, body: body === undefined ? undefined : JSON.stringify(body),
    });
  } catch (err) {
    return { ok: false, status: 0, data: null, text: String(err), headers: new Headers() };
  }
  var text = await response.text();
  var data = null;
  try { data = text ? JSON.parse(text) : null; } catch (_) { data = null; }
  return { ok: response.ok, status: response.status, data: data, text: text, headers: response.headers };
}

/** The list of problems of a 422: [{loc: ["spec", "wind", ...], path: "spec.wind.speed_mps[2]", msg}]. */
export function problemsOf(res) {
  var detail = res.data && res.data.detail;
  if (!Array.isArray(detail)) return [];
  return detail.map(function (d) {
    var loc = (d && Array.isArray(d.loc) ? d.loc : []).filter(function (p, i) { return !(i === 0 && p === "body"); });
    return { loc: loc, path: dotted(loc), msg: (d && d.msg) || JSON.stringify(d) };
  });
}

/** ["spec", "wind", "speed_mps", 2] -> "spec.wind.speed_mps[2]", as the server names fields. */
export function dotted(loc) {
  return loc.reduce(function (out, p) {
    return typeof p === "number" ? out + "[" + p + "]" : out + (out ? "." : "") + p;
  }, "");
}

/** A readable reason from an error response (FastAPI's {"detail": ...} in its usual shapes). */
export function reason(res) {
  if (res.status === 0) return "the server did not answer (" + res.text + ")";
  var problems = problemsOf(res);
  if (problems.length) {
    return problems.map(function (p) { return (p.path ? p.path + ": " : "") + p.msg; }).join("; ");
  }
  var detail = res.data && res.data.detail !== undefined ? res.data.detail : (res.data && res.data.error);
  if (detail && typeof detail === "object") return detail.message || JSON.stringify(detail);
  if (detail) return String(detail);
  return "HTTP " + res.status + (res.text ? ": " + res.text.slice(0, 200) : "");
}

export function jobIdOf(job) { return String(job.id !== undefined ? job.id : job.job_id); }
