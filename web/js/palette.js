/* Colours of the map, shared with the exports: app/export/palette.py reads the JSON between the two
 * markers below, so the page, the standalone map, KML and CZML colour an altitude the same way.
 *
 * "standard" is viridis from 0 to 0.8: dark violet low, green high. Viridis' last fifth (the light
 * yellow) is left out because a yellow ring cannot be read on a light basemap. "contrast" is for
 * bright light and poor screens: the ground ring black, then saturated Okabe-Ito hues that stay
 * distinct to colour-blind eyes, drawn with thicker lines.
 */
export const PALETTES = /* palette-json */ {
  "standard": {"stops": ["#440154", "#414487", "#2a788e", "#22a884", "#7ad151"], "weight": 2, "fill_opacity": 0.12},
  "contrast": {"stops": ["#000000", "#0072b2", "#009e73", "#d55e00", "#cc0077"], "weight": 3.5, "fill_opacity": 0.06},
  "accents": {"slider": "#d62728", "landing": "#d62728", "track": "#111111", "cloud_low": "#555555",
              "probability": "#7b3294", "zone_reachable": "#c62828", "zone_unreachable": "#2e7d32",
              "cep": "#0b5394", "observed": "#e65100"}
} /* end-palette-json */;

/** Colour of `alt` on a palette's ramp, linear between the lowest and highest altitude shown. */
export function colourAt(stops, alt, low, high) {
  var t = high > low ? Math.min(1, Math.max(0, (alt - low) / (high - low))) : 0.5;
  var pos = t * (stops.length - 1);
  var i = Math.min(Math.floor(pos), stops.length - 2), f = pos - i;
  var a = stops[i], b = stops[i + 1], out = "#";
  for (var k = 1; k < 7; k += 2) {
    var v = Math.round(parseInt(a.substr(k, 2), 16) * (1 - f) + parseInt(b.substr(k, 2), 16) * f);
    out += (v < 16 ? "0" : "") + v.toString(16);
  }
  return out;
}
