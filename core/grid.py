"""The grid model (thesis 4.2 "Grid Model"): points on the building surface with a CSR neighbour graph.

``GridModel.from_mesh`` turns an already fine mesh into a grid model (points welded, adjacency from
the mesh edges); ``subdivide_grid`` (thesis 5.3.1) first cuts a building surface by a world lattice.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .mesh import Mesh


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
        if isinstance(names, str):
            names = [names]
        names = list(names)
        if "*" in names:
            return np.ones(self.n, dtype=bool)
        ids = [self.symbols.index(s) for s in names if s in self.symbols]
        return np.isin(self.symbol, np.array(ids, dtype=np.int32))

    @classmethod
    def from_mesh(cls, mesh: Mesh, cell_size: float, weld_tol: float | None = None) -> GridModel:
        """Build a grid model whose points are the (welded) points of ``mesh`` and whose graph is its edges.

        ``weld_tol`` defaults to ``cell_size * 1e-4``. Point symbol and facade come from the adjacent
        face of largest area (ties: lowest face index).
        """
        tol = cell_size * 1e-4 if weld_tol is None else weld_tol
        m = mesh.weld(tol)
        n = m.n_points
        e = m.edges()
        src = np.concatenate([e[:, 0], e[:, 1]])
        dst = np.concatenate([e[:, 1], e[:, 0]])
        order = np.lexsort((dst, src))
        src, dst = src[order], dst[order]
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(src, minlength=n), out=indptr[1:])
        # normals: area-weighted face normals accumulated to points
        fn = m.normals()
        fa = m.areas()
        cf = m.corner_face()
        acc = np.zeros((n, 3))
        np.add.at(acc, m.face_points, fn[cf] * fa[cf, None])
        ln = np.linalg.norm(acc, axis=1, keepdims=True)
        normals = np.divide(acc, ln, out=np.zeros_like(acc), where=ln > 0).astype(np.float32)
        # dominant face per point: largest area, then lowest index
        key = np.lexsort((cf, -fa[cf], m.face_points))
        pts_sorted = m.face_points[key]
        first = np.ones(len(key), dtype=bool)
        first[1:] = pts_sorted[1:] != pts_sorted[:-1]
        dom = np.zeros(n, dtype=np.int64)
        dom[pts_sorted[first]] = cf[key][first]
        return cls(m.points.copy(), normals, m.symbol[dom].astype(np.int32), list(m.symbols),
                   m.facade[dom].astype(np.int64), indptr, dst.astype(np.int32), float(cell_size), m)
