"""The grid model (thesis 4.2 "Grid Model"): points on the building surface with a CSR neighbour graph.

``GridModel.from_mesh`` turns an already fine mesh into a grid model (points welded, adjacency from the mesh
edges); :func:`core.grid.node.subdivide_grid` makes one by cutting a building surface by a world lattice.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geom.csr import run_starts
from ..geom.polygon import vector_areas
from ..geom.select import symbol_mask
from ..mesh import Mesh
from .weld import WELD_REL, weld_mesh


@dataclass
class GridModel:
    """Simulation points on the surface.

    Attributes
    ----------
    points : (N, 3) float64 positions (metres, Z up)
    normals : (N, 3) float32 unit normals (area-weighted mean of the adjacent faces)
    symbol : (N,) int32 index into ``symbols`` (the symbol of the point's dominant face)
    symbols : list[str]
    facade : (N,) int64 facade id of the point's dominant face
    indptr : (N + 1,) int64 CSR row pointer of the neighbour graph (undirected, no self loops)
    indices : (E2,) int32 neighbour point indices
    cell_size : float, lattice spacing in metres
    mesh : Mesh, the grid surface itself (faces over these points), for display and rain casting
    """

    points: np.ndarray
    normals: np.ndarray
    symbol: np.ndarray
    symbols: list[str]
    facade: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    cell_size: float
    mesh: Mesh
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of grid points N."""
        return len(self.points)

    def degree(self) -> np.ndarray:
        """(N,) int64 neighbour count per point."""
        return np.diff(self.indptr)

    def select(self, names) -> np.ndarray:
        """(N,) bool mask of points whose symbol is in ``names`` ("*" = all)."""
        return symbol_mask(self.symbol, self.symbols, names)

    @classmethod
    def from_mesh(cls, mesh: Mesh, cell_size: float, weld_tol: float | None = None) -> GridModel:
        """Build a grid model whose points are the (welded) points of ``mesh`` and whose graph is its edges.

        ``weld_tol`` defaults to ``cell_size * WELD_REL``; 0 takes the points as they are (the mesh is
        already welded). Welding is robust: points closer than ``weld_tol / 64`` always merge, whatever
        their position (see :func:`weld_labels`). Point symbol and facade
        come from the adjacent face of largest area (ties: lowest face index).
        """
        tol = cell_size * WELD_REL if weld_tol is None else float(weld_tol)
        m = weld_mesh(mesh, tol) if tol > 0 else _drop_repeated_corners(mesh)
        return _grid_model(cls, m, np.unique(_edge_codes(m)), cell_size)


def _grid_model(cls, m: Mesh, edges: np.ndarray, cell_size: float) -> GridModel:
    """The :class:`GridModel` over the points and faces of ``m`` (welded, no repeated corners), whose graph is
    the sorted unique undirected edge codes ``edges`` (see :func:`_edge_codes`)."""
    n = m.n_points
    a = m.face_points
    # both directions of each edge sorted by (src, dst): the CSR rows
    lo, hi = edges // n, edges % n
    code = np.concatenate([edges, hi * np.int64(n) + lo])
    del lo, hi
    code.sort()
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(code // n, minlength=n), out=indptr[1:])
    dst = (code % n).astype(np.int32)
    del code
    # one Newell pass gives face normals and areas; normals: area-weighted face normals at the points
    cf = m.corner_face()
    newell = np.ascontiguousarray(vector_areas(m.points, m.face_points, m.face_offsets).T)
    fa = 0.5 * np.sqrt(newell[0] ** 2 + newell[1] ** 2 + newell[2] ** 2)
    acc = np.stack([np.bincount(a, weights=newell[k][cf], minlength=n) for k in range(3)])
    ln = np.sqrt(acc[0] ** 2 + acc[1] ** 2 + acc[2] ** 2)
    normals = (acc / np.where(ln > 0, ln, 1.0)).T.astype(np.float32)
    # symbol and facade of the dominant face; a point whose faces agree on both takes any of them
    dom = _dominant_face(a, cf, fa, n, _facade_code(m))
    return cls(m.points.copy(), normals, m.symbol[dom].astype(np.int32), list(m.symbols),
               m.facade[dom].astype(np.int64), indptr, dst, float(cell_size), m)


def _drop_repeated_corners(mesh: Mesh) -> Mesh:
    """``mesh.drop_repeated_corners()``, or ``mesh`` itself when it has no repeated corner, no face with
    fewer than three corners and no unused point (checked without building a new mesh)."""
    fp = mesh.face_points
    used = np.zeros(mesh.n_points, dtype=bool)
    used[fp] = True
    if (mesh.n_faces == 0 or mesh.face_sizes().min() >= 3) and used.all() and not (fp == fp[mesh.next_corner()]).any():
        return mesh
    return mesh.drop_repeated_corners()


def _facade_code(mesh: Mesh) -> np.ndarray | None:
    """(F,) int64 equal for faces with equal (symbol, facade), or None when the facade ids are too large."""
    if mesh.n_faces == 0:
        return None
    lo, hi = int(mesh.facade.min()), int(mesh.facade.max())
    ns = max(len(mesh.symbols), 1)
    if (hi - lo + 1) * ns >= 2 ** 62:
        return None
    return (mesh.facade - lo) * ns + mesh.symbol


def _dominant_face(point: np.ndarray, face: np.ndarray, area: np.ndarray, n: int,
                   same: np.ndarray | None = None) -> np.ndarray:
    """(n,) int64: for each point the face of largest ``area`` among its corners, ties to the lowest index.

    point, face : (C,) int64 point and face of each corner; area : (F,) float64. With ``same`` (F,) int64,
    faces of equal ``same`` are interchangeable: a point whose faces all have one value gets any of them
    (only the other points are ranked). A point no corner uses gets face 0. The corners are grouped by
    point with one sort of an int64 key (point, corner)."""
    dom = np.zeros(n, dtype=np.int64)
    if len(point) == 0:
        return dom
    if same is not None:
        dom[point] = face  # any face of each point
        code = same[face]
        mixed = np.zeros(n, dtype=bool)
        mixed[point[code != same[dom[point]]]] = True
        del code
        sel = np.flatnonzero(mixed[point])
        point, face = point[sel], face[sel]
        if len(point) == 0:
            return dom
    n_c = len(point)
    if n * n_c < 2 ** 62:
        order = np.sort(point * np.int64(n_c) + np.arange(n_c, dtype=np.int64)) % n_c
    else:
        order = np.argsort(point, kind="stable")
    p, f = point[order], face[order]
    run = run_starts(p)
    starts = np.flatnonzero(run)
    fa = area[f]
    best = np.maximum.reduceat(fa, starts)
    lowest = np.minimum.reduceat(np.where(fa == best[np.cumsum(run) - 1], f, np.iinfo(np.int64).max), starts)
    dom[p[starts]] = lowest
    return dom


def _edge_codes(mesh: Mesh) -> np.ndarray:
    """(C,) int64 code ``min * P + max`` of the undirected edge from each corner to the next."""
    fp = mesh.face_points
    nxt = fp[mesh.next_corner()]
    return np.minimum(fp, nxt) * np.int64(mesh.n_points) + np.maximum(fp, nxt)
