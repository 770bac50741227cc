"""The 2-skeleton of the decision box as a refinable mesh: the parameter-space half of the ``faces`` method.

The decision box is normalised to [-1, 1]^d and put on an integer lattice (coordinate k / ``LATTICE``),
so that a node is a tuple of ints and a node shared by two faces or two cells is the same node, found
by its key. A **2-face** frees two axes (i, j) and pins every other axis at -1 or +1: a d-box has
C(d, 2) 2^(d-2) of them (240 for six parameters). Each face is covered by square **cells** (a quadtree:
a split makes four children and at most five new nodes: four edge midpoints and the centre).

Nothing here simulates or knows metres: :mod:`app.engine.reach.faces` maps the nodes through the
model and decides which cells to split; :mod:`app.engine.region` turns the mapped mesh into regions.

Conformity: a cell next to a finer neighbour has nodes in the middle of its edges ("hanging" nodes).
:meth:`FaceMesh.cell_triangles` fans each cell from its lower-left corner over *every* node on its
perimeter, so the triangles of neighbouring cells share those nodes and their images leave no gap
(a triangle that is flat in parameter space, a corner and two nodes on one edge, covers in the
plane the sliver between the coarse cell's chord and the fine cells' polyline).
"""

from __future__ import annotations

import bisect
import itertools
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

IntArray = NDArray[np.int64]

#: Lattice units per half side of the box: pieces can be halved down to 1/4096 of a half width
#: (0.04 degree of CE-5's 15-degree wind-direction half width: far below any tolerance it refines to).
LATTICE = 1 << 12


@dataclass(frozen=True)
class Face:
    """One 2-face: free axes ``i < j`` and the lattice value (+-LATTICE) of every other axis."""

    i: int
    j: int
    fixed: tuple[tuple[int, int], ...]

    def point(self, s: int, t: int, d: int) -> tuple[int, ...]:
        """The lattice node at face coordinates (s, t)."""
        z = [0] * d
        for axis, value in self.fixed:
            z[axis] = value
        z[self.i], z[self.j] = s, t
        return tuple(z)


@dataclass
class _Lines:
    """The nodes of one face by lattice line: ``rows[t]`` sorted s values, ``cols[s]`` sorted t values."""

    rows: dict[int, list[int]] = field(default_factory=dict)
    cols: dict[int, list[int]] = field(default_factory=dict)

    def add(self, s: int, t: int) -> None:
        row = self.rows.setdefault(t, [])
        k = bisect.bisect_left(row, s)
        if k == len(row) or row[k] != s:
            row.insert(k, s)
        col = self.cols.setdefault(s, [])
        k = bisect.bisect_left(col, t)
        if k == len(col) or col[k] != t:
            col.insert(k, t)

    def on_row(self, t: int, lo: int, hi: int) -> list[int]:
        """s values of the nodes on row t with lo <= s <= hi, ascending."""
        row = self.rows.get(t, [])
        return row[bisect.bisect_left(row, lo) : bisect.bisect_right(row, hi)]

    def on_col(self, s: int, lo: int, hi: int) -> list[int]:
        """t values of the nodes on column s with lo <= t <= hi, ascending."""
        col = self.cols.get(s, [])
        return col[bisect.bisect_left(col, lo) : bisect.bisect_right(col, hi)]


class FaceMesh:
    """The refinable quadtree mesh of every 2-face of the d-box.

    Parameters
    ----------
    d : int
        Decision parameters (at least 2).
    base_cells : int
        Cells per side of every face at the start (a power of two: 2 gives 3 x 3 nodes per face).

    Attributes
    ----------
    faces : list of Face
    nodes : list of tuple of int
        Lattice coordinates of every node, in creation order (the node index).
    cells : list of tuple (face, s0, t0, size)
        Every cell ever made; ``leaf[k]`` says whether cell k is current (not split).
    parent_error : list of float
        Per cell, the error estimate its parent left it (``inf`` for a base cell), metres.
    """

    def __init__(self, d: int, base_cells: int = 2) -> None:
        if d < 2:
            raise ValueError("a face mesh needs at least two parameters")
        if base_cells < 1 or base_cells & (base_cells - 1) or base_cells > LATTICE:
            raise ValueError("base_cells must be a power of two")
        self.d = d
        self.faces: list[Face] = []
        self._face_index: dict[tuple[int, int, tuple[tuple[int, int], ...]], int] = {}
        for i, j in itertools.combinations(range(d), 2):
            others = [k for k in range(d) if k not in (i, j)]
            for signs in itertools.product((-LATTICE, LATTICE), repeat=d - 2):
                fixed = tuple(zip(others, signs, strict=True))
                self._face_index[(i, j, fixed)] = len(self.faces)
                self.faces.append(Face(i, j, fixed))
        self._lines = [_Lines() for _ in self.faces]
        self.nodes: list[tuple[int, ...]] = []
        self._node_index: dict[tuple[int, ...], int] = {}
        self.cells: list[tuple[int, int, int, int]] = []
        self.leaf: list[bool] = []
        self.parent_error: list[float] = []
        size = 2 * LATTICE // base_cells
        for f in range(len(self.faces)):
            for a in range(base_cells):
                for b in range(base_cells):
                    self._new_cell(f, -LATTICE + a * size, -LATTICE + b * size, size, float("inf"))

    # -- nodes -------------------------------------------------------------------------------------

    def add_node(self, z: tuple[int, ...]) -> int:
        """Index of node z, made (and put on every face that contains it) if it does not exist."""
        idx = self._node_index.get(z)
        if idx is not None:
            return idx
        idx = len(self.nodes)
        self._node_index[z] = idx
        self.nodes.append(z)
        # Every face that contains z: the free axes of z (strictly inside) must be among the face's two.
        free = [k for k in range(self.d) if abs(z[k]) != LATTICE]
        for i, j in itertools.combinations(range(self.d), 2):
            if any(k not in (i, j) for k in free):
                continue
            fixed = tuple((k, z[k]) for k in range(self.d) if k not in (i, j))
            self._lines[self._face_index[(i, j, fixed)]].add(z[i], z[j])
        return idx

    def node(self, z: tuple[int, ...]) -> int | None:
        """Index of a node, None if it does not exist."""
        return self._node_index.get(z)

    def node_array(self) -> IntArray:
        """(N, d) lattice coordinates of every node."""
        return np.array(self.nodes, dtype=np.int64).reshape(len(self.nodes), self.d)

    def unit_coordinates(self, start: int = 0) -> NDArray[np.float64]:
        """(N - start, d) node coordinates in [-1, 1] (units of the half widths)."""
        return self.node_array()[start:].astype(np.float64) / LATTICE

    # -- cells -------------------------------------------------------------------------------------

    def _new_cell(self, f: int, s0: int, t0: int, size: int, error: float) -> None:
        face = self.faces[f]
        for s, t in ((s0, t0), (s0 + size, t0), (s0 + size, t0 + size), (s0, t0 + size)):
            self.add_node(face.point(s, t, self.d))
        self.cells.append((f, s0, t0, size))
        self.leaf.append(True)
        self.parent_error.append(error)

    def leaves(self) -> list[int]:
        """Indices of the current cells."""
        return [k for k, is_leaf in enumerate(self.leaf) if is_leaf]

    def corners(self, cells: list[int]) -> IntArray:
        """(C, 4) node indices of the cells' corners, counter-clockwise from the lower left."""
        out = np.empty((len(cells), 4), dtype=np.int64)
        for r, k in enumerate(cells):
            f, s0, t0, h = self.cells[k]
            face = self.faces[f]
            for c, (s, t) in enumerate(((s0, t0), (s0 + h, t0), (s0 + h, t0 + h), (s0, t0 + h))):
                out[r, c] = self._node_index[face.point(s, t, self.d)]
        return out

    def split_nodes(self, k: int) -> list[tuple[int, ...]]:
        """The five nodes a split of cell k needs (edge midpoints, centre); some may exist already."""
        f, s0, t0, h = self.cells[k]
        m = h // 2
        face = self.faces[f]
        return [
            face.point(s, t, self.d)
            for s, t in ((s0 + m, t0), (s0 + h, t0 + m), (s0 + m, t0 + h), (s0, t0 + m), (s0 + m, t0 + m))
        ]

    def can_split(self, k: int) -> bool:
        return self.leaf[k] and self.cells[k][3] >= 2

    def split(self, k: int, child_error: float) -> list[int]:
        """Split cell k into four children that carry ``child_error``; returns their indices."""
        if not self.can_split(k):
            raise ValueError(f"cell {k} cannot be split")
        f, s0, t0, h = self.cells[k]
        m = h // 2
        self.leaf[k] = False
        first = len(self.cells)
        for ds, dt in ((0, 0), (m, 0), (m, m), (0, m)):
            self._new_cell(f, s0 + ds, t0 + dt, m, child_error)
        return list(range(first, first + 4))

    # -- what the region code needs ----------------------------------------------------------------

    def face_loop(self, f: int) -> IntArray:
        """Node indices around face f's perimeter, counter-clockwise in (s, t), not closed."""
        lines, face, L = self._lines[f], self.faces[f], LATTICE
        pts = [(s, -L) for s in lines.on_row(-L, -L, L)[:-1]]
        pts += [(L, t) for t in lines.on_col(L, -L, L)[:-1]]
        pts += [(s, L) for s in reversed(lines.on_row(L, -L, L)[1:])]
        pts += [(-L, t) for t in reversed(lines.on_col(-L, -L, L)[1:])]
        return np.array([self._node_index[face.point(s, t, self.d)] for s, t in pts], dtype=np.int64)

    def cell_triangles(self, k: int) -> IntArray:
        """(T, 3) node indices: cell k fanned from its lower-left corner over every node on its perimeter."""
        f, s0, t0, h = self.cells[k]
        lines, face = self._lines[f], self.faces[f]
        ring = [(s, t0) for s in lines.on_row(t0, s0, s0 + h)[:-1]]
        ring += [(s0 + h, t) for t in lines.on_col(s0 + h, t0, t0 + h)[:-1]]
        ring += [(s, t0 + h) for s in reversed(lines.on_row(t0 + h, s0, s0 + h)[1:])]
        ring += [(s0, t) for t in reversed(lines.on_col(s0, t0, t0 + h)[1:])]
        idx = [self._node_index[face.point(s, t, self.d)] for s, t in ring]
        # ring[0] is the lower-left corner: triangles (corner, v_m, v_m+1) over the rest of the ring.
        return np.array([(idx[0], idx[m], idx[m + 1]) for m in range(1, len(idx) - 1)], dtype=np.int64)

    def face_of_cell(self, cells: list[int]) -> IntArray:
        return np.array([self.cells[k][0] for k in cells], dtype=np.int64)

    def cell_size(self, cells: list[int]) -> IntArray:
        return np.array([self.cells[k][3] for k in cells], dtype=np.int64)
