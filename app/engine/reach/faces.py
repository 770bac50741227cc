"""The ``faces`` method: the reachable set at every altitude traced from the images of the box's 2-faces.

Why the 2-faces (docs/tube.md, "The faces method", has the argument in full): the decision box B is
mapped smoothly to the plane at each altitude, F_H: B -> R^2. A point y of F_H(B) has a fibre
F_H^-1(y) in B; where F_H has full rank on the open k-faces of B with k >= 3 the fibre is a manifold of
dimension k - 2 whose ends lie on lower faces, so following it down reaches a 2-face: every point of
the image is the image of a point of the 2-skeleton. For a linear map this is exact (a vertex of the
polytope {u in B : A u = y} has at least d - 2 active bounds), and the boundary of the image is the
image of edges and of fold curves inside 2-faces. The method (:func:`compute_faces_tube`) therefore

1. sweeps the parameters whose effect is the same shift everywhere in the box (checked by
   :func:`additive_parameters`; a horizontal offset is one) instead of meshing them: the image is
   the meshed part's image swept by their segments (a Minkowski sum);
2. meshes every 2-face of the other parameters with square cells
   (:class:`app.engine.reach.facemesh.FaceMesh`, 3 x 3 nodes per face to start) and simulates every
   node once (each simulation crosses every job altitude);
3. traces the region at each altitude as the union of the faces' images
   (:func:`app.engine.region.traced_region`);
4. refines where the boundary is uncertain (:func:`refine`), in rounds of one ``simulate_batch``:
   perimeter segments (pieces of box edges) near the boundary are halved, and the cells of faces
   that fold are split where the fold shapes the boundary; a new piece's error is a quarter of the
   largest distance between the new node's crossing and its straight-line prediction (a chord's
   sagitta falls with the square of its length), over every altitude; largest error first, until
   the budget is spent or nothing near the boundary is left above the tolerance;
5. checks the 2-skeleton argument with random points inside the box: their distance outside the
   region is reported (``interior_check`` in metrics.json), not hidden.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from app.engine.errors import CaseError
from app.engine.reach.facemesh import LATTICE, FaceMesh
from app.engine.reach.model import DescentModel, FloatArray, Progress, _simulate
from app.engine.region import MeshView, RegionTube, traced_region

if TYPE_CHECKING:
    from app.engine.reach.assembly import TubeResult
    from app.engine.reach.settings import TubeSettings

#: Cells per side of every face at the start: 2 (3 x 3 nodes) sees every face's middle once, so a face
#: whose image folds is caught before refinement starts.
BASE_CELLS = 2
#: Most refinement rounds (each one batch); the lattice allows 12 splits below the base cell.
MAX_ROUNDS = 24
#: Lattice size of a base cell (the lattice's half side over half the base cells per side).
BASE_SIZE = 2 * LATTICE // BASE_CELLS
#: Parameters that move the whole descent sideways: the atmosphere and the wind depend on altitude
#: only, so their effect on every crossing is a translation, the same at every point of the box.
#: The settings' minimum budget counts on them not being meshed.
TRANSLATION_PARAMETERS = ("east_offset_m", "north_offset_m", "state_east_m", "state_north_m")
#: Points of the box at which every parameter's additivity is checked: the centre and this many
#: random corners of the others (an interaction is largest at a corner for an effect that grows
#: monotonically with each parameter).
ADDITIVITY_CORNERS = 8
#: Share of the tolerance that sweeping may cost: parameters are swept (not meshed), most additive
#: first, while the sum of their measured deviations stays within it (the errors of several swept
#: segments add up at worst); the rest of the tolerance is the refinement's.
ADDITIVITY_SHARE = 0.5


def additivity_runs(n_parameters: int) -> int:
    """Simulations of the additivity check: per parameter, each checked corner and both ends at every point."""
    points = ADDITIVITY_CORNERS + 1
    return n_parameters * (3 * points - 1)


def base_nodes(d: int, base_cells: int = BASE_CELLS) -> int:
    """Nodes of the base mesh of a d-box: vertices, edge nodes and face nodes of the 2-skeleton."""
    inner = base_cells - 1
    return sum(math.comb(d, k) * 2 ** (d - k) * inner**k for k in range(3))


@dataclass
class FacesRun:
    """The refined mesh and every node's crossings.

    Attributes
    ----------
    mesh : FaceMesh
    altitudes_m : tuple of float
        Job altitudes, the columns of ``east_m`` / ``north_m``.
    east_m, north_m : (N, A) arrays
        Crossing of node k at altitude a, metres (NaN: the run failed or did not cross).
    rounds : list of dict
        Per round: cells split, nodes simulated, largest error left (metres).
    converged : bool
        True when no cell near the boundary is left with an error above the tolerance.
    max_error_m : float
        Largest error estimate of a cell near the boundary when refinement stopped, metres.
    """

    mesh: FaceMesh
    altitudes_m: tuple[float, ...]
    east_m: FloatArray
    north_m: FloatArray
    rounds: list[dict[str, Any]] = field(default_factory=list)
    converged: bool = False
    max_error_m: float = math.inf


def _to_u(mesh: FaceMesh, start: int, columns: Sequence[int], hw: FloatArray, n_parameters: int) -> FloatArray:
    """Deviation rows (case order, parameter units) of the nodes from index ``start`` on."""
    z = mesh.unit_coordinates(start)
    U = np.zeros((len(z), n_parameters))
    U[:, list(columns)] = z * hw
    return U


def _cell_distance(region: Any, quads_xy: FloatArray) -> FloatArray:
    """Distance from each mapped cell (its corner quadrilateral) to the region's boundary, metres.

    0 where the boundary crosses the cell; ``inf`` for a cell with no finite corner. A cell with some
    failed corners is put at distance 0: it borders the failed runs, whose edge refinement locates.
    """
    import shapely

    out = np.full(len(quads_xy), np.inf)
    if region.is_empty:
        return out
    finite = np.isfinite(quads_xy).all(axis=(1, 2))
    some = np.any(np.isfinite(quads_xy).all(axis=2), axis=1)
    q = quads_xy[finite]
    if len(q):
        out[finite] = shapely.distance(region.boundary, shapely.polygons(np.concatenate([q, q[:, :1]], axis=1)))
    out[some & ~finite] = 0.0
    return out


def _segments(view: MeshView) -> NDArray[np.int64]:
    """Every segment of every face's perimeter (a piece of a box edge), as sorted (a, b) node pairs."""
    pairs = [np.column_stack([loop, np.roll(loop, -1)]) for loop in view.loops if len(loop) >= 2]
    seg = np.sort(np.vstack(pairs), axis=1)
    return np.unique(seg, axis=0)


def _segment_distance(region: Any, a_xy: FloatArray, b_xy: FloatArray) -> FloatArray:
    """Distance from each mapped segment to the region's boundary, metres (0 for a failed end: refine it)."""
    import shapely

    out = np.zeros(len(a_xy))
    if region.is_empty:
        return np.full(len(a_xy), np.inf)
    ok = np.isfinite(a_xy).all(axis=1) & np.isfinite(b_xy).all(axis=1)
    if ok.any():
        out[ok] = shapely.distance(region.boundary, shapely.linestrings(np.stack([a_xy[ok], b_xy[ok]], axis=1)))
    return out


def refine(
    model: DescentModel,
    columns: Sequence[int],
    half_widths: Sequence[float] | FloatArray,
    n_parameters: int,
    altitudes_m: Sequence[float],
    tolerance_m: float,
    max_nodes: int,
    progress: Progress | None = None,
) -> FacesRun:
    """Mesh the 2-faces, simulate the nodes and refine near the boundary within ``max_nodes`` simulations.

    Two kinds of refinement share the budget, largest error first. Where a face's image is the inside
    of its mapped perimeter (no fold), the region's boundary is made of perimeter segments, which are
    pieces of box edges: such a segment near the boundary is halved (one new node, on every face that
    shares the edge). Where a face folds, the boundary runs through its cells: a cell near the boundary
    is split in four (at most five new nodes).

    Raises
    ------
    ValueError
        If the base mesh alone needs more than ``max_nodes`` simulations (the settings check first).
    """
    hw = np.asarray(half_widths, dtype=np.float64)
    alts = tuple(float(h) for h in altitudes_m)
    mesh = FaceMesh(len(columns), BASE_CELLS)
    if len(mesh.nodes) > max_nodes:
        raise ValueError(f"the base mesh needs {len(mesh.nodes)} simulations, more than {max_nodes}")
    east, north, _ = _simulate(model, _to_u(mesh, 0, columns, hw, n_parameters), alts)
    run = FacesRun(mesh, alts, east, north)
    seg_error: dict[tuple[int, int], float] = {}
    # Faces traced by the winding rule, whose base cells were split once to look for a fold inside
    # them (the rule is right only without one): the winding rule's price, paid once per face.
    probed: set[int] = set()
    for _ in range(MAX_ROUNDS):
        if progress is not None:
            progress(min(0.95, len(mesh.nodes) / max_nodes), "faces")
        view = MeshView(mesh)
        seg = _segments(view)
        seg_err = np.array([seg_error.get((int(a), int(b)), math.inf) for a, b in seg])
        seg_len = np.zeros(len(seg))
        seg_near = np.zeros(len(seg), dtype=bool)
        regions, folded = [], set()
        to_probe: set[int] = set()
        for a in range(len(alts)):
            xy = np.column_stack([run.east_m[:, a], run.north_m[:, a]])
            region, fallback, wound = traced_region(view, xy[:, 0], xy[:, 1], tolerance_m)
            regions.append((xy, region))
            folded.update(fallback)
            to_probe.update(f for f in wound if f not in probed)
            pa, pb = xy[seg[:, 0]], xy[seg[:, 1]]
            length = np.hypot(*(pa - pb).T)
            length = np.where(np.isfinite(length), length, 0.0)
            seg_len = np.maximum(seg_len, length)
            # A segment's true image lies within its error of the chord; an unhalved one's error is
            # unknown, bounded by its length.
            seg_near |= _segment_distance(region, pa, pb) <= np.minimum(seg_err, length) + tolerance_m
        cells = [k for k, f in zip(view.leaves, view.cell_face.tolist(), strict=True) if f in folded]
        cell_err = np.array([mesh.parent_error[k] for k in cells])
        cell_size = np.zeros(len(cells))
        cell_near = np.zeros(len(cells), dtype=bool)
        if cells:
            c = mesh.corners(cells)
            for xy, region in regions:
                p = xy[c]
                diam = np.fmax(np.hypot(*(p[:, 0] - p[:, 2]).T), np.hypot(*(p[:, 1] - p[:, 3]).T))
                diam = np.where(np.isfinite(diam), diam, 0.0)
                cell_size = np.maximum(cell_size, diam)
                cell_near |= _cell_distance(region, p) <= np.minimum(cell_err, diam) + tolerance_m
        lattice = mesh.node_array()
        lattice_len = np.abs(lattice[seg[:, 0]] - lattice[seg[:, 1]]).max(axis=1)
        seg_ok = seg_near & (seg_err > tolerance_m) & (lattice_len >= 2)
        cell_ok = cell_near & (cell_err > tolerance_m) & (mesh.cell_size(cells) >= 2 if cells else False)
        left = np.r_[
            np.where(seg_near, np.minimum(seg_err, seg_len), 0.0),
            np.where(cell_near, np.minimum(cell_err, cell_size), 0.0),
        ]
        run.max_error_m = float(left.max(initial=0.0))
        # One queue: (error, size, kind, index); kind 0 = segment, 1 = cell.
        queue = [(float(seg_err[i]), float(seg_len[i]), 0, int(i)) for i in np.flatnonzero(seg_ok)]
        queue += [(float(cell_err[i]), float(cell_size[i]), 1, int(i)) for i in np.flatnonzero(cell_ok)]
        probe = [k for k, f in zip(view.leaves, view.cell_face.tolist(), strict=True) if f in to_probe]
        probe = [k for k in probe if mesh.cells[k][3] >= BASE_SIZE and mesh.can_split(k) and k not in cells]
        if not queue and not probe:
            run.converged = True
            break
        queue.sort(key=lambda q: (-q[0], -q[1]))
        planned: set[tuple[int, ...]] = set()
        chosen_seg: list[int] = []
        chosen_cell: list[int] = []
        room = max_nodes - len(mesh.nodes)
        nodes = mesh.nodes
        for k in probe:
            new_nodes = [z for z in mesh.split_nodes(k) if mesh.node(z) is None and z not in planned]
            if len(planned) + len(new_nodes) > room:
                break
            planned.update(new_nodes)
            cells.append(k)
            chosen_cell.append(len(cells) - 1)
        probed.update(to_probe)
        for _err, _size, kind, i in queue:
            if kind == 0:
                za, zb = nodes[seg[i, 0]], nodes[seg[i, 1]]
                new = [tuple((x + y) // 2 for x, y in zip(za, zb, strict=True))]
            else:
                if cells[i] in probe:
                    continue  # split already as a fold probe this round
                new = mesh.split_nodes(cells[i])
            new = [z for z in new if mesh.node(z) is None and z not in planned]
            if len(planned) + len(new) > room:
                break
            planned.update(new)
            (chosen_seg if kind == 0 else chosen_cell).append(i)
        if not chosen_seg and not chosen_cell:
            break
        start = len(mesh.nodes)
        split_cells = [cells[i] for i in chosen_cell]
        corners = mesh.corners(split_cells)
        children = [mesh.split(k, math.inf) for k in split_cells]
        mids = []
        for i in chosen_seg:
            za, zb = nodes[seg[i, 0]], nodes[seg[i, 1]]
            mids.append(mesh.add_node(tuple((x + y) // 2 for x, y in zip(za, zb, strict=True))))
        e_new, n_new, _ = _simulate(model, _to_u(mesh, start, columns, hw, n_parameters), alts)
        run.east_m = np.vstack([run.east_m, e_new])
        run.north_m = np.vstack([run.north_m, n_new])
        for i, m in zip(chosen_seg, mids, strict=True):
            a, b = int(seg[i, 0]), int(seg[i, 1])
            quarter = _deviation(run, m, (a, b)) / 4.0
            seg_error[_key(a, m)] = quarter
            seg_error[_key(m, b)] = quarter
        for k, c4, kids in zip(split_cells, corners, children, strict=True):
            mid = [mesh.add_node(z) for z in mesh.split_nodes(k)]  # made by the split: a look-up
            pairs = ((c4[0], c4[1]), (c4[1], c4[2]), (c4[2], c4[3]), (c4[3], c4[0]))
            devs = [_deviation(run, m, (int(a), int(b))) for m, (a, b) in zip(mid[:4], pairs, strict=True)]
            devs.append(_deviation(run, mid[4], tuple(int(v) for v in c4)))
            for m, (a, b), dv in zip(mid[:4], pairs, devs[:4], strict=True):
                seg_error[_key(int(a), m)] = dv / 4.0
                seg_error[_key(m, int(b))] = dv / 4.0
            for kid in kids:
                mesh.parent_error[kid] = max(devs) / 4.0
        run.rounds.append(
            {
                "segments_halved": len(chosen_seg),
                "cells_split": len(chosen_cell),
                "simulations": len(mesh.nodes) - start,
                "largest_error_m": round(float(run.max_error_m), 3) if math.isfinite(run.max_error_m) else None,
            }
        )
    return run


def _key(a: int, b: int) -> tuple[int, int]:
    """A segment's key: its two node indices, smaller first."""
    return (a, b) if a < b else (b, a)


def _deviation(run: FacesRun, node: int, around: tuple[int, ...]) -> float:
    """Largest distance (any altitude) of a node's crossing from the mean of the nodes ``around`` it.

    ``inf`` where a run failed: the shape there is unknown, so the piece stays a candidate.
    """
    idx = list(around)
    de = run.east_m[node] - run.east_m[idx].mean(axis=0)
    dn = run.north_m[node] - run.north_m[idx].mean(axis=0)
    dev = np.hypot(de, dn)
    return float(dev.max()) if np.all(np.isfinite(dev)) else math.inf


def additive_parameters(
    model: DescentModel,
    names: Sequence[str],
    parameters: Sequence[str],
    altitudes_m: Sequence[float],
    origin_east_m: FloatArray,
    origin_north_m: FloatArray,
    tolerance_m: float,
    seed: int,
) -> tuple[list[str], list[str], FloatArray, dict[str, float]]:
    """Split the job's parameters into meshed ones and additive ones, with each additive one's half vector.

    A parameter k is additive when its effect is the same shift wherever the others are: F(u + t e_k) =
    F(u) + t g_k / h_k. Checked at the box's centre and at ``ADDITIVITY_CORNERS`` random corners of the
    others: at each point u (its k-th coordinate 0) the half vector (F(u + h e_k) - F(u - h e_k)) / 2 and
    the midpoint (F(u + h e_k) + F(u - h e_k)) / 2 - F(u) are measured at every altitude; k is additive
    when the half vectors differ from the centre's little and the midpoints stay close, with no failed
    run: the parameters are taken most additive first while the sum of their deviations stays within
    ``ADDITIVITY_SHARE x tolerance_m`` (their errors add at worst). A horizontal offset (:data:`TRANSLATION_PARAMETERS`)
    passes by physics (CE-5's east offset: 3 mm); a small velocity offset of a tracked state passes
    because drag forgets it within seconds. Additive parameters are swept by their segments (a
    Minkowski sum), not meshed; at least two parameters stay meshed (the least additive ones).

    Returns
    -------
    meshed, additive : lists of names (meshed in job order, additive most additive first)
    half_vectors_m : (K, A, 2) array, at the centre
    deviation_m : the largest measured deviation of every parameter, metres (NaN if a run failed)
    """
    d = len(parameters)
    cols = [list(names).index(n) for n in parameters]
    hw = np.array([float(model.uncertainty[c].half_width) for c in cols])
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x414444]))
    corners = rng.choice([-1.0, 1.0], size=(ADDITIVITY_CORNERS, d)) * hw
    points = np.vstack([np.zeros((1, d)), corners])  # (P, d); row 0 the centre
    rows = []
    for k in range(d):
        base = points.copy()
        base[:, k] = 0.0
        lo, hi = base.copy(), base.copy()
        lo[:, k], hi[:, k] = -hw[k], hw[k]
        rows += [base[1:], lo, hi]
    Z = np.vstack(rows)
    U = np.zeros((len(Z), len(names)))
    U[:, cols] = Z
    east, north, failed = _simulate(model, U, altitudes_m)
    xy = np.stack([east, north], axis=2)  # (R, A, 2)
    P = len(points)
    deviation: dict[str, float] = {}
    vectors: dict[str, FloatArray] = {}
    at = 0
    for name in parameters:
        ref = xy[at : at + P - 1]  # the points themselves (k-th coordinate 0), the centre's known
        lo, hi = xy[at + P - 1 : at + 2 * P - 1], xy[at + 2 * P - 1 : at + 3 * P - 1]
        bad = failed[at : at + 3 * P - 1].any()
        at += 3 * P - 1
        centre = np.concatenate([[np.stack([origin_east_m, origin_north_m], axis=1)], ref])  # (P, A, 2)
        half = 0.5 * (hi - lo)
        mid = 0.5 * (hi + lo) - centre
        dev = max(float(np.max(np.hypot(*(half - half[:1]).transpose(2, 0, 1)))),
                  float(np.max(np.hypot(*mid.transpose(2, 0, 1)))))  # fmt: skip
        deviation[name] = math.nan if bad or not math.isfinite(dev) else round(dev, 4)
        vectors[name] = half[0]
    limit, spent = ADDITIVITY_SHARE * tolerance_m, 0.0
    additive = []
    for n in sorted((n for n in parameters if math.isfinite(deviation[n])), key=lambda n: deviation[n]):
        if spent + deviation[n] > limit:
            break
        additive.append(n)
        spent += deviation[n]
    # Keep the two least additive meshed if everything passed (a box needs a 2-face).
    while d - len(additive) < 2 and additive:
        additive.remove(max(additive, key=lambda n: deviation[n]))
    meshed = [n for n in parameters if n not in additive]
    half_vectors = np.array([vectors[n] for n in additive]).reshape(len(additive), len(altitudes_m), 2)
    return meshed, additive, half_vectors, deviation


def interior_check(
    model: DescentModel,
    tube: RegionTube,
    columns: Sequence[int],
    half_widths: Sequence[float] | FloatArray,
    n_parameters: int,
    n: int,
    seed: int,
) -> list[dict[str, Any]]:
    """Random points inside the box against the traced regions: how far outside any of them falls.

    Returns one entry per job altitude (tube order): points, how many lie more than 1 m outside, the
    largest distance outside in metres.
    """
    import shapely

    if n <= 0:
        return []
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x46414345]))
    U = np.zeros((n, n_parameters))
    U[:, list(columns)] = rng.uniform(-1.0, 1.0, size=(n, len(columns))) * np.asarray(half_widths)
    east, north, _ = _simulate(model, U, tube.altitudes_m)
    out = []
    for a, region in enumerate(tube.regions):
        ok = np.isfinite(east[:, a]) & np.isfinite(north[:, a])
        pts = shapely.points(east[ok, a], north[ok, a])
        d = shapely.distance(region.geometry, pts) if len(pts) else np.zeros(0)
        out.append(
            {
                "altitude_m": region.altitude_m,
                "points": int(ok.sum()),
                "outside_over_1m": int(np.sum(d > 1.0)),
                "max_outside_m": round(float(np.max(d, initial=0.0)), 3),
            }
        )
    return out


def compute_faces_tube(
    case: DescentModel, settings: TubeSettings, progress: Progress | None = None, workers: int | None = None
) -> TubeResult:
    """The faces method end to end in this process: nominal, mesh and refinement, checks, assembly.

    ``workers`` is accepted for the same call as :func:`app.engine.reach.compute_tube` and reported;
    the simulations run in batches on every numba thread of this process.
    """
    from app.engine.reach.assembly import finish_tube

    t0 = time.perf_counter()
    report: Progress = progress if progress is not None else (lambda f, s: None)
    report(0.0, "plan")
    names = [p.name for p in case.uncertainty]
    columns = [names.index(n) for n in settings.parameters]
    hw = np.array([float(case.uncertainty[c].half_width) for c in columns])
    alts = settings.altitudes_m
    east0, north0, failed0 = _simulate(case, np.zeros((1, len(names))), alts)
    if failed0[0] or not (np.all(np.isfinite(east0[0])) and np.all(np.isfinite(north0[0]))):
        raise CaseError("case", "the nominal descent (u = 0) failed or did not cross every job altitude")
    meshed, shifted, shifts, deviation = additive_parameters(
        case, names, settings.parameters, alts, east0[0], north0[0], settings.tolerance_m, settings.seed
    )
    mesh_columns = [names.index(n) for n in meshed]
    mesh_share = 0.6 if settings.mc_n > 0 else 0.95
    run = refine(
        case, mesh_columns, [float(case.uncertainty[c].half_width) for c in mesh_columns], len(names), alts,
        settings.tolerance_m, settings.mesh_budget, lambda f, s: report(0.01 + mesh_share * f, s),
    )  # fmt: skip
    view = MeshView(run.mesh)
    tube = RegionTube.build(view, alts, run.east_m, run.north_m, east0[0], north0[0], shifts)
    check = interior_check(case, tube, columns, hw, len(names), settings.check_n, settings.seed)
    base = 0.01 + mesh_share
    n_failed = int(np.sum(~np.isfinite(run.east_m).all(axis=1)))
    method_metrics = {
        "swept": shifted,
        "additivity_deviation_m": deviation,
        "mesh": {
            "parameters": meshed,
            "faces": len(run.mesh.faces),
            "nodes": len(run.mesh.nodes),
            "base_nodes": base_nodes(len(meshed)),
            "leaf_cells": len(view.leaves),
        },
        "converged": run.converged,
        "largest_error_m": round(run.max_error_m, 3) if math.isfinite(run.max_error_m) else None,
        "rounds": run.rounds,
        "interior_check": check,
        "regions": [
            {"altitude_m": r.altitude_m, "parts": r.n_parts, "holes": r.n_holes} for r in sorted(
                tube.regions, key=lambda r: -r.altitude_m)
        ],
    }  # fmt: skip
    result = finish_tube(
        case,
        settings,
        tube,
        {
            "nominal": 2,
            "additivity_check": additivity_runs(len(settings.parameters)),
            "mesh": len(run.mesh.nodes),
            "interior_check": settings.check_n if check else 0,
        },
        lambda f, s: report(base + (1 - base) * f, s),
        n_failed=n_failed,
        method_metrics=method_metrics,
    )
    return replace(result, wall_time_s=time.perf_counter() - t0, workers=workers or 1)
