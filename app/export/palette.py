"""The map's colours, read from the page's own ``web/js/palette.js`` so every output agrees.

The browser page, the standalone map, KML and CZML colour an altitude the same way: linearly along a
ramp of stops between the lowest and the highest altitude shown.
"""

from __future__ import annotations

import functools
import json
import re
from pathlib import Path
from typing import Any

PALETTE_JS = Path(__file__).resolve().parents[2] / "web" / "js" / "palette.js"
_BLOCK = re.compile(r"/\*\s*palette-json\s*\*/(.*?)/\*\s*end-palette-json\s*\*/", re.S)


@functools.cache
def palettes() -> dict[str, Any]:
    """The palettes: ``standard`` and ``contrast`` (``stops``, ``weight``, ``fill_opacity``) and ``accents``."""
    match = _BLOCK.search(PALETTE_JS.read_text(encoding="utf-8"))
    if match is None:
        raise RuntimeError(f"{PALETTE_JS} has no /* palette-json */ block")
    data: dict[str, Any] = json.loads(match.group(1))
    return data


def stops(name: str = "standard") -> tuple[str, ...]:
    """Colour stops (``#rrggbb``) of a palette, low altitude first."""
    return tuple(palettes()[name]["stops"])


def accent(name: str) -> str:
    """A fixed colour of the map (``slider``, ``landing``, ``track``, ...)."""
    return str(palettes()["accents"][name])


def altitude_colour(altitude_m: float, low_m: float, high_m: float, palette: str = "standard") -> str:
    """Colour of an altitude, linear between the lowest and highest altitude shown (as web/js/palette.js)."""
    ramp = stops(palette)
    t = 0.5 if high_m <= low_m else min(1.0, max(0.0, (altitude_m - low_m) / (high_m - low_m)))
    pos = t * (len(ramp) - 1)
    i = min(int(pos), len(ramp) - 2)
    frac = pos - i
    a, b = ramp[i], ramp[i + 1]
    rgb = [round(int(a[k : k + 2], 16) * (1 - frac) + int(b[k : k + 2], 16) * frac) for k in (1, 3, 5)]
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def kml_colour(rgb: str, alpha: float = 1.0) -> str:
    """KML's ``aabbggrr`` of a ``#rrggbb`` colour and an opacity 0..1."""
    r, g, b = rgb[1:3], rgb[3:5], rgb[5:7]
    return f"{round(255 * min(1.0, max(0.0, alpha))):02x}{b}{g}{r}".lower()


def rgba(rgb: str, alpha: float = 1.0) -> list[int]:
    """``[r, g, b, a]`` 0..255 of a ``#rrggbb`` colour (CZML's rgba)."""
    return [int(rgb[k : k + 2], 16) for k in (1, 3, 5)] + [round(255 * min(1.0, max(0.0, alpha)))]
