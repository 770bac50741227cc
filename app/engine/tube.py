"""Rings and the reachable tube: boundary assembly, angular resampling, altitude interpolation, metrics.

Geometry only: every function here works on east/north coordinates in metres (local ENU frame of the
case) and knows nothing about how the points were produced. `app.engine.reach` feeds it the parameter
vectors simulated by the MOEA/D subproblems; a test can feed it the image of any analytic map.

How a ring is assembled (paper section 4.2, with the choices the paper leaves open written down):

1. For one altitude H take every simulated crossing (east, north) and the nominal point O^H.
2. In the frame S_O^H and in the frame rotated by 45 degrees, for each of the four quadrant problems
   (17)-(20) ("maximise +/-dx', maximise +/-dy'"), keep the points that no other point dominates.
   The union of these eight non-dominated sets is the boundary candidate set.
3. Order the candidates by their angle about O^H; inside each thin angular bin keep only the point
   farthest from O^H, so that a point hidden behind another (a staircase remnant of the dominance
   filter, a fold of a set that is not star-shaped) cannot carve a notch into the ring.
4. The polygon through the ordered candidates is star-shaped about O^H by construction: every ray
   from O^H meets exactly one of its edges. Resample it on a common angular grid (ray-edge
   intersection), so every ring has the same vertex count at the same angles and rings can be
   interpolated vertex by vertex.

See docs/tube.md for what this misses on sets that are not star-shaped about O^H.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from app.engine.errors import CaseError

if TYPE_CHECKING:
    from app.engine.region import Region

FloatArray = NDArray[np.float64]

# The paper's two frames: S_O^H and S_O^H rotated by 45 degrees.
FRAMES_DEG: tuple[float, ...] = (0.0, 45.0)
# Sign of (dx', dy') maximised in quadrant problems 1-4, equations (17)-(20).
QUADRANT_SIGNS: dict[int, tuple[float, float]] = {1: (1.0, 1.0), 2: (-1.0, 1.0), 3: (-1.0, -1.0), 4: (1.0, -1.0)}
DEFAULT_N_ANGLES = 360
# Width of the angular bins used to drop hidden candidates (step 3 above): half the default grid
# step, fine enough never to merge two vertices the 360-angle grid could tell apart.
DEFAULT_BIN_DEG = 0.5

__all__ = [
    "DEFAULT_N_ANGLES",
    "FRAMES_DEG",
    "QUADRANT_SIGNS",
    "Ring",
    "Tube",
    "angular_grid",
    "boundary_candidates",
    "frame_objectives",
    "hull_area_m2",
    "inside_share",
    "nondominated_mask",
    "polygon_area_m2",
    "radial_profile",
    "ring_from_points",
]


def angular_grid(n_angles: int = DEFAULT_N_ANGLES) -> FloatArray:
    """Common angular grid: ``n_angles`` angles in radians, counter-clockwise from east, from 0.

    Parameters
    ----------
    n_angles : int
        Number of ring vertices (at least 8).
    """
    if isinstance(n_angles, bool) or not isinstance(n_angles, int | np.integer) or n_angles < 8:
        raise CaseError("job.n_angles", f"must be an integer >= 8, got {n_angles!r}")
    return np.arange(int(n_angles), dtype=np.float64) * (2.0 * math.pi / int(n_angles))


def frame_objectives(
    d_east_m: FloatArray, d_north_m: FloatArray, frame_deg: float, quadrant: int
) -> tuple[FloatArray, FloatArray]:
    """Objectives (to maximise) of one quadrant problem, in metres.

    Parameters
    ----------
    d_east_m, d_north_m : array
        Displacements from O^H, metres.
    frame_deg : float
        Rotation of the frame S_O^H, clockwise, degrees (0 or 45 in the paper).
    quadrant : {1, 2, 3, 4}
        Quadrant problem of equations (17)-(20).

    Returns
    -------
    (f1, f2) : arrays
        ``(s1 * x', s2 * y')`` where (x', y') are the displacement's coordinates in the rotated frame.
    """
    phi = math.radians(frame_deg)
    # Axes turned clockwise by phi: x' along (cos phi, -sin phi), y' along (sin phi, cos phi).
    x = d_east_m * math.cos(phi) - d_north_m * math.sin(phi)
    y = d_east_m * math.sin(phi) + d_north_m * math.cos(phi)
    s1, s2 = QUADRANT_SIGNS[quadrant]
    return s1 * x, s2 * y


def nondominated_mask(f1: FloatArray, f2: FloatArray) -> NDArray[np.bool_]:
    """Points that no other point dominates when maximising both objectives.

    Exact duplicates keep one representative. Non-finite points are never kept.

    Parameters
    ----------
    f1, f2 : array (n,)
        Objective values to maximise.
    """
    f1 = np.asarray(f1, dtype=np.float64)
    f2 = np.asarray(f2, dtype=np.float64)
    keep = np.zeros(f1.shape, dtype=bool)
    ok = np.flatnonzero(np.isfinite(f1) & np.isfinite(f2))
    if ok.size == 0:
        return keep
    # Sweep by decreasing f1 (ties: decreasing f2): a point survives iff its f2 beats every f2 seen.
    order = ok[np.lexsort((-f2[ok], -f1[ok]))]
    g2 = f2[order]
    best_before = np.concatenate(([-np.inf], np.maximum.accumulate(g2)[:-1]))
    keep[order[g2 > best_before]] = True
    return keep


def boundary_candidates(
    east_m: FloatArray,
    north_m: FloatArray,
    origin_east_m: float,
    origin_north_m: float,
    frames_deg: Sequence[float] = FRAMES_DEG,
) -> NDArray[np.int64]:
    """Indices of the union of the non-dominated sets of the eight quadrant problems.

    Parameters
    ----------
    east_m, north_m : array (n,)
        Crossing positions at one altitude, metres; NaN marks a trajectory that did not cross.
    origin_east_m, origin_north_m : float
        The nominal point O^H, metres.
    frames_deg : sequence of float
        Frame rotations; the paper's (0, 45) gives eight problems.
    """
    de = np.asarray(east_m, dtype=np.float64) - origin_east_m
    dn = np.asarray(north_m, dtype=np.float64) - origin_north_m
    keep = np.zeros(de.shape, dtype=bool)
    for frame in frames_deg:
        for quadrant in QUADRANT_SIGNS:
            keep |= nondominated_mask(*frame_objectives(de, dn, frame, quadrant))
    return np.flatnonzero(keep)


def _polygon_by_angle(d_east_m: FloatArray, d_north_m: FloatArray, bin_deg: float) -> tuple[FloatArray, FloatArray]:
    """Candidates ordered by angle about the origin, farthest point per angular bin.

    Returns angles (radians in [-pi, pi)) and radii (metres) of the kept vertices, sorted by angle.
    """
    r = np.hypot(d_east_m, d_north_m)
    # A point on O^H has no angle and adds nothing to the ring.
    tiny = 1e-9 * max(1.0, float(np.max(r, initial=0.0)))
    ok = np.isfinite(r) & (r > tiny)
    theta = np.arctan2(d_north_m[ok], d_east_m[ok])
    r = r[ok]
    if bin_deg > 0:
        n_bins = max(1, round(360.0 / bin_deg))
        bins = np.floor((theta + math.pi) / (2.0 * math.pi) * n_bins).astype(np.int64) % n_bins
        # Farthest point per bin: sort by (bin, -r) and take the first of each bin.
        order = np.lexsort((-r, bins))
        first = np.ones(order.size, dtype=bool)
        first[1:] = bins[order][1:] != bins[order][:-1]
        sel = order[first]
        theta, r = theta[sel], r[sel]
    order = np.argsort(theta, kind="stable")
    return theta[order], r[order]


def radial_profile(vertex_theta_rad: FloatArray, vertex_r_m: FloatArray, grid_rad: FloatArray) -> FloatArray:
    """Radius, along each grid angle, of the star-shaped polygon with the given polar vertices.

    The polygon joins the vertices in angular order (and the last back to the first). A ray at angle
    theta meets the edge whose end angles bracket theta; where the vertices leave an angular gap of pi
    or more the origin is not inside the polygon and the ring collapses to the origin (radius 0) along
    the rays through that gap.

    Parameters
    ----------
    vertex_theta_rad : array (m,)
        Vertex angles, sorted increasingly, in [-pi, pi).
    vertex_r_m : array (m,)
        Vertex distances from the origin, metres.
    grid_rad : array (n,)
        Angles at which to evaluate the radius.
    """
    grid = np.asarray(grid_rad, dtype=np.float64)
    m = vertex_theta_rad.size
    if m < 2:
        return np.zeros(grid.shape)
    vx = vertex_r_m * np.cos(vertex_theta_rad)
    vy = vertex_r_m * np.sin(vertex_theta_rad)
    # Wrap the grid to [theta_0, theta_0 + 2 pi) and find for each angle the edge (i, i+1 mod m).
    t0 = vertex_theta_rad[0]
    g = t0 + np.mod(grid - t0, 2.0 * math.pi)
    i = np.searchsorted(vertex_theta_rad, g, side="right") - 1
    j = (i + 1) % m
    ang_i = vertex_theta_rad[i]
    ang_j = np.where(j == 0, vertex_theta_rad[0] + 2.0 * math.pi, vertex_theta_rad[j])
    gap = ang_j - ang_i
    ex, ey = vx[j] - vx[i], vy[j] - vy[i]
    dx, dy = np.cos(g), np.sin(g)
    # Ray r*(dx, dy) = v_i + t*e  =>  r = cross(v_i, e) / cross(d, e).
    num = vx[i] * ey - vy[i] * ex
    den = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(np.abs(den) > 0, num / den, 0.0)
    r = np.where(gap >= math.pi - 1e-12, 0.0, np.clip(r, 0.0, None))
    # A ray exactly through a vertex: take that vertex (guards the 0/0 of a degenerate edge).
    on_vertex = np.isclose(g, ang_i, rtol=0.0, atol=1e-15)
    return np.where(on_vertex, vertex_r_m[i], r)


def polygon_area_m2(east_m: FloatArray, north_m: FloatArray) -> float:
    """Signed area of a polygon (shoelace), m^2; positive for counter-clockwise vertices."""
    x = np.asarray(east_m, dtype=np.float64)
    y = np.asarray(north_m, dtype=np.float64)
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


@dataclass(frozen=True)
class Ring:
    """Boundary of the reachable set at one altitude, on the common angular grid.

    Attributes
    ----------
    altitude_m : float
        Altitude above sea level, metres.
    origin_east_m, origin_north_m : float
        Nominal point O^H, metres in the case's ENU frame.
    angles_rad : array (n,)
        Common angular grid, counter-clockwise from east.
    radius_m : array (n,)
        Distance from O^H to the boundary along each grid angle, metres.
    n_candidates : int
        Number of boundary candidates the ring was built from (0 for an interpolated ring).
    """

    altitude_m: float
    origin_east_m: float
    origin_north_m: float
    angles_rad: FloatArray = field(repr=False)
    radius_m: FloatArray = field(repr=False)
    n_candidates: int = 0

    @property
    def east_m(self) -> FloatArray:
        """Vertex east coordinates, metres, counter-clockwise, not closed."""
        return self.origin_east_m + self.radius_m * np.cos(self.angles_rad)

    @property
    def north_m(self) -> FloatArray:
        """Vertex north coordinates, metres, counter-clockwise, not closed."""
        return self.origin_north_m + self.radius_m * np.sin(self.angles_rad)

    @property
    def area_m2(self) -> float:
        """Enclosed area, m^2."""
        return abs(polygon_area_m2(self.east_m, self.north_m))

    @property
    def max_radius_m(self) -> float:
        """Largest distance from O^H to the ring, metres."""
        return float(np.max(self.radius_m))

    def contains(self, east_m: FloatArray, north_m: FloatArray) -> NDArray[np.bool_]:
        """Whether points lie inside the ring or on it (boundary counts as inside)."""
        import shapely

        poly = shapely.Polygon(np.column_stack([self.east_m, self.north_m]))
        return np.asarray(shapely.intersects_xy(poly, np.asarray(east_m), np.asarray(north_m)), dtype=bool)


def ring_from_points(
    altitude_m: float,
    east_m: FloatArray,
    north_m: FloatArray,
    origin_east_m: float,
    origin_north_m: float,
    n_angles: int = DEFAULT_N_ANGLES,
    frames_deg: Sequence[float] = FRAMES_DEG,
    bin_deg: float = DEFAULT_BIN_DEG,
) -> Ring:
    """Assemble the ring at one altitude from crossing points (steps 2-4 of the module docstring).

    Parameters
    ----------
    altitude_m : float
        Altitude of the crossings, metres.
    east_m, north_m : array (n,)
        Every crossing available at this altitude, metres; NaN entries are ignored.
    origin_east_m, origin_north_m : float
        Nominal point O^H, metres.
    n_angles : int
        Vertex count of the common angular grid.
    frames_deg : sequence of float
        Frame rotations of the quadrant problems (paper: 0 and 45 degrees).
    bin_deg : float
        Angular bin in which only the farthest candidate is kept, degrees; 0 keeps all candidates.
    """
    e = np.asarray(east_m, dtype=np.float64)
    n = np.asarray(north_m, dtype=np.float64)
    idx = boundary_candidates(e, n, origin_east_m, origin_north_m, frames_deg)
    theta, r = _polygon_by_angle(e[idx] - origin_east_m, n[idx] - origin_north_m, bin_deg)
    grid = angular_grid(n_angles)
    return Ring(
        altitude_m=float(altitude_m),
        origin_east_m=float(origin_east_m),
        origin_north_m=float(origin_north_m),
        angles_rad=grid,
        radius_m=radial_profile(theta, r, grid),
        n_candidates=int(idx.size),
    )


@dataclass(frozen=True)
class Tube:
    """Rings at discrete altitudes on one angular grid, interpolated linearly in altitude.

    Between two ring altitudes both O^H and the radius along each grid angle vary linearly with
    altitude, which is the same as moving every vertex on a straight line between the two rings.

    Attributes
    ----------
    rings : tuple of Ring
        Sorted by increasing altitude, all on the same angular grid.
    """

    rings: tuple[Ring, ...]

    def __post_init__(self) -> None:
        if not self.rings:
            raise CaseError("altitudes_m", "a tube needs at least one ring")
        grid = self.rings[0].angles_rad
        for ring in self.rings[1:]:
            if ring.angles_rad.shape != grid.shape or not np.allclose(ring.angles_rad, grid):
                raise ValueError("all rings of a tube must share one angular grid")
        alts = [r.altitude_m for r in self.rings]
        if any(b <= a for a, b in itertools.pairwise(alts)):
            raise ValueError("rings must be sorted by strictly increasing altitude")

    @staticmethod
    def from_rings(rings: Sequence[Ring]) -> Tube:
        """A tube from rings in any order."""
        return Tube(tuple(sorted(rings, key=lambda r: r.altitude_m)))

    @property
    def altitudes_m(self) -> tuple[float, ...]:
        """Ring altitudes, increasing, metres."""
        return tuple(r.altitude_m for r in self.rings)

    def ring_at(self, altitude_m: float) -> Ring:
        """The ring at any altitude between the lowest and the highest ring, metres.

        Raises
        ------
        CaseError
            If the altitude is outside [lowest, highest] ring altitude.
        """
        k, w = bracket(self.altitudes_m, altitude_m)
        if w == 0.0:
            return self.rings[k]
        h = float(altitude_m)
        lo, hi = self.rings[k], self.rings[k + 1]
        return Ring(
            altitude_m=h,
            origin_east_m=(1 - w) * lo.origin_east_m + w * hi.origin_east_m,
            origin_north_m=(1 - w) * lo.origin_north_m + w * hi.origin_north_m,
            angles_rad=lo.angles_rad,
            radius_m=(1 - w) * lo.radius_m + w * hi.radius_m,
            n_candidates=0,
        )


def bracket(altitudes_m: Sequence[float], altitude_m: float) -> tuple[int, float]:
    """Where an altitude lies among increasing ring altitudes: (k, w) with h = (1 - w) h_k + w h_k+1.

    w is 0 at a ring altitude (k is then that ring's index).

    Raises
    ------
    CaseError
        If the altitude is outside [lowest, highest] ring altitude.
    """
    alts = np.asarray(altitudes_m, dtype=np.float64)
    h = float(altitude_m)
    if not math.isfinite(h) or h < alts[0] - 1e-9 or h > alts[-1] + 1e-9:
        raise CaseError("altitude_m", f"{altitude_m!r} is outside the tube's altitudes [{alts[0]:g}, {alts[-1]:g}] m")
    k = int(np.clip(np.searchsorted(alts, h, side="right") - 1, 0, len(alts) - 1))
    if k == len(alts) - 1 or math.isclose(h, alts[k], abs_tol=1e-9):
        return k, 0.0
    return k, (h - alts[k]) / (alts[k + 1] - alts[k])


def inside_share(ring: Ring | Region, east_m: FloatArray, north_m: FloatArray) -> float:
    """Share (0..1) of the finite points that lie inside the ring or on it; NaN for no points."""
    e = np.asarray(east_m, dtype=np.float64)
    n = np.asarray(north_m, dtype=np.float64)
    ok = np.isfinite(e) & np.isfinite(n)
    if not ok.any():
        return float("nan")
    return float(np.mean(ring.contains(e[ok], n[ok])))


def hull_area_m2(east_m: FloatArray, north_m: FloatArray) -> float:
    """Area of the convex hull of the finite points, m^2 (0 for fewer than three points)."""
    import shapely

    e = np.asarray(east_m, dtype=np.float64)
    n = np.asarray(north_m, dtype=np.float64)
    ok = np.isfinite(e) & np.isfinite(n)
    if ok.sum() < 3:
        return 0.0
    return float(shapely.MultiPoint(np.column_stack([e[ok], n[ok]])).convex_hull.area)
