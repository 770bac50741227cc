"""Reachable regions of any shape: the image of a mapped face mesh as a Polygon or MultiPolygon with holes.

Geometry only (east/north metres of the case's ENU frame). :mod:`app.engine.reach.faces` simulates
the nodes of a :class:`app.engine.reach.facemesh.FaceMesh`; :func:`mesh_region` turns their crossings
at one altitude into the region, :class:`Region` carries it with the attributes the rest of the code
reads from a star-shaped :class:`app.engine.tube.Ring`, and :class:`RegionTube` interpolates between
altitudes by moving every *node* (one parameter vector's crossing) linearly in altitude and mapping
the same mesh again, so the shape may change (split, merge, open a hole) between two rings.

The image of one 2-face (docs/tube.md, "The faces method"): where the mapped cells keep one
orientation (no fold) and the mapped perimeter is a simple loop, the face's image is the region
inside that loop (a local homeomorphism of a disc whose boundary goes once round a Jordan curve is
onto the curve's inside); without a fold but with a loop that meets itself, the points round which
the loop winds; otherwise (a fold, a failed run) the union of the mapped triangles of its cells. The
region is the union of every face's image.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from app.engine.reach.facemesh import FaceMesh

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Holes smaller than this are floating-point seams between faces, not unreachable pockets, m^2.
MIN_HOLE_M2 = 1.0
#: Gaps narrower than twice this are closed (a morphological closing), metres: a box whose two
#: faces map to the same line (a wind direction of +-180 degrees) leaves a slit of rounding width
#: between their images, which would open a hole to the outside.
SEAM_M = 1e-3
#: Faces united before the others are tested for lying inside them.
LARGEST_FIRST = 12


class MeshView:
    """What :func:`mesh_region` needs of a face mesh, read once: loops, leaf cells, their triangles.

    The fan triangles of a face are built only when that face needs them (it folds, or its loop is
    not simple) and kept, so a tube interpolated at many altitudes builds each once.
    """

    def __init__(self, mesh: FaceMesh) -> None:
        self.mesh = mesh
        self.n_faces = len(mesh.faces)
        self.loops = [mesh.face_loop(f) for f in range(self.n_faces)]
        self.leaves = mesh.leaves()
        self.corners = mesh.corners(self.leaves)
        self.cell_face = mesh.face_of_cell(self.leaves)
        self._by_face: list[list[int]] = [[] for _ in range(self.n_faces)]
        for k, f in zip(self.leaves, self.cell_face.tolist(), strict=True):
            self._by_face[f].append(k)
        self._triangles: dict[int, IntArray] = {}

    def face_triangles(self, f: int) -> IntArray:
        """(T, 3) node indices of face f's leaf cells, fanned over every perimeter node."""
        tri = self._triangles.get(f)
        if tri is None:
            parts = [self.mesh.cell_triangles(k) for k in self._by_face[f]]
            tri = np.vstack(parts) if parts else np.zeros((0, 3), dtype=np.int64)
            self._triangles[f] = tri
        return tri


def _cross(p0: FloatArray, p1: FloatArray, p2: FloatArray) -> FloatArray:
    """Twice the signed area of triangles (p0, p1, p2), rows of (n, 2) arrays."""
    return (p1[:, 0] - p0[:, 0]) * (p2[:, 1] - p0[:, 1]) - (p1[:, 1] - p0[:, 1]) * (p2[:, 0] - p0[:, 0])


def folded_faces(view: MeshView, xy: FloatArray) -> NDArray[np.bool_]:
    """Per face: whether its mapped cells change orientation (a fold) or touch a failed node."""
    c = view.corners
    p0, p1, p2, p3 = xy[c[:, 0]], xy[c[:, 1]], xy[c[:, 2]], xy[c[:, 3]]
    a1, a2 = _cross(p0, p1, p2), _cross(p0, p2, p3)
    span = float(np.nanmax(np.ptp(xy[np.isfinite(xy).all(axis=1)], axis=0), initial=0.0)) or 1.0
    eps = 1e-12 * span * span  # orientation below rounding noise counts as flat, not as a fold
    bad = ~(np.isfinite(a1) & np.isfinite(a2))
    pos = np.bincount(view.cell_face, weights=((a1 > eps) | (a2 > eps)).astype(float), minlength=view.n_faces)
    neg = np.bincount(view.cell_face, weights=((a1 < -eps) | (a2 < -eps)).astype(float), minlength=view.n_faces)
    nan = np.bincount(view.cell_face, weights=bad.astype(float), minlength=view.n_faces)
    return ((pos > 0) & (neg > 0)) | (nan > 0)


def _triangles(xy: FloatArray, tri: IntArray) -> Any:
    """The mapped triangles as shapely polygons, those with a failed node or no area left out."""
    import shapely

    pts = xy[tri] if len(tri) else np.zeros((0, 3, 2))  # (T, 3, 2)
    ok = np.isfinite(pts).all(axis=(1, 2))
    ok &= np.abs(_cross(pts[:, 0], pts[:, 1], pts[:, 2])) > 0.0
    pts = pts[ok]
    return shapely.polygons(np.concatenate([pts, pts[:, :1]], axis=1)) if len(pts) else np.zeros(0, dtype=object)


def winding_numbers(ring_xy: FloatArray, points_xy: FloatArray) -> NDArray[np.int64]:
    """How many times the closed polyline ``ring_xy`` (first vertex not repeated) winds round each point."""
    a = ring_xy[None, :, :] - points_xy[:, None, :]
    b = np.roll(ring_xy, -1, axis=0)[None, :, :] - points_xy[:, None, :]
    cross = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    dot = (a * b).sum(axis=2)
    return np.rint(np.arctan2(cross, dot).sum(axis=1) / (2 * math.pi)).astype(np.int64)


def _winding_region(loop_xy: FloatArray) -> Any:
    """The points round which a mapped perimeter winds at least once: the loop noded at its crossings,
    its cells polygonised, and the cells with a non-zero winding number kept."""
    import shapely

    if len(loop_xy) < 3 or not np.isfinite(loop_xy).all():
        return shapely.Polygon()
    noded = shapely.node(shapely.LineString(np.vstack([loop_xy, loop_xy[:1]])))
    cells = np.array(list(shapely.get_parts(shapely.polygonize(shapely.get_parts(noded)))), dtype=object)
    cells = cells[shapely.area(cells) > 0.0] if len(cells) else cells
    if len(cells) == 0:
        return shapely.Polygon()
    inside = shapely.get_coordinates(shapely.point_on_surface(cells))
    keep = winding_numbers(loop_xy, inside) != 0
    return shapely.union_all(cells[keep]) if keep.any() else shapely.Polygon()


def _union_largest_first(polys: list[Any]) -> Any:
    """Union of polygons, most of which lie inside a few large ones (the image of a box is mostly
    covered by a handful of its faces): the largest are united first, the polygons inside that
    union are dropped, and only the rest joins it (a third of the time of one union of all on CE-5)."""
    import shapely

    if not polys:
        return shapely.Polygon()
    arr = np.array(polys, dtype=object)
    arr = arr[np.argsort(-shapely.area(arr))]
    head = shapely.union_all(arr[:LARGEST_FIRST])
    rest = arr[LARGEST_FIRST:]
    if len(rest) == 0:
        return head
    shapely.prepare(head)
    rest = rest[~shapely.within(rest, head)]
    return shapely.union_all(np.r_[np.array([head], dtype=object), rest]) if len(rest) else head


def mesh_region(view: MeshView, east_m: FloatArray, north_m: FloatArray) -> Any:
    """The image of the mesh at one altitude: a shapely Polygon or MultiPolygon in metres.

    ``east_m``, ``north_m``: every node's crossing (NaN for a failed run; its triangles are left out).
    """
    return traced_region(view, east_m, north_m)[0]


def traced_region(
    view: MeshView, east_m: FloatArray, north_m: FloatArray, protrude_m: float = 0.0
) -> tuple[Any, list[int], list[int]]:
    """:func:`mesh_region`, the folding faces whose image reaches out of the others', and the faces
    traced by the winding rule (no fold seen at their cells' corners, a perimeter that meets itself).

    First the faces whose image is the inside of their mapped perimeter; then, for each face that
    folds (or whose perimeter crosses itself), the union of its triangles that are not inside the
    first union already. A folding face is returned when what it adds is wider than ``protrude_m``
    somewhere: only there does a fold shape the boundary (refinement looks at its cells only then).
    """
    import shapely
    from shapely.geometry.polygon import orient

    xy = np.column_stack([np.asarray(east_m, dtype=np.float64), np.asarray(north_m, dtype=np.float64)])
    fold = folded_faces(view, xy)
    polys: list[Any] = []
    fallback: list[int] = []
    for f in range(view.n_faces):
        if fold[f]:
            fallback.append(f)
            continue
        poly = shapely.Polygon(xy[view.loops[f]])
        if poly.is_valid and poly.area > 0.0:
            polys.append(poly)
        else:
            fallback.append(f)
    # A face that does not fold but whose perimeter meets itself (the two ends of a +-180 degree wind
    # direction map to one line): its image is where the mapped perimeter winds round (degree theory:
    # an orientation-keeping local homeomorphism covers a point once per turn), not the union of its
    # triangles, whose chords across a coarse cell would cut into the hole.
    winding = [f for f in fallback if not fold[f]]
    for f in winding:
        polys.append(_winding_region(xy[view.loops[f]]))
    fallback = [f for f in fallback if fold[f]]
    base = _union_largest_first([p for p in polys if not p.is_empty])
    shapely.prepare(base)
    extra: list[Any] = []
    protruding: list[int] = []
    for f in fallback:
        tris = _triangles(xy, view.face_triangles(f))
        if len(tris) == 0:
            continue
        tris = tris[~shapely.within(tris, base)] if not base.is_empty else tris
        if len(tris) == 0:
            continue
        added = shapely.union_all(tris)
        extra.append(added)
        outside = added.difference(base)
        if not outside.is_empty and not outside.buffer(-0.5 * protrude_m).is_empty:
            protruding.append(f)
    region = shapely.union_all([base, *extra]) if extra else base
    return _tidy(region, orient), protruding, winding


def _tidy(region: Any, orient: Any) -> Any:
    """Only polygons, exteriors counter-clockwise and holes clockwise (RFC 7946), seams dropped."""
    import shapely

    if not region.is_empty:
        region = shapely.buffer(shapely.buffer(region, SEAM_M, join_style="mitre"), -SEAM_M, join_style="mitre")
    parts = [g for g in shapely.get_parts(region) if isinstance(g, shapely.Polygon) and g.area > 0.0]
    out = []
    for p in parts:
        holes = [h for h in p.interiors if shapely.Polygon(h).area >= MIN_HOLE_M2]
        out.append(orient(shapely.Polygon(p.exterior, holes), sign=1.0))
    if not out:
        return shapely.Polygon()
    out.sort(key=lambda p: -p.area)
    return out[0] if len(out) == 1 else shapely.MultiPolygon(out)


def minkowski_segments(region: Any, half_vectors_m: FloatArray) -> Any:
    """The region swept by centred segments: region + sum_k [-g_k, +g_k], metres.

    For one segment S and any s0 in it, A + S = (A + s0) united with (boundary of A) + S, since a
    path in S from s0 to a point's own offset leaves A only through its boundary; the boundary
    swept by S is the union of one parallelogram per boundary edge. Holes are swept too, so a hole
    narrower than the segment closes, as it should.
    """
    import shapely
    from shapely import affinity
    from shapely.geometry.polygon import orient

    out = region
    for g in np.asarray(half_vectors_m, dtype=np.float64).reshape(-1, 2):
        if out.is_empty or not np.hypot(*g) > 0.0:
            continue
        edges = []
        for p in shapely.get_parts(out):
            for ring in (p.exterior, *p.interiors):
                c = np.asarray(ring.coords, dtype=np.float64)
                edges.append(np.stack([c[:-1] - g, c[1:] - g, c[1:] + g, c[:-1] + g, c[:-1] - g], axis=1))
        para = shapely.polygons(np.concatenate(edges)) if edges else np.zeros(0, dtype=object)
        para = para[shapely.area(para) > 0.0]
        out = shapely.union_all(np.r_[np.array([affinity.translate(out, -g[0], -g[1])], dtype=object), para])
    return _tidy(out, orient) if out is not region else region


@dataclass(frozen=True)
class Region:
    """The reachable set at one altitude, any shape: a Polygon or MultiPolygon (with holes), metres.

    Reads like :class:`app.engine.tube.Ring` where a single boundary is asked for (``east_m``,
    ``north_m``, ``radius_m``, ``angles_rad``: the exterior of the largest part), and gives the whole
    shape in ``geometry`` and :meth:`polygons_m`.

    Attributes
    ----------
    altitude_m : float
    origin_east_m, origin_north_m : float
        Nominal point O^H, metres.
    geometry : shapely Polygon or MultiPolygon
        Exteriors counter-clockwise, holes clockwise.
    n_candidates : int
        Mesh nodes the region was traced from (0 for an interpolated region).
    """

    altitude_m: float
    origin_east_m: float
    origin_north_m: float
    geometry: Any = field(repr=False)
    n_candidates: int = 0

    def _main(self) -> FloatArray:
        import shapely

        parts = list(shapely.get_parts(self.geometry))
        if not parts or self.geometry.is_empty:
            return np.array([[self.origin_east_m, self.origin_north_m]])
        main = max(parts, key=lambda p: p.area)
        return np.asarray(main.exterior.coords, dtype=np.float64)[:-1]

    @property
    def east_m(self) -> FloatArray:
        """East of the largest part's exterior vertices, counter-clockwise, not closed, metres."""
        return self._main()[:, 0]

    @property
    def north_m(self) -> FloatArray:
        """North of the largest part's exterior vertices, counter-clockwise, not closed, metres."""
        return self._main()[:, 1]

    @property
    def radius_m(self) -> FloatArray:
        """Distance of those vertices from O^H, metres."""
        v = self._main()
        return np.hypot(v[:, 0] - self.origin_east_m, v[:, 1] - self.origin_north_m)

    @property
    def angles_rad(self) -> FloatArray:
        """Angle of those vertices about O^H, counter-clockwise from east, radians in [0, 2 pi)."""
        v = self._main()
        return np.mod(np.arctan2(v[:, 1] - self.origin_north_m, v[:, 0] - self.origin_east_m), 2 * math.pi)

    @property
    def max_radius_m(self) -> float:
        """Largest distance from O^H to any point of the region, metres."""
        import shapely

        if self.geometry.is_empty:
            return 0.0
        return float(shapely.hausdorff_distance(shapely.Point(self.origin_east_m, self.origin_north_m), self.geometry))

    @property
    def area_m2(self) -> float:
        """Area, holes excluded, m^2."""
        return float(self.geometry.area)

    def contains(self, east_m: FloatArray, north_m: FloatArray) -> NDArray[np.bool_]:
        """Whether points lie in the region or on its boundary."""
        import shapely

        return np.asarray(shapely.intersects_xy(self.geometry, np.asarray(east_m), np.asarray(north_m)), dtype=bool)

    def polygons_m(self) -> list[list[FloatArray]]:
        """Per part: exterior then holes, each an (k, 2) east/north array, closed (first vertex repeated)."""
        import shapely

        out = []
        for p in shapely.get_parts(self.geometry):
            if p.is_empty:
                continue
            rings = [np.asarray(p.exterior.coords, dtype=np.float64)]
            rings += [np.asarray(h.coords, dtype=np.float64) for h in p.interiors]
            out.append(rings)
        return out

    @property
    def n_parts(self) -> int:
        return len(self.polygons_m())

    @property
    def n_holes(self) -> int:
        return sum(len(rings) - 1 for rings in self.polygons_m())


@dataclass(frozen=True)
class RegionTube:
    """Regions at the job altitudes, interpolated between them through the mesh.

    Between two job altitudes every node's crossing moves on a straight line (the same assumption as
    the radial tube's vertices, here per parameter vector) and the mesh is mapped again, so a region
    that splits, merges or opens a hole between two altitudes does so in the interpolation too.

    Attributes
    ----------
    view : MeshView
        The final mesh.
    altitudes_m : tuple of float
        Increasing.
    east_m, north_m : (N, A) arrays
        Every node's crossing at every altitude (columns in ``altitudes_m`` order), metres.
    origins_east_m, origins_north_m : (A,) arrays
        O^H at those altitudes.
    regions : tuple of Region
        At ``altitudes_m``.
    shifts_m : (K, A, 2) array
        Half vectors of the parameters that only translate the crossing (see
        :func:`app.engine.reach.faces.translation_parameters`), per altitude: the mesh's image is swept
        by them (:func:`minkowski_segments`).
    """

    view: MeshView = field(repr=False)
    altitudes_m: tuple[float, ...]
    east_m: FloatArray = field(repr=False)
    north_m: FloatArray = field(repr=False)
    origins_east_m: FloatArray = field(repr=False)
    origins_north_m: FloatArray = field(repr=False)
    regions: tuple[Region, ...] = field(repr=False)
    shifts_m: FloatArray = field(repr=False, default_factory=lambda: np.zeros((0, 0, 2)))

    @staticmethod
    def build(
        view: MeshView,
        altitudes_m: Sequence[float],
        east_m: FloatArray,
        north_m: FloatArray,
        origins_east_m: Sequence[float],
        origins_north_m: Sequence[float],
        shifts_m: FloatArray | None = None,
    ) -> RegionTube:
        """Sort by increasing altitude and trace the region at each."""
        order = np.argsort(np.asarray(altitudes_m, dtype=np.float64))
        alts = tuple(float(altitudes_m[k]) for k in order)
        e, n = np.asarray(east_m)[:, order], np.asarray(north_m)[:, order]
        oe, on = np.asarray(origins_east_m)[order], np.asarray(origins_north_m)[order]
        sh = np.zeros((0, len(alts), 2)) if shifts_m is None else np.asarray(shifts_m, dtype=np.float64)[:, order]
        regions = tuple(
            Region(
                h,
                float(oe[a]),
                float(on[a]),
                minkowski_segments(mesh_region(view, e[:, a], n[:, a]), sh[:, a]),
                int(np.isfinite(e[:, a]).sum()),
            )
            for a, h in enumerate(alts)
        )
        return RegionTube(view, alts, e, n, oe, on, regions, sh)

    @property
    def rings(self) -> tuple[Region, ...]:
        """The regions at the job altitudes (increasing), as :attr:`app.engine.tube.Tube.rings`."""
        return self.regions

    def ring_at(self, altitude_m: float) -> Region:
        """The region at any altitude between the lowest and the highest job altitude.

        Raises
        ------
        CaseError
            If the altitude is outside [lowest, highest].
        """
        from app.engine.tube import bracket

        k, w = bracket(self.altitudes_m, altitude_m)
        if w == 0.0:
            return self.regions[k]
        h = float(altitude_m)
        e = (1 - w) * self.east_m[:, k] + w * self.east_m[:, k + 1]
        n = (1 - w) * self.north_m[:, k] + w * self.north_m[:, k + 1]
        oe = (1 - w) * self.origins_east_m[k] + w * self.origins_east_m[k + 1]
        on = (1 - w) * self.origins_north_m[k] + w * self.origins_north_m[k + 1]
        sh = (1 - w) * self.shifts_m[:, k] + w * self.shifts_m[:, k + 1] if len(self.shifts_m) else self.shifts_m
        return Region(h, float(oe), float(on), minkowski_segments(mesh_region(self.view, e, n), sh), 0)
