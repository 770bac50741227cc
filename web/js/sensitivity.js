/* A sensitivity result: the paper's Figure 4 (S1 and ST per parameter) as an SVG bar chart, and a
 * grid of which parameter moves the footprint where (east and north, at each altitude).
 *
 * The result carries one Feature without geometry whose properties hold `names`, `selected`,
 * `altitudes_m` and `outputs` {"landing_distance_m", "east_m@9000", "north_m@9000", ...}, each with
 * `S1`, `S1_conf`, `ST`, `ST_conf` per parameter and the output's `variance`.
 */

import { $, el, svg, fmtAlt, fmtDistance, num } from "./util.js";

var BAR_S1 = "#1f5fa8", BAR_ST = "#d55e00";

export function hideSensitivity() {
  var box = $("sensitivity-panel");
  box.hidden = true;
  box.textContent = "";
}

function outputLabel(key) {
  if (key === "landing_distance_m") return "landing distance from nominal";
  var m = /^(east|north)_m@(.+)$/.exec(key);
  return m ? m[1] + " displacement at " + fmtAlt(Number(m[2])) : key;
}

function pretty(name) {
  return name.replace(/_(deg|pct|mps|m2|m|kg)$/, function (_, u) {
    return " (" + { deg: "°", pct: "%", mps: "m/s", m2: "m²", m: "m", kg: "kg" }[u] + ")";
  }).replace(/_/g, " ");
}

/** Horizontal bars: one row per parameter, S1 (solid) above ST (orange), with confidence whiskers. */
function barChart(out, names, selected) {
  var rowH = 26, left = 150, width = 330, right = 10, top = 22;
  var height = top + rowH * names.length + 22;
  var vmax = 1;
  names.forEach(function (_, i) { vmax = Math.max(vmax, (out.ST[i] || 0) + (out.ST_conf ? out.ST_conf[i] || 0 : 0)); });
  var x = function (v) { return left + (width - left - right) * Math.max(0, Math.min(v, vmax)) / vmax; };
  var chart = svg("svg", { viewBox: "0 0 " + width + " " + height, width: "100%", role: "img", class: "sobol-chart",
                           "aria-label": "Sobol indices S1 and ST per parameter" });
  [0, 0.25, 0.5, 0.75, 1].forEach(function (v) {
    chart.appendChild(svg("line", { x1: x(v), x2: x(v), y1: top - 4, y2: height - 18, stroke: "#d5dae0" }));
    chart.appendChild(svg("text", { x: x(v), y: height - 6, "text-anchor": "middle", "font-size": 9, fill: "#5b6670", text: String(v) }));
  });
  chart.appendChild(svg("rect", { x: left, y: 4, width: 10, height: 8, fill: BAR_S1 }));
  chart.appendChild(svg("text", { x: left + 14, y: 12, "font-size": 10, text: "S1 (first order)" }));
  chart.appendChild(svg("rect", { x: left + 110, y: 4, width: 10, height: 8, fill: BAR_ST }));
  chart.appendChild(svg("text", { x: left + 124, y: 12, "font-size": 10, text: "ST (total)" }));
  names.forEach(function (name, i) {
    var y = top + i * rowH, chosen = selected.indexOf(name) >= 0;
    chart.appendChild(svg("text", { x: left - 6, y: y + 15, "text-anchor": "end", "font-size": 10,
      "font-weight": chosen ? 700 : 400, fill: "#1d2329", text: (chosen ? "● " : "") + pretty(name) }));
    [["S1", BAR_S1, 2], ["ST", BAR_ST, 13]].forEach(function (k) {
      var v = num(out[k[0]] ? out[k[0]][i] : null), conf = num(out[k[0] + "_conf"] ? out[k[0] + "_conf"][i] : null);
      if (v === null) return;
      var bar = svg("rect", { x: left, y: y + k[2], width: Math.max(0.5, x(v) - left), height: 9, fill: k[1],
                              class: "sobol-bar sobol-" + k[0], "data-name": name, "data-value": v.toFixed(4) });
      bar.appendChild(svg("title", { text: k[0] + " " + pretty(name) + " = " + v.toFixed(3) + (conf !== null ? " ± " + conf.toFixed(3) : "") }));
      chart.appendChild(bar);
      if (conf !== null) {
        chart.appendChild(svg("line", { x1: x(v - conf), x2: x(v + conf), y1: y + k[2] + 4.5, y2: y + k[2] + 4.5, stroke: "#1d2329", "stroke-width": 1 }));
      }
    });
  });
  return chart;
}

/**
 * Which parameter moves the footprint where: one row per altitude and direction (east, north),
 * one column per parameter, cells shaded by ST; the row ends with the spread (standard deviation)
 * of that displacement, so a dark cell in a wide row is the parameter that matters on the ground.
 */
function whereGrid(props) {
  var names = props.names || [], outputs = props.outputs || {};
  var alts = (props.altitudes_m || []).slice().sort(function (a, b) { return b - a; });
  if (!alts.length) return null;
  var cell = 17, left = 76, top = 70, width = left + cell * names.length + 60;
  var rows = [];
  alts.forEach(function (a) {
    ["east", "north"].forEach(function (d) {
      var key = Object.keys(outputs).filter(function (k) { return k.indexOf(d + "_m@") === 0 && Number(k.split("@")[1]) === a; })[0];
      if (key) rows.push({ alt: a, dir: d, out: outputs[key] });
    });
  });
  if (!rows.length) return null;
  var height = top + rows.length * cell + 8;
  var grid = svg("svg", { viewBox: "0 0 " + width + " " + height, width: "100%", role: "img", class: "sobol-where",
                          "aria-label": "which parameter moves the footprint east and north at each altitude" });
  names.forEach(function (name, j) {
    grid.appendChild(svg("text", { x: 0, y: 0, "font-size": 9, fill: "#44505b", text: pretty(name).replace(/ \(.*\)/, ""),
      transform: "translate(" + (left + j * cell + cell / 2 + 3) + "," + (top - 4) + ") rotate(-55)" }));
  });
  grid.appendChild(svg("text", { x: left + cell * names.length + 4, y: top - 4, "font-size": 9, fill: "#44505b", text: "spread σ" }));
  rows.forEach(function (r, i) {
    var y = top + i * cell;
    grid.appendChild(svg("text", { x: left - 4, y: y + 12, "text-anchor": "end", "font-size": 9,
      text: fmtAlt(r.alt) + " " + (r.dir === "east" ? "E" : "N") }));
    var best = 0;
    names.forEach(function (_, j) { if ((r.out.ST[j] || 0) > (r.out.ST[best] || 0)) best = j; });
    names.forEach(function (name, j) {
      var v = Math.max(0, Math.min(1, num(r.out.ST[j]) || 0));
      var rect = svg("rect", { x: left + j * cell, y: y, width: cell - 1, height: cell - 1,
        fill: "rgba(213, 94, 0, " + (0.06 + 0.94 * v).toFixed(3) + ")", class: "where-cell" + (j === best ? " where-top" : ""),
        "data-name": name, "data-output": r.dir + "@" + r.alt });
      rect.appendChild(svg("title", { text: pretty(name) + " moves the " + r.dir + " position at " + fmtAlt(r.alt) + ": ST " + v.toFixed(2) }));
      grid.appendChild(rect);
    });
    var sigma = num(r.out.variance) !== null ? Math.sqrt(r.out.variance) : null;
    grid.appendChild(svg("text", { x: left + cell * names.length + 4, y: y + 12, "font-size": 9,
      text: sigma !== null ? fmtDistance(sigma).replace(/ \(.*\)/, "") : "" }));
  });
  return grid;
}

export function showSensitivity(props) {
  var box = $("sensitivity-panel");
  box.textContent = "";
  box.hidden = false;
  var outputs = props.outputs || {}, names = props.names || [], selected = props.selected || [];
  var keys = Object.keys(outputs);
  if (!keys.length || !names.length) { box.appendChild(el("p", { className: "muted", text: "This result has no indices." })); return; }
  var select = el("select", { id: "sobol-output", "aria-label": "output" });
  keys.forEach(function (k) { select.appendChild(el("option", { value: k, text: outputLabel(k) })); });
  select.value = outputs.landing_distance_m ? "landing_distance_m" : keys[0];
  var holder = el("div", { id: "sobol-chart" });
  function draw() { holder.textContent = ""; holder.appendChild(barChart(outputs[select.value], names, selected)); }
  select.onchange = draw;
  box.appendChild(el("h3", { text: "Sobol sensitivity (the paper's Figure 4)" }));
  box.appendChild(el("p", { className: "muted", text: "N = " + (props.n_base || "?") + ", " +
    (props.n_simulations || "?") + " simulations. ● = screened in (" + selected.length + " of " + names.length + ")." }));
  box.appendChild(el("label", {}, ["Output ", select]));
  box.appendChild(holder);
  draw();
  var grid = whereGrid(props);
  if (grid) {
    box.appendChild(el("h3", { text: "Which parameter moves the footprint where" }));
    box.appendChild(el("p", { className: "muted", text: "Total index ST of the east (E) and north (N) position at each altitude; darker = that parameter moves it more." }));
    box.appendChild(grid);
  }
}
