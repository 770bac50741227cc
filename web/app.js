/* The browser map: submit tube jobs, watch them run, and explore their reachable tubes.
 *
 * Plain script (no build step, no framework). Talks only to the API it was served by:
 *   GET  /api/v1/config            basemap tile URL ("" = none)
 *   GET  /api/v1/cases/ce5         the default spec, to fill the form
 *   POST /api/v1/jobs              submit {"kind": "tube", "spec": {...case, "job": {...}}}
 *   GET  /api/v1/jobs[/{id}]       job list / one job (status, progress 0..1, stage)
 *   GET  /api/v1/jobs/{id}/result  GeoJSON FeatureCollection ([lon, lat])
 */
(function () {
  "use strict";

  var API = "/api/v1";
  var POLL_ACTIVE_MS = 1500;   // while a job runs, so the progress bar moves
  var POLL_IDLE_MS = 10000;    // otherwise, to notice jobs submitted elsewhere (CLI, other tabs)
  // Five viridis stops, shared with app/mapexport.py: low altitude dark violet, high altitude yellow.
  var PALETTE = ["#440154", "#3b528b", "#21918c", "#5ec962", "#fde725"];
  var EARTH_RADIUS_M = 6371008.8;

  var state = {
    config: { tile_url: "", tile_attribution: "" },
    spec: null,            // the last loaded case, as the server gave it; the form edits a copy of it
    jobs: new Map(),       // id -> job record from the API
    jobItems: new Map(),   // id -> <li> in the job list, updated in place (no flicker, no lost clicks)
    currentId: null,       // job whose result is on the map
    pendingOpen: null,     // job to open as soon as it has finished
    pollTimer: null,
    polling: false,
    pollAgain: false,
    result: null,          // layers and ring data of the shown result
  };

  var map, legendControl, cloudRenderer;

  // ---------------------------------------------------------------- small helpers

  function $(id) { return document.getElementById(id); }

  function el(tag, attrs, children) {
    var node = document.createElement(tag);
    Object.keys(attrs || {}).forEach(function (k) {
      if (k === "text") node.textContent = attrs[k];
      else if (k === "className") node.className = attrs[k];
      else node.setAttribute(k, attrs[k]);
    });
    (children || []).forEach(function (c) { node.appendChild(c); });
    return node;
  }

  /** Show one message to the user; kind is "info", "ok" or "error". Errors are never silent. */
  function say(text, kind) {
    var box = $("message");
    box.textContent = text;
    box.className = "message " + (kind || "info");
    box.hidden = !text;
    if (kind === "error") console.warn(text);
  }

  /** fetch + JSON, never throwing: {ok, status, data, text, headers}; status 0 = no answer at all. */
  async function request(method, path, body) {
    var headers = { "Accept": "application/json" };
    if (body !== undefined) headers["Content-Type"] = "application/json";
    // Reads carry the key too when there is one: a server may be set to require it for GETs.
    var key = $("api-key").value.trim();
    if (key) headers["Authorization"] = "Bearer " + key;
    var response;
    try {
      response = await fetch(path, {
        method: method, headers: headers,
        body: body === undefined ? undefined : JSON.stringify(body),
      });
    } catch (err) {
      return { ok: false, status: 0, data: null, text: String(err), headers: new Headers() };
    }
    var text = await response.text();
    var data = null;
    try { data = text ? JSON.parse(text) : null; } catch (_) { data = null; }
    return { ok: response.ok, status: response.status, data: data, text: text, headers: response.headers };
  }

  /** A readable reason from an error response (FastAPI's {"detail": ...} in its usual shapes). */
  function reason(res) {
    if (res.status === 0) return "the server did not answer (" + res.text + ")";
    var detail = res.data && res.data.detail !== undefined ? res.data.detail : (res.data && res.data.error);
    if (Array.isArray(detail)) {
      // 422 validation errors: name the field, as the server does.
      return detail.map(function (d) {
        var loc = (d.loc || []).filter(function (p) { return p !== "body"; }).join(".");
        return (loc ? loc + ": " : "") + (d.msg || JSON.stringify(d));
      }).join("; ");
    }
    if (detail && typeof detail === "object") return detail.message || JSON.stringify(detail);
    if (detail) return String(detail);
    return "HTTP " + res.status + (res.text ? ": " + res.text.slice(0, 200) : "");
  }

  function jobIdOf(job) { return String(job.id !== undefined ? job.id : job.job_id); }

  function fmtAlt(m) { return Math.round(m).toLocaleString("en-US") + " m"; }

  function fmtArea(m2) {
    if (num(m2) === null) return "n/a";
    return m2 >= 1e6 ? (m2 / 1e6).toPrecision(3) + " km²" : Math.round(m2).toLocaleString("en-US") + " m²";
  }

  function fmtShare(x) {
    return num(x) === null ? "n/a" : (100 * x).toFixed(1) + " %";
  }

  /** x when it is a finite number, else null (results may carry null for "not computed"). */
  function num(x) { return typeof x === "number" && isFinite(x) ? x : null; }

  function colourAt(alt, low, high) {
    var t = high > low ? Math.min(1, Math.max(0, (alt - low) / (high - low))) : 0.5;
    var pos = t * (PALETTE.length - 1);
    var i = Math.min(Math.floor(pos), PALETTE.length - 2), f = pos - i;
    var a = PALETTE[i], b = PALETTE[i + 1], out = "#";
    for (var k = 1; k < 7; k += 2) {
      var v = Math.round(parseInt(a.substr(k, 2), 16) * (1 - f) + parseInt(b.substr(k, 2), 16) * f);
      out += (v < 16 ? "0" : "") + v.toString(16);
    }
    return out;
  }

  /** Ring area in m² from [lon, lat] vertices: shoelace in a local tangent plane (rings are km-sized). */
  function ringArea(lonlat) {
    if (lonlat.length < 3) return 0;
    var lat0 = 0;
    lonlat.forEach(function (p) { lat0 += p[1]; });
    lat0 = lat0 / lonlat.length * Math.PI / 180;
    var kx = EARTH_RADIUS_M * Math.cos(lat0) * Math.PI / 180, ky = EARTH_RADIUS_M * Math.PI / 180;
    var sum = 0;
    for (var i = 0; i < lonlat.length; i++) {
      var p = lonlat[i], q = lonlat[(i + 1) % lonlat.length];
      sum += (p[0] * kx) * (q[1] * ky) - (q[0] * kx) * (p[1] * ky);
    }
    return Math.abs(sum) / 2;
  }

  /** Open ring (closing vertex dropped) of a Polygon's exterior, as [lon, lat] pairs. */
  function openRing(coords) {
    var ring = coords.slice();
    if (ring.length > 1) {
      var a = ring[0], b = ring[ring.length - 1];
      if (a[0] === b[0] && a[1] === b[1]) ring.pop();
    }
    return ring;
  }

  function toLatLngs(lonlat) { return lonlat.map(function (p) { return [p[1], p[0]]; }); }

  /**
   * Ring at any altitude between the computed ones. The engine puts every ring on one angular grid
   * (vertex j of each ring lies at the same angle about that ring's nominal point), so blending
   * vertex j of the two neighbouring rings linearly in altitude is the interpolated boundary.
   * `rings` are sorted by altitude, ascending, and all have the same vertex count.
   */
  function interpolateRing(rings, alt) {
    if (alt <= rings[0].alt) return { coords: rings[0].coords, lower: rings[0], upper: rings[0], t: 0 };
    var last = rings[rings.length - 1];
    if (alt >= last.alt) return { coords: last.coords, lower: last, upper: last, t: 0 };
    var i = 0;
    while (rings[i + 1].alt < alt) i++;
    var lo = rings[i], hi = rings[i + 1];
    var t = (alt - lo.alt) / (hi.alt - lo.alt);
    var coords = lo.coords.map(function (p, j) {
      var q = hi.coords[j];
      return [p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])];
    });
    return { coords: coords, lower: lo, upper: hi, t: t };
  }

  /** What a feature is: its "kind" property, or a guess from its geometry for untagged data. */
  function kindOf(feature) {
    var props = feature.properties || {};
    if (typeof props.kind === "string") return props.kind;
    return { Polygon: "ring", MultiPolygon: "ring", LineString: "nominal", MultiPoint: "montecarlo", Point: "landing" }[
      (feature.geometry || {}).type] || "other";
  }

  function parseList(text) {
    var parts = text.split(/[,;\s]+/).filter(function (s) { return s !== ""; });
    return parts.map(Number);
  }

  // ---------------------------------------------------------------- map

  function setUpMap() {
    // Quarter zoom steps, so a tube fills the view instead of a power-of-two fraction of it.
    map = L.map("map", { zoomControl: true, worldCopyJump: true, zoomSnap: 0.25 }).setView([42.05, 111.4], 9);
    if (state.config.tile_url) {
      L.tileLayer(state.config.tile_url, {
        maxZoom: 19, attribution: state.config.tile_attribution || "",
      }).addTo(map);
    }
    L.control.scale({ imperial: false, maxWidth: 160 }).addTo(map);
    window.TubesGraticule.attach(map, L);
    // Thousands of Monte Carlo dots go on one canvas; rings stay SVG paths (crisp, and easy to test).
    cloudRenderer = L.canvas({ padding: 0.2 });
  }

  function clearResult() {
    if (!state.result) return;
    state.result.all.forEach(function (layer) { map.removeLayer(layer); });
    if (legendControl) { map.removeControl(legendControl); legendControl = null; }
    state.result = null;
    $("altitude-toggles").textContent = "";
  }

  function showLegend(rows) {
    legendControl = L.control({ position: "bottomright" });
    legendControl.onAdd = function () {
      var box = L.DomUtil.create("div", "tubes-legend");
      box.appendChild(el("b", { text: "Altitude" }));
      rows.forEach(function (r) {
        var sw = el("span", { className: "swatch" + (r.line ? " swatch-" + r.line : "") });
        sw.style.borderColor = r.colour;
        sw.style.background = r.line === "dot" ? r.colour : r.line ? "transparent" : r.colour + "33";
        box.appendChild(el("div", { className: r.line ? "legend-line" : "legend-ring" }, [sw, document.createTextNode(r.label)]));
      });
      return box;
    };
    legendControl.addTo(map);
  }

  function bindToggle(checkbox, layers) {
    checkbox.onchange = function () {
      layers.forEach(function (layer) {
        if (checkbox.checked) layer.addTo(map); else map.removeLayer(layer);
      });
    };
    checkbox.disabled = layers.length === 0;
    checkbox.checked = true;
  }

  /** Draw a result FeatureCollection; copes with any subset of rings, hulls, cloud, track, landing. */
  function showResult(fc, job) {
    clearResult();
    var features = (fc && Array.isArray(fc.features) ? fc.features : []).filter(function (f) {
      return f && f.geometry && f.geometry.coordinates;
    });
    var res = { all: [], rings: [], cloud: [], nominal: [], landing: [], slider: null };
    state.result = res;

    var polygons = features.filter(function (f) {
      var k = kindOf(f);
      return (k === "ring" || k === "hull") && (f.geometry.type === "Polygon" || f.geometry.type === "MultiPolygon");
    });
    var alts = polygons.map(function (f) { return num((f.properties || {}).altitude_m); }).filter(function (a) {
      return a !== null;
    });
    // The colour scale spans the rings' altitudes (with none, every colour is the middle one).
    var low = alts.length ? Math.min.apply(null, alts) : 0, high = alts.length ? Math.max.apply(null, alts) : 0;
    var legendRows = [];

    polygons.slice().sort(function (a, b) {
      return Number(b.properties.altitude_m) - Number(a.properties.altitude_m);
    }).forEach(function (f) {
      var props = f.properties || {};
      var alt = Number(props.altitude_m);
      var hull = kindOf(f) === "hull";
      var colour = colourAt(isFinite(alt) ? alt : low, low, high);
      // A MultiPolygon (a cloud hull in pieces) is drawn whole but never interpolated.
      var multi = f.geometry.type === "MultiPolygon";
      var exteriors = (multi ? f.geometry.coordinates : [f.geometry.coordinates]).map(function (poly) {
        return openRing(poly[0]);
      });
      var coords = exteriors[0];
      var area = num(props.ring_area_m2) !== null ? props.ring_area_m2
        : exteriors.reduce(function (sum, ring) { return sum + ringArea(ring); }, 0);
      var label = isFinite(alt) ? fmtAlt(alt) : "ring";
      // Leaflet reads [[ring], [ring]] as several polygons but [ring, ring] as one with a hole.
      var latlngs = multi ? exteriors.map(function (r) { return [toLatLngs(r)]; }) : toLatLngs(coords);
      var layer = L.polygon(latlngs, {
        color: colour, weight: 2, fillColor: colour, fillOpacity: 0.12,
        dashArray: hull ? "4 4" : null,
        className: hull ? "tube-hull" : "tube-ring",
      });
      layer.bindTooltip(
        "<b>" + label + (hull ? " (Monte Carlo hull)" : "") + "</b><br>area " + fmtArea(area) +
        "<br>Monte Carlo inside " + fmtShare(props.mc_inside_share) +
        (num(props.area_over_mc_hull) !== null ? "<br>area / MC hull " + props.area_over_mc_hull.toFixed(2) : ""),
        { sticky: true });
      layer.addTo(map);
      res.all.push(layer);
      legendRows.push({ colour: colour, label: label + (hull ? " (hull)" : "") });
      if (!hull && !multi && isFinite(alt)) res.rings.push({ alt: alt, coords: coords, area: area, colour: colour });

      // One toggle per altitude, with the legend's swatch next to it.
      var box = el("input", { type: "checkbox", "data-altitude": String(alt) });
      var sw = el("span", { className: "swatch" });
      sw.style.borderColor = colour;
      var toggle = el("label", { className: "check" }, [box, sw, document.createTextNode(
        label + (hull ? " hull" : "") + " · " + fmtArea(area) + " · MC " + fmtShare(props.mc_inside_share))]);
      $("altitude-toggles").appendChild(toggle);
      bindToggle(box, [layer]);
    });
    features.forEach(function (f) {
      var k = kindOf(f), g = f.geometry;
      if (k === "montecarlo" && (g.type === "MultiPoint" || g.type === "Point")) {
        var alt = Number((f.properties || {}).altitude_m);
        var colour = colourAt(isFinite(alt) ? alt : low, low, high);
        var pts = g.type === "Point" ? [g.coordinates] : g.coordinates;
        var group = L.layerGroup(pts.map(function (p) {
          return L.circleMarker([p[1], p[0]], {
            renderer: cloudRenderer, radius: 1.6, stroke: false, fillColor: colour, fillOpacity: 0.65,
            interactive: false,
          });
        }));
        group.addTo(map);
        res.cloud.push(group);
        res.all.push(group);
      } else if (k === "nominal" && g.type === "LineString") {
        var line = L.polyline(toLatLngs(g.coordinates), {
          color: "#111", weight: 2, dashArray: "6 4", className: "tube-nominal",
        }).bindTooltip("Nominal trajectory", { sticky: true });
        line.addTo(map);
        res.nominal.push(line);
        res.all.push(line);
      } else if (k === "landing" && g.type === "Point") {
        var ll = [g.coordinates[1], g.coordinates[0]];
        var ground = num((f.properties || {}).altitude_m);
        var mark = L.circleMarker(ll, {
          radius: 6, color: "#fff", weight: 2, fillColor: "#d62728", fillOpacity: 1, className: "tube-landing",
        }).bindTooltip("<b>Landing</b> " + ll[0].toFixed(5) + "°, " + ll[1].toFixed(5) + "°" +
          (ground !== null ? "<br>at " + fmtAlt(ground) : ""));
        mark.addTo(map);
        res.landing.push(mark);
        res.all.push(mark);
      }
    });
    bindToggle($("toggle-montecarlo"), res.cloud);
    bindToggle($("toggle-nominal"), res.nominal);
    bindToggle($("toggle-landing"), res.landing);

    setUpSlider(res);

    // The legend names every kind of line on the map, not only the altitude colours.
    if (res.slider) legendRows.push({ colour: "#d62728", label: "slider altitude", line: "dashed" });
    if (res.nominal.length) legendRows.push({ colour: "#111111", label: "nominal trajectory", line: "dashed" });
    if (res.landing.length) legendRows.push({ colour: "#d62728", label: "landing", line: "dot" });
    if (legendRows.length) showLegend(legendRows);

    var bounds = L.latLngBounds([]);
    res.all.forEach(function (layer) {
      if (layer.getBounds) bounds.extend(layer.getBounds());
      else if (layer.getLatLng) bounds.extend(layer.getLatLng());
      else if (layer.eachLayer) layer.eachLayer(function (m) { bounds.extend(m.getLatLng()); });
    });
    if (bounds.isValid()) map.fitBounds(bounds, { padding: [24, 24] });

    var id = jobIdOf(job);
    $("result-section").hidden = false;
    $("result-title").textContent = "· " + (job.kind || "job") + " " + id.slice(0, 8);
    var base = API + "/jobs/" + encodeURIComponent(id);
    $("download-geojson").href = base + "/result";
    $("download-geojson").setAttribute("download", "job-" + id + ".geojson");
    $("download-kml").href = base + "/result?format=kml";
    $("download-kml").setAttribute("download", "job-" + id + ".kml");
    $("open-maphtml").href = base + "/map.html";
    $("open-maphtml").setAttribute("download", "job-" + id + "-map.html");
    if (!features.length) say("Job " + id + " finished, but its result has nothing to draw.", "info");
  }

  /**
   * Save a result file. The links keep real URLs (copy, middle-click), but a click fetches the file
   * itself so that the API key goes along and a refusal (e.g. no KML for this job) is said plainly
   * instead of leaving the user on a JSON error page.
   */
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
    var a = el("a", { href: url, download: name });
    document.body.appendChild(a);
    a.click();
    a.remove();
    setTimeout(function () { URL.revokeObjectURL(url); }, 10000);
  }

  // ---------------------------------------------------------------- altitude slider

  function setUpSlider(res) {
    var slider = $("altitude-slider"), info = $("slider-info"), toggle = $("toggle-slider");
    var rings = res.rings.slice().sort(function (a, b) { return a.alt - b.alt; });
    var sameGrid = rings.length >= 2 && rings.every(function (r) { return r.coords.length === rings[0].coords.length; });
    slider.disabled = !sameGrid;
    toggle.disabled = !sameGrid;
    $("altitude-value").textContent = "";
    if (!sameGrid) {
      info.textContent = rings.length < 2
        ? "Interpolation needs rings at two altitudes or more."
        : "These rings do not share a vertex grid, so they cannot be interpolated.";
      return;
    }
    var low = rings[0].alt, high = rings[rings.length - 1].alt;
    slider.min = String(low);
    slider.max = String(high);
    // 200 slider positions whatever the altitude span; an exact divisor, so both ends are reachable.
    slider.step = String((high - low) / 200);
    slider.value = String((low + high) / 2);

    var layer = L.polygon([[0, 0]], {
      color: "#d62728", weight: 3, fill: false, dashArray: "8 5", className: "tube-slider-ring",
    });
    res.slider = layer;
    res.all.push(layer);

    function update() {
      var alt = Number(slider.value);
      var r = interpolateRing(rings, alt);
      layer.setLatLngs(toLatLngs(r.coords));
      var area = ringArea(r.coords);
      $("altitude-value").textContent = fmtAlt(alt);
      var between = r.lower === r.upper
        ? "the computed ring at " + fmtAlt(r.lower.alt)
        : "interpolated between " + fmtAlt(r.lower.alt) + " and " + fmtAlt(r.upper.alt);
      info.textContent = "Ring area " + fmtArea(area) + ", " + between + ".";
      layer.setTooltipContent("<b>" + fmtAlt(alt) + "</b> (interpolated)<br>area " + fmtArea(area));
    }
    layer.bindTooltip("", { sticky: true });
    slider.oninput = update;
    toggle.checked = true;
    toggle.onchange = function () { if (toggle.checked) layer.addTo(map); else map.removeLayer(layer); };
    layer.addTo(map);
    update();
  }

  // ---------------------------------------------------------------- case form

  function defaultAltitudes(spec) {
    // Four rings spread between just below deployment and just above the ground.
    var top = Number((spec.deployment || {}).altitude_m), ground = Number(spec.ground_altitude_m);
    if (!isFinite(top) || !isFinite(ground) || top <= ground) return [];
    return [0.85, 0.6, 0.35, 0.1].map(function (f) { return Math.round((ground + f * (top - ground)) / 100) * 100; });
  }

  function fillForm(spec) {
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
        "aria-label": u.name + " half width" });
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
    $("job-budget").value = job.budget !== undefined ? job.budget : "";
    $("job-seed").value = job.seed !== undefined ? job.seed : 0;
    $("job-n").value = job.n !== undefined ? job.n : "";
    $("job-population").value = job.population !== undefined ? job.population : "";
    $("job-generations").value = job.generations !== undefined ? job.generations : "";
    $("case-name").textContent = spec.name || "";
  }

  async function loadCase() {
    var res = await request("GET", API + "/cases/ce5");
    if (!res.ok || !res.data || typeof res.data !== "object") {
      say("Could not load the CE-5 case: " + reason(res), "error");
      return false;
    }
    state.spec = res.data;
    fillForm(state.spec);
    // Before any result is shown, look at where the case starts rather than at a fixed place.
    var dep = state.spec.deployment || {};
    if (!state.result && num(dep.latitude_deg) !== null && num(dep.longitude_deg) !== null) {
      map.setView([dep.latitude_deg, dep.longitude_deg], 10);
    }
    return true;
  }

  /** Build the job spec from the loaded case and the form; returns null after saying what is wrong. */
  function readForm() {
    document.querySelectorAll("#job-form .invalid").forEach(function (n) { n.classList.remove("invalid"); });
    var problems = [];
    function bad(input, text) { input.classList.add("invalid"); problems.push(text); }
    function numbers(id, label, opts) {
      var input = $(id), values = parseList(input.value);
      if (values.some(function (v) { return !isFinite(v); })) bad(input, label + " must be numbers separated by commas");
      else if (!values.length && !opts.optional) bad(input, label + " is empty");
      else if (opts.min !== undefined && values.some(function (v) { return v < opts.min; })) bad(input, label + " must be ≥ " + opts.min);
      return values;
    }
    function integer(id, label, min) {
      var input = $(id), text = input.value.trim();
      if (text === "") return undefined;
      var v = Number(text);
      if (!Number.isInteger(v) || v < min) { bad(input, label + " must be a whole number ≥ " + min); return undefined; }
      return v;
    }

    var spec = JSON.parse(JSON.stringify(state.spec));
    var windAlts = numbers("wind-altitudes", "Wind altitudes", {});
    var speeds = numbers("wind-speed", "Wind speed", { min: 0 });
    var dirs = numbers("wind-direction", "Wind direction", {});
    if (!problems.length && (speeds.length !== windAlts.length || dirs.length !== windAlts.length)) {
      bad($("wind-speed"), "Wind altitudes, speeds and directions need the same number of values (" +
        windAlts.length + ", " + speeds.length + ", " + dirs.length + ")");
    }
    spec.wind = Object.assign({}, spec.wind, { altitudes_m: windAlts, speed_mps: speeds, direction_from_deg: dirs });

    document.querySelectorAll("#uncertainty-table input[type=number]").forEach(function (input) {
      var i = Number(input.getAttribute("data-index")), v = Number(input.value);
      if (input.value.trim() === "" || !isFinite(v) || v < 0) bad(input, spec.uncertainty[i].name + " half width must be a number ≥ 0");
      else spec.uncertainty[i].half_width = v;
    });
    var chosen = [];
    document.querySelectorAll("#uncertainty-table input[type=checkbox]").forEach(function (box) {
      if (box.checked) chosen.push(box.getAttribute("data-name"));
    });

    var job = Object.assign({}, spec.job || {});
    job.altitudes_m = numbers("job-altitudes", "Ring altitudes", {});
    [["budget", "job-budget", "Budget", 1], ["seed", "job-seed", "Seed", 0], ["n", "job-n", "Monte Carlo n", 1],
     ["population", "job-population", "Population", 4], ["generations", "job-generations", "Generations", 1]
    ].forEach(function (f) {
      var v = integer(f[1], f[2], f[3]);
      if (v === undefined) delete job[f[0]]; else job[f[0]] = v;
    });
    if (chosen.length) job.parameters = chosen; else delete job.parameters;
    spec.job = job;

    if (problems.length) { say("Please fix: " + problems.join("; ") + ".", "error"); return null; }
    return spec;
  }

  async function submitJob(event) {
    event.preventDefault();
    if (!state.spec && !(await loadCase())) return;
    var spec = readForm();
    if (!spec) return;
    var keyInput = $("api-key");
    keyInput.classList.remove("invalid");
    if (!keyInput.value.trim()) {
      keyInput.classList.add("invalid");
      say("Enter the API key before submitting: writing a job needs one.", "error");
      return;
    }
    var button = $("submit-job");
    button.disabled = true;
    say("Submitting…", "info");
    var res = await request("POST", API + "/jobs", { kind: "tube", spec: spec });
    button.disabled = false;
    if (res.status === 401 || res.status === 403) {
      keyInput.classList.add("invalid");
      say("The API key was rejected (HTTP " + res.status + "): " + reason(res) + ". Check the key and submit again.", "error");
      return;
    }
    if (!res.ok) {
      say("The job was not accepted (HTTP " + res.status + "): " + reason(res), "error");
      return;
    }
    var id = res.data && (res.data.id !== undefined || res.data.job_id !== undefined) ? jobIdOf(res.data) : null;
    if (!id) {
      var loc = res.headers.get("Location") || "";
      id = loc ? decodeURIComponent(loc.replace(/\/+$/, "").split("/").pop()) : null;
    }
    if (!id) { say("The server accepted the job but did not say its id.", "error"); return; }
    try { sessionStorage.setItem("tubes-api-key", keyInput.value.trim()); } catch (_) { /* private mode */ }
    if (res.data && typeof res.data === "object") state.jobs.set(id, Object.assign({ id: id, kind: "tube" }, res.data));
    state.pendingOpen = id;
    say("Job " + id + " submitted; it will open on the map when it finishes.", "ok");
    renderJobs();
    poll();
  }

  // ---------------------------------------------------------------- jobs

  function jobItem(id) {
    var li = state.jobItems.get(id);
    if (li) return li;
    var open = el("button", { type: "button", text: "Open", className: "job-open" });
    open.onclick = function () { openJob(id); };
    li = el("li", { "data-job-id": id }, [
      el("div", { className: "job-head" }, [
        el("span", { className: "job-id", text: id.slice(0, 8), title: id }),
        el("span", { className: "job-kind" }),
        el("span", { className: "status" }),
        open,
      ]),
      el("div", { className: "bar" }, [el("div")]),
      el("div", { className: "job-stage" }),
      el("div", { className: "job-error" }),
    ]);
    state.jobItems.set(id, li);
    return li;
  }

  function renderJobs() {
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
      li.querySelector(".bar").title = (100 * progress).toFixed(0) + " %";
      li.querySelector(".job-stage").textContent = (job.status === "running" || job.status === "queued")
        ? (100 * progress).toFixed(0) + " %" + (job.stage ? " · " + job.stage : "") : (job.stage || "");
      li.querySelector(".job-error").textContent = job.status === "failed" ? (job.error || "failed, no message") : "";
      li.classList.toggle("current", id === state.currentId);
      if (list.children[index] !== li) list.insertBefore(li, list.children[index] || null);
    });
    $("jobs-status").textContent = jobs.length ? "" : "No jobs yet.";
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
    list.forEach(function (job) {
      if (job && (job.id !== undefined || job.job_id !== undefined)) state.jobs.set(jobIdOf(job), job);
    });
    renderJobs();
  }

  /**
   * Poll the list, and the job we are waiting for by id (it may be off the list's first page).
   * Only one poll runs at a time; a call during a poll asks for another one right after it.
   */
  async function poll() {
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
    var wait = again ? 0 : (anyActive() || state.pendingOpen) ? POLL_ACTIVE_MS : POLL_IDLE_MS;
    state.pollTimer = setTimeout(poll, wait);
  }

  async function pollOnce() {
    await refreshJobs();
    if (state.pendingOpen) {
      var id = state.pendingOpen;
      var res = await request("GET", API + "/jobs/" + encodeURIComponent(id));
      if (res.ok && res.data) {
        state.jobs.set(id, res.data);
        renderJobs();
        if (res.data.status !== "queued" && res.data.status !== "running" && state.pendingOpen === id) {
          state.pendingOpen = null;
          openJob(id);
        }
      } else if (res.status === 404) {
        state.pendingOpen = null;
        say("Job " + id + " has disappeared from the server.", "error");
      }
    }
  }

  /** Open a job on the map, or say plainly why it cannot be shown (yet). */
  async function openJob(id) {
    id = String(id).trim();
    if (!id) { say("Enter a job id to open.", "error"); return; }
    var res = await request("GET", API + "/jobs/" + encodeURIComponent(id));
    if (res.status === 404) { say("There is no job with id " + id + ".", "error"); return; }
    if (!res.ok || !res.data) { say("Could not look up job " + id + ": " + reason(res), "error"); return; }
    var job = res.data;
    state.jobs.set(id, job);
    renderJobs();
    var pct = Math.round(100 * (Number(job.progress) || 0));
    if (job.status === "queued" || job.status === "running") {
      state.pendingOpen = id;
      say("Job " + id + " is still " + job.status + " (" + pct + " %" + (job.stage ? ", " + job.stage : "") +
        "). It will open here when it finishes.", "info");
      poll();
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
    showResult(result.data, Object.assign({ id: id }, job));
    renderJobs();
    history.replaceState(null, "", "#job=" + encodeURIComponent(id));
    if (result.data.features && result.data.features.length) say("Showing job " + id + ".", "ok");
  }

  // ---------------------------------------------------------------- start

  async function start() {
    var cfg = await request("GET", API + "/config");
    if (cfg.ok && cfg.data) state.config = cfg.data;
    else say("Could not read the map settings (" + reason(cfg) + "); showing no basemap.", "error");
    setUpMap();

    try { $("api-key").value = sessionStorage.getItem("tubes-api-key") || ""; } catch (_) { /* private mode */ }
    $("load-case").onclick = function () { loadCase().then(function (ok) { if (ok) say("CE-5 case loaded.", "ok"); }); };
    $("job-form").onsubmit = submitJob;
    $("open-form").onsubmit = function (e) { e.preventDefault(); openJob($("open-id").value); };
    $("refresh-jobs").onclick = function () { poll(); };
    ["download-geojson", "download-kml", "open-maphtml"].forEach(function (id) { $(id).onclick = download; });

    var hash = /^#job=(.+)$/.exec(location.hash);
    await Promise.all([loadCase(), poll()]);
    if (hash) openJob(decodeURIComponent(hash[1]));
    document.body.setAttribute("data-ready", "1");  // lets tests (and people) know start-up is done
  }

  // Exposed for the browser tests and the console; nothing else on the page uses it.
  window.TubesApp = { state: state, interpolateRing: interpolateRing, ringArea: ringArea, openJob: openJob };
  window.addEventListener("DOMContentLoaded", start);
})();
