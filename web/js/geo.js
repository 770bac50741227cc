/* Geometry on the sphere and in the tube's rings: areas, distances, bearings, interpolation. */

export var EARTH_RADIUS_M = 6371008.8;  // IUGG mean radius: great-circle distances within 0.5 %
var RAD = Math.PI / 180;

/** Ring area in m² from [lon, lat] vertices: shoelace in a local tangent plane (rings are km-sized). */
export function ringArea(lonlat) {
  if (lonlat.length < 3) return 0;
  var lat0 = 0;
  lonlat.forEach(function (p) { lat0 += p[1]; });
  lat0 = lat0 / lonlat.length * RAD;
  var kx = EARTH_RADIUS_M * Math.cos(lat0) * RAD, ky = EARTH_RADIUS_M * RAD;
  var sum = 0;
  for (var i = 0; i < lonlat.length; i++) {
    var p = lonlat[i], q = lonlat[(i + 1) % lonlat.length];
    sum += (p[0] * kx) * (q[1] * ky) - (q[0] * kx) * (p[1] * ky);
  }
  return Math.abs(sum) / 2;
}

/**
 * ringArea() of a ring held flat, [lon0, lat0, lon1, lat1, ...] (a Float64Array, say): the same sums
 * in the same order, without an array per vertex (the slider calls it on every step).
 */
export function ringAreaFlat(xy) {
  var n = xy.length >> 1;
  if (n < 3) return 0;
  var lat0 = 0;
  for (var k = 0; k < n; k++) lat0 += xy[2 * k + 1];
  lat0 = lat0 / n * RAD;
  var kx = EARTH_RADIUS_M * Math.cos(lat0) * RAD, ky = EARTH_RADIUS_M * RAD;
  var sum = 0;
  for (var i = 0; i < n; i++) {
    var j = (i + 1) % n;
    sum += (xy[2 * i] * kx) * (xy[2 * j + 1] * ky) - (xy[2 * j] * kx) * (xy[2 * i + 1] * ky);
  }
  return Math.abs(sum) / 2;
}

/** Radius of the circle with the same area: a ring's size in one number. */
export function equivalentRadius(areaM2) { return Math.sqrt(Math.max(areaM2, 0) / Math.PI); }

/** Open ring (closing vertex dropped) of a Polygon's exterior, as [lon, lat] pairs. */
export function openRing(coords) {
  var ring = coords.slice();
  if (ring.length > 1) {
    var a = ring[0], b = ring[ring.length - 1];
    if (a[0] === b[0] && a[1] === b[1]) ring.pop();
  }
  return ring;
}

export function toLatLngs(lonlat) { return lonlat.map(function (p) { return [p[1], p[0]]; }); }

/** Great-circle distance (m) and initial true bearing (deg, 0..360) from a to b ({lat, lng}). */
export function distanceBearing(a, b) {
  var f1 = a.lat * RAD, f2 = b.lat * RAD, dl = (b.lng - a.lng) * RAD;
  var h = Math.sin((f2 - f1) / 2) ** 2 + Math.cos(f1) * Math.cos(f2) * Math.sin(dl / 2) ** 2;
  var d = 2 * EARTH_RADIUS_M * Math.asin(Math.min(1, Math.sqrt(h)));
  var y = Math.sin(dl) * Math.cos(f2), x = Math.cos(f1) * Math.sin(f2) - Math.sin(f1) * Math.cos(f2) * Math.cos(dl);
  var bearing = (Math.atan2(y, x) / RAD + 360) % 360;
  return { distance_m: d, bearing_deg: bearing };
}

/** Is [lon, lat] inside a ring of [lon, lat] vertices (even-odd rule)? */
export function insideRing(pt, ring) {
  var inside = false;
  for (var i = 0, j = ring.length - 1; i < ring.length; j = i++) {
    var a = ring[i], b = ring[j];
    if ((a[1] > pt[1]) !== (b[1] > pt[1]) && pt[0] < (b[0] - a[0]) * (pt[1] - a[1]) / (b[1] - a[1]) + a[0]) inside = !inside;
  }
  return inside;
}

/**
 * Area in m² of a region given as polygons of open rings ([[exterior, hole, ...], ...], [lon, lat]
 * pairs): every exterior less its holes. For a result without an area property; the engine's own
 * area (ring_area_m2, area_m2) is what the page shows when the feature carries it.
 */
export function regionArea(polys) {
  return polys.reduce(function (sum, poly) {
    return sum + poly.reduce(function (s, ring, k) { return s + (k === 0 ? 1 : -1) * ringArea(ring); }, 0);
  }, 0);
}

/** Is [lon, lat] inside a region of polygons with holes (even-odd over every ring of every part)? */
export function insideRegion(pt, polys) {
  var inside = false;
  polys.forEach(function (poly) { poly.forEach(function (ring) { if (insideRing(pt, ring)) inside = !inside; }); });
  return inside;
}

/**
 * Ring at any altitude between the computed ones. The engine puts every ring on one angular grid
 * (vertex j of each ring lies at the same angle about that ring's nominal point), so blending
 * vertex j of the two neighbouring rings linearly in altitude is the interpolated boundary.
 * `rings` are sorted by altitude, ascending, and all have the same vertex count.
 */
export function interpolateRing(rings, alt) {
  if (alt <= rings[0].alt) return { coords: rings[0].coords, lower: rings[0], upper: rings[0], t: 0 };
  var last = rings[rings.length - 1];
  if (alt >= last.alt) return { coords: last.coords, lower: last, upper: last, t: 0 };
  var i = 0;
  while (rings[i + 1].alt < alt) i++;
  var lo = rings[i], hi = rings[i + 1];
  var t = (alt - lo.alt) / (hi.alt - lo.alt);
  var a = lo.coords, b = hi.coords, n = a.length, coords = new Array(n);
  for (var j = 0; j < n; j++) coords[j] = [a[j][0] + t * (b[j][0] - a[j][0]), a[j][1] + t * (b[j][1] - a[j][1])];
  return { coords: coords, lower: lo, upper: hi, t: t };
}
