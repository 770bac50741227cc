"""A test map with a known image: :class:`LinearMap`, a stand-in for a Case whose image at every
altitude is an exact zonotope."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.engine.reach.model import FloatArray


@dataclass(frozen=True)
class _Deployment:
    altitude_m: float


@dataclass(frozen=True)
class LinearMap:
    """A linear map of the uncertainty box, whose image at every altitude is a known zonotope.

    Crossing at altitude H: ``(east, north) = scale(H) * (A @ u) + offset(H)`` with
    ``scale(H) = (top - H) / (top - ground)``, so the image is the zonotope spanned by the columns of
    ``scale(H) * A * half_width`` around ``offset(H)``. Quacks like a Case for the tube code.

    Attributes
    ----------
    matrix_m : tuple of tuple of float
        2 x k matrix A, metres per parameter unit.
    uncertainty : tuple of UncertainParameter
        k parameters (names, half widths, distributions).
    ground_altitude_m, top_altitude_m : float
    drift_m : tuple of float
        (east, north) offset of the nominal crossing at the ground, metres; linear in altitude.
    fail_radius_m : float or None
        If set, runs whose crossing at the ground lies farther than this from the nominal report failure.
    """

    matrix_m: tuple[tuple[float, ...], tuple[float, ...]]
    uncertainty: tuple[Any, ...]
    ground_altitude_m: float = 0.0
    top_altitude_m: float = 10_000.0
    drift_m: tuple[float, float] = (2000.0, 500.0)
    fail_radius_m: float | None = None

    @property
    def deployment(self) -> _Deployment:
        return _Deployment(self.top_altitude_m)

    def scale(self, altitude_m: float) -> float:
        return (self.top_altitude_m - altitude_m) / (self.top_altitude_m - self.ground_altitude_m)

    def simulate_batch(self, U: FloatArray, altitudes_m: Sequence[float]) -> Any:
        from types import SimpleNamespace

        A = np.asarray(self.matrix_m, dtype=np.float64)
        # Elementwise products summed in a fixed order: bitwise the same whatever the batch size
        # (a BLAS matmul is not), as the engine's per-row integration is.
        Y = (np.asarray(U, dtype=np.float64)[:, None, :] * A[None, :, :]).sum(axis=2)
        s = np.array([self.scale(h) for h in altitudes_m])
        east = Y[:, :1] * s + self.drift_m[0] * s
        north = Y[:, 1:2] * s + self.drift_m[1] * s
        failed = np.zeros(len(U), dtype=bool)
        if self.fail_radius_m is not None:
            failed = np.hypot(Y[:, 0], Y[:, 1]) > self.fail_radius_m
        return SimpleNamespace(east_m=east, north_m=north, time_s=np.zeros_like(east), failed=failed)

    def nominal_track(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        h = np.linspace(self.top_altitude_m, self.ground_altitude_m, 50)
        s = np.array([self.scale(v) for v in h])
        return self.drift_m[0] * s, self.drift_m[1] * s, h

    def enu_to_lonlat(self, east_m: FloatArray, north_m: FloatArray) -> tuple[FloatArray, FloatArray]:
        # Equirectangular about (lon 111.7, lat 41.5): enough for a test map.
        lat0, lon0, r = 41.5, 111.7, 6_371_000.0
        lat = lat0 + np.degrees(np.asarray(north_m) / r)
        lon = lon0 + np.degrees(np.asarray(east_m) / (r * math.cos(math.radians(lat0))))
        return lon, lat

    def zonotope_m(self, altitude_m: float) -> FloatArray:
        """Vertices of the exact image at an altitude, counter-clockwise, (2k, 2) metres."""
        A = np.asarray(self.matrix_m, dtype=np.float64)
        hw = np.array([float(p.half_width) for p in self.uncertainty])
        s = self.scale(altitude_m)
        gens = (A * hw).T * s  # (k, 2) generators
        gens = gens[np.hypot(gens[:, 0], gens[:, 1]) > 0]
        # Point each generator into the upper half plane, then walk them by angle: the classic
        # zonotope boundary, starting from the lowest vertex (the sum of the flipped generators).
        flip = (gens[:, 1] < 0) | ((gens[:, 1] == 0) & (gens[:, 0] < 0))
        g = np.where(flip[:, None], -gens, gens)
        order = np.argsort(np.arctan2(g[:, 1], g[:, 0]))
        g = g[order]
        start = -g.sum(axis=0)
        steps = np.vstack([2 * g, -2 * g])
        verts = start + np.cumsum(np.vstack([np.zeros((1, 2)), steps[:-1]]), axis=0)
        centre = np.array(self.drift_m) * s
        return verts + centre
