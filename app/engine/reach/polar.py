"""Test maps with known images that are neither convex nor star-shaped: :class:`PolarMap`.

Two parameters, a radius offset ``radius_m`` and an angle ``angle_deg``, place a point in polar
coordinates about a centre: the image of the box is an annular sector (a C shape when the span is
wide, a full annulus with a hole at 360 degrees), or a crescent when the thickness tapers to zero at
the ends of the span. Further parameters move the point east by ``shift_m_per_unit`` each (a linear
part, to give the box more faces than one). The crossing at altitude H blends a ``top`` and a
``ground`` shape linearly in altitude, so a test can make the shape change between two rings (a C
that closes into an annulus) with a known image at every altitude.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.engine.descent_model import MapParameter
from app.engine.reach.model import FloatArray


@dataclass(frozen=True)
class PolarShape:
    """Points ``centre + rho (cos phi, sin phi)``, phi = heading_deg + angle, rho = radius + offset x taper.

    Attributes
    ----------
    centre_m : (east, north) of the centre, metres.
    radius_m : radius of the middle of the band, metres.
    heading_deg : direction of the band's middle, counter-clockwise from east, degrees.
    taper : if True the band's thickness is ``cos(90 deg x angle / half span)`` of its full width (a
        crescent with pointed horns); else constant (an annular sector).
    band_scale : the band's half thickness in units of the map's ``thickness_m``.
    """

    centre_m: tuple[float, float] = (0.0, 0.0)
    radius_m: float = 3000.0
    heading_deg: float = 90.0
    taper: bool = False
    band_scale: float = 1.0

    def points(self, offset_m: FloatArray, angle_deg: FloatArray, half_span_deg: float) -> FloatArray:
        """(n, 2) east/north of the parameter pairs, metres."""
        w = np.cos(0.5 * math.pi * angle_deg / half_span_deg) if self.taper else 1.0
        rho = self.radius_m + offset_m * w * self.band_scale
        phi = np.radians(self.heading_deg + angle_deg)
        return np.column_stack([self.centre_m[0] + rho * np.cos(phi), self.centre_m[1] + rho * np.sin(phi)])


@dataclass(frozen=True)
class PolarMap:
    """A stand-in model (it quacks like a Case for the tube code) whose image is a known non-convex shape.

    Attributes
    ----------
    thickness_m : half width of ``radius_m`` (the band is twice as thick), metres.
    half_span_deg : half width of ``angle_deg``, degrees (180: a full circle).
    top, ground : the shapes at ``top_altitude_m`` and ``ground_altitude_m``; blended linearly between.
    shifts_m : half width (east metres) of every further parameter ``shift_<k>``.
    """

    thickness_m: float = 400.0
    half_span_deg: float = 120.0
    top: PolarShape = PolarShape()
    ground: PolarShape = PolarShape()
    shifts_m: tuple[float, ...] = ()
    ground_altitude_m: float = 0.0
    top_altitude_m: float = 10_000.0

    @property
    def uncertainty(self) -> tuple[MapParameter, ...]:
        params = [MapParameter("radius_m", "m", self.thickness_m), MapParameter("angle_deg", "deg", self.half_span_deg)]
        params += [MapParameter(f"shift_{k}", "m", w) for k, w in enumerate(self.shifts_m)]
        return tuple(params)

    @property
    def deployment(self) -> Any:
        from types import SimpleNamespace

        return SimpleNamespace(altitude_m=self.top_altitude_m, utc=None)

    def weight(self, altitude_m: float) -> float:
        """0 at the top, 1 at the ground."""
        return (self.top_altitude_m - altitude_m) / (self.top_altitude_m - self.ground_altitude_m)

    def _at(self, U: FloatArray, altitude_m: float) -> FloatArray:
        U = np.asarray(U, dtype=np.float64)
        w = self.weight(altitude_m)
        a = self.top.points(U[:, 0], U[:, 1], self.half_span_deg)
        b = self.ground.points(U[:, 0], U[:, 1], self.half_span_deg)
        xy = (1.0 - w) * a + w * b
        if U.shape[1] > 2:
            xy[:, 0] += U[:, 2:].sum(axis=1)
        return xy

    def simulate_batch(self, U: FloatArray, altitudes_m: Sequence[float]) -> Any:
        from types import SimpleNamespace

        pts = [self._at(U, h) for h in altitudes_m]
        east = np.column_stack([p[:, 0] for p in pts])
        north = np.column_stack([p[:, 1] for p in pts])
        return SimpleNamespace(east_m=east, north_m=north, time_s=np.zeros_like(east), failed=np.zeros(len(U), bool))

    def nominal_track(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        h = np.linspace(self.top_altitude_m, self.ground_altitude_m, 50)
        xy = np.vstack([self._at(np.zeros((1, len(self.uncertainty))), v) for v in h])
        return xy[:, 0], xy[:, 1], h

    def enu_to_lonlat(self, east_m: FloatArray, north_m: FloatArray) -> tuple[FloatArray, FloatArray]:
        lat0, lon0, r = 41.5, 111.7, 6_371_000.0
        lat = lat0 + np.degrees(np.asarray(north_m) / r)
        lon = lon0 + np.degrees(np.asarray(east_m) / (r * math.cos(math.radians(lat0))))
        return lon, lat

    def exact_image(self, altitude_m: float, n: int = 20_000) -> Any:
        """The image at an altitude as a shapely geometry, for a map without shifts whose top and ground
        shapes are the same (the band's two edges traced with ``n`` points each: the chord error of
        an arc of 3 km radius over 240 degrees in 20,000 pieces is below a millimetre)."""
        import shapely

        if self.shifts_m or self.top != self.ground:
            raise ValueError("the exact image is known for a single shape without shifts")
        s = self.top
        ang = np.linspace(-self.half_span_deg, self.half_span_deg, n)
        outer = s.points(np.full(n, self.thickness_m), ang, self.half_span_deg)
        inner = s.points(np.full(n, -self.thickness_m), ang, self.half_span_deg)
        if self.half_span_deg >= 180.0 and not s.taper:
            return shapely.Polygon(outer[:-1], [inner[:-1][::-1]])
        return shapely.Polygon(np.vstack([outer, inner[::-1]])).buffer(0)
