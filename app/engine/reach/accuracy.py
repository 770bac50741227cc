"""How well a traced region matches a reference the method did not produce (issue 11's three figures).

A reference is a set of reachable points (crossings of parameter vectors) and a reference region
(the reachable set as a geometry: an analytic image, or the union of the mapped triangles of a dense
uniform grid over every 2-face). :func:`accuracy_figures` reports, for one altitude:

* ``outside_share`` and ``max_outside_m``: the share of reference points farther than
  ``outside_m`` outside the region, and the largest distance of any reference point outside it;
* ``missed_share``: the share of the reference region's area that the region does not cover;
* ``unreachable_share``: the share of the region's area farther than ``outside_m`` from the
  reference region (area the region claims that nothing reaches).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from app.engine.reach.model import FloatArray

#: The distance the figures are judged at, metres (issue 11: "more than 10 m outside").
OUTSIDE_M = 10.0


def accuracy_figures(
    region: Any, points_xy: FloatArray, reference: Any, outside_m: float = OUTSIDE_M
) -> dict[str, float]:
    """The three figures of a region (shapely geometry, metres) against reference points and region."""
    import shapely

    pts = np.asarray(points_xy, dtype=np.float64)
    pts = pts[np.isfinite(pts).all(axis=1)]
    dist = shapely.distance(region, shapely.points(pts)) if len(pts) else np.zeros(0)
    ref_area = float(reference.area)
    area = float(region.area)
    missed = float(reference.difference(region).area) / ref_area if ref_area > 0 else 0.0
    unreachable = float(region.difference(reference.buffer(outside_m)).area) / area if area > 0 else 0.0
    return {
        "points": len(pts),
        "outside_share": float(np.mean(dist > outside_m)) if len(pts) else 0.0,
        "max_outside_m": float(np.max(dist, initial=0.0)),
        "missed_share": missed,
        "unreachable_share": unreachable,
        "area_m2": area,
        "reference_area_m2": ref_area,
    }


def grid_reference(
    model: Any,
    columns: list[int],
    half_widths: FloatArray,
    n_parameters: int,
    altitudes_m: list[float],
    cells: list[int],
    n_interior: int = 0,
    seed: int = 0,
) -> tuple[FloatArray, FloatArray, list[Any]]:
    """A dense reference of a model: every 2-face of the box on a uniform grid, plus random interior points.

    Independent of the faces method's choices: a uniform grid (no refinement, no error estimate, every
    parameter meshed, translations included) with ``cells[k]`` cells along parameter k on every face
    (a finer count along a parameter whose effect turns, such as the wind direction, keeps the
    grid's chords close to its arcs), all simulated; the reference region at each altitude is the
    union of the grid's mapped triangles (two per cell, whatever the fold). Returns the crossings
    (N, A) east and north of the grid and interior points together, and the reference region per
    altitude.
    """
    import itertools

    import shapely

    from app.engine.reach.model import _simulate

    d = len(columns)
    ticks = [np.linspace(-1.0, 1.0, c + 1) for c in cells]
    keys: dict[tuple[float, ...], int] = {}
    rows: list[tuple[float, ...]] = []
    quads: list[tuple[int, int, int, int]] = []

    def node(z: tuple[float, ...]) -> int:
        k = keys.get(z)
        if k is None:
            k = keys[z] = len(rows)
            rows.append(z)
        return k

    for i, j in itertools.combinations(range(d), 2):
        others = [k for k in range(d) if k not in (i, j)]
        for signs in itertools.product((-1.0, 1.0), repeat=d - 2):
            base = [0.0] * d
            for k, v in zip(others, signs, strict=True):
                base[k] = v

            def at(a: int, b: int, base: list[float] = base, i: int = i, j: int = j) -> int:
                z = list(base)
                z[i], z[j] = float(ticks[i][a]), float(ticks[j][b])
                return node(tuple(z))

            for a in range(cells[i]):
                for b in range(cells[j]):
                    quads.append((at(a, b), at(a + 1, b), at(a + 1, b + 1), at(a, b + 1)))
    Z = np.array(rows)
    if n_interior:
        Z = np.vstack([Z, np.random.default_rng(seed).uniform(-1.0, 1.0, size=(n_interior, d))])
    U = np.zeros((len(Z), n_parameters))
    U[:, columns] = Z * np.asarray(half_widths)
    east, north, _ = _simulate(model, U, altitudes_m)
    q = np.array(quads)
    regions = []
    for a in range(len(altitudes_m)):
        xy = np.column_stack([east[:, a], north[:, a]])
        tris = np.concatenate([xy[q[:, [0, 1, 2]]], xy[q[:, [0, 2, 3]]]])
        ok = np.isfinite(tris).all(axis=(1, 2))
        tris = tris[ok]
        area = (tris[:, 1, 0] - tris[:, 0, 0]) * (tris[:, 2, 1] - tris[:, 0, 1]) - (tris[:, 1, 1] - tris[:, 0, 1]) * (
            tris[:, 2, 0] - tris[:, 0, 0]
        )
        tris = tris[np.abs(area) > 0]
        polys = shapely.polygons(np.concatenate([tris, tris[:, :1]], axis=1))
        regions.append(shapely.union_all(polys))
    return east, north, regions
