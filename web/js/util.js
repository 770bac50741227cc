/* Small DOM and formatting helpers shared by every part of the page. No state, no network. */

export function $(id) { return document.getElementById(id); }

/** Create an element: el("span", {className: "x", text: "hi", title: "..."}, [children]). */
export function el(tag, attrs, children) {
  var node = document.createElement(tag);
  Object.keys(attrs || {}).forEach(function (k) {
    if (k === "text") node.textContent = attrs[k];
    else if (k === "className") node.className = attrs[k];
    else node.setAttribute(k, attrs[k]);
  });
  (children || []).forEach(function (c) { node.appendChild(typeof c === "string" ? document.createTextNode(c) : c); });
  return node;
}

/** SVG element with attributes (for the charts and the north arrow). */
export function svg(tag, attrs, children) {
  var node = document.createElementNS("http://www.w3.org/2000/svg", tag);
  Object.keys(attrs || {}).forEach(function (k) {
    if (k === "text") node.textContent = attrs[k]; else node.setAttribute(k, attrs[k]);
  });
  (children || []).forEach(function (c) { node.appendChild(c); });
  return node;
}

export function escapeHtml(text) {
  return String(text).replace(/[&<>"']/g, function (c) {
    return { "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" }[c];
  });
}

/** x when it is a finite number, else null (results may carry null for "not computed"). */
export function num(x) { return typeof x === "number" && isFinite(x) ? x : null; }

export function parseList(text) {
  return text.split(/[,;\s]+/).filter(function (s) { return s !== ""; }).map(Number);
}

export function fmtInt(x) { return Math.round(x).toLocaleString("en-US"); }

export function fmtAlt(m) { return fmtInt(m) + " m"; }

export function fmtArea(m2) {
  if (num(m2) === null) return "n/a";
  return m2 >= 1e5 ? (m2 / 1e6).toPrecision(3) + " km²" : fmtInt(m2) + " m²";
}

/** A region's shape in words: "1 part, no holes", "2 parts, 1 hole". */
export function fmtShape(parts, holes) {
  return fmtInt(parts) + (parts === 1 ? " part, " : " parts, ") +
    (holes === 0 ? "no holes" : fmtInt(holes) + (holes === 1 ? " hole" : " holes"));
}

export function fmtShare(x) { return num(x) === null ? "n/a" : (100 * x).toFixed(1) + " %"; }

/** A distance in metres or km, and in nautical miles (1 NM = 1,852 m exactly). */
export function fmtDistance(m) {
  var metric = m < 1000 ? Math.round(m) + " m" : (m / 1000).toFixed(m < 10000 ? 2 : 1) + " km";
  return metric + " (" + (m / 1852).toFixed(m < 18520 ? 2 : 1) + " NM)";
}

/** Seconds after deployment as "T+9:59". */
export function fmtT(seconds) {
  var s = Math.round(Math.abs(seconds));
  return "T" + (seconds < 0 ? "-" : "+") + Math.floor(s / 60) + ":" + String(s % 60).padStart(2, "0");
}

/** A duration as "45 s", "3 min 05 s" or "1 h 02 min". */
export function fmtDuration(seconds) {
  if (num(seconds) === null) return "n/a";
  var s = Math.max(0, Math.round(seconds));
  if (s < 60) return s + " s";
  if (s < 3600) return Math.floor(s / 60) + " min " + String(s % 60).padStart(2, "0") + " s";
  return Math.floor(s / 3600) + " h " + String(Math.floor((s % 3600) / 60)).padStart(2, "0") + " min";
}

/** Decimal degrees with hemisphere: "42.07012° N". */
export function fmtDeg(value, pos, neg, digits) {
  return Math.abs(value).toFixed(digits === undefined ? 5 : digits) + "° " + (value >= 0 ? pos : neg);
}

/** Degrees and decimal minutes, as charts and radios use: "42° 04.207′ N". */
export function fmtDM(value, pos, neg) {
  var a = Math.abs(value), d = Math.floor(a), m = (a - d) * 60;
  if (m >= 59.9995) { d += 1; m = 0; }
  return d + "° " + m.toFixed(3).padStart(6, "0") + "′ " + (value >= 0 ? pos : neg);
}

export function fmtLatLon(lat, lon) {
  return { decimal: fmtDeg(lat, "N", "S") + ", " + fmtDeg(lon, "E", "W"),
           dm: fmtDM(lat, "N", "S") + ", " + fmtDM(lon, "E", "W"),
           plain: lat.toFixed(6) + ", " + lon.toFixed(6) };
}

/** Copy text to the clipboard; resolves true when it was copied. */
export async function copyText(text) {
  try {
    if (navigator.clipboard && window.isSecureContext) { await navigator.clipboard.writeText(text); return true; }
  } catch (_) { /* fall back below */ }
  var area = el("textarea", { readonly: "", style: "position:fixed;left:-9999px" });
  area.value = text;
  document.body.appendChild(area);
  area.select();
  var ok = false;
  try { ok = document.execCommand("copy"); } catch (_) { ok = false; }
  area.remove();
  return ok;
}
