"""Grid state → model points by spatial lookup (thesis 4.3, Houdini's Attribute Transfer).

The grid points are hashed into a uniform lattice of cubes (sort by cell key, ``searchsorted`` over the
unique keys). A query looks at the 2×2×2 block of cubes that covers the cube of half-width ``s/2``
around it: every grid point within ``s/2`` lies in that block, so when the closest candidate found is
within ``s/2`` it is the exact nearest neighbour. Queries that are not resolved (off the surface, far
from any grid point) retry with cubes twice as large, a handful of levels at most. Every step is numpy
over all queries of a level; the only Python loops run over levels and over memory-bounded chunks.
"""

from __future__ import annotations

import numpy as np

from ..errors import GeometryError
from ..grid import GridModel

_CHUNK_QUERIES = 1 << 15  # queries per chunk: temporaries of a few MB, reused between chunks
_FIRST_LEVEL_SCALE = 1.0  # level-0 cube side in cell sizes


class PointHash:
    """A uniform-cube hash of fixed points for exact nearest-neighbour queries.

    Parameters
    ----------
    points : (N, 3) float64 (converted) — the points to search among; N >= 1
    cell : float > 0, the level-0 cube side in metres (typically the grid's ``cell_size``)
    """

    def __init__(self, points: np.ndarray, cell: float) -> None:
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        if len(pts) == 0:
            raise GeometryError("cannot look up points in an empty grid (0 grid points)")
        if not np.all(np.isfinite(pts)):
            raise GeometryError("grid points must be finite")
        if not (cell > 0.0 and np.isfinite(cell)):
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            cell = float(max(np.max(hi - lo), 1e-9) / max(len(pts), 1) ** (1.0 / 3.0))
        self.points = pts
        self.cell = float(cell)
        self.origin = pts.min(axis=0)
        self.extent = float(np.max(pts.max(axis=0) - self.origin))
        self._levels: dict[int, tuple] = {}

    @property
    def n(self) -> int:
        """Number of hashed points N."""
        return len(self.points)

    def _level(self, level: int) -> tuple:
        """(side, dims (3,), unique cell keys (U,), their starts and counts (U,) into the sorted points,
        sorted points (3, N), original index of each sorted point (N,)) of one level."""
        tab = self._levels.get(level)
        if tab is None:
            side = self.cell * (2.0 ** level)
            cells = np.floor((self.points - self.origin) / side).astype(np.int64)
            dims = cells.max(axis=0) + 1
            key = cells[:, 0] + dims[0] * (cells[:, 1] + dims[1] * cells[:, 2])
            order = np.argsort(key, kind="stable")
            ks = key[order]
            first = np.ones(len(ks), dtype=bool)
            first[1:] = ks[1:] != ks[:-1]
            starts = np.flatnonzero(first)
            counts = np.diff(np.append(starts, len(ks)))
            spts = np.ascontiguousarray(np.take(self.points, order, axis=0).T)  # (3, N): one array per axis
            tab = (side, dims, ks[starts], starts, counts, spts, order)
            self._levels[level] = tab
        return tab

    def nearest(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact nearest hashed point of each query.

        Parameters
        ----------
        queries : (M, 3) float, finite

        Returns
        -------
        index : (M,) int64 index into the hashed points (ties: the first found, deterministic)
        dist : (M,) float64 Euclidean distance to it
        """
        q = np.ascontiguousarray(queries, dtype=np.float64).reshape(-1, 3)
        m = len(q)
        index = np.full(m, -1, dtype=np.int64)
        dist2 = np.full(m, np.inf)
        if m == 0:
            return index, np.zeros(0)
        if not np.all(np.isfinite(q)):
            raise GeometryError("points to look up must be finite (found NaN or inf)")
        todo = np.arange(m, dtype=np.int64)
        level = 0
        while True:
            sub = q if level == 0 else np.take(q, todo, axis=0)
            side = self._level(level)[0]
            qo, found_i, found_d2, radius = self._query_level(level, sub)
            rows = todo[qo]  # query of each sorted result
            if level == 0:
                index[rows] = found_i
                dist2[rows] = found_d2
            else:
                better = found_d2 < dist2[rows]
                index[rows[better]] = found_i[better]
                dist2[rows[better]] = found_d2[better]
            open_ = dist2[rows] > radius * radius
            if not open_.any() or side * 0.5 >= self._reach(sub):
                break
            todo = rows[open_]
            level += 1
        return index, np.sqrt(dist2)

    def _reach(self, q: np.ndarray) -> float:
        """An upper bound of the distance from any of ``q`` to any hashed point."""
        lo = np.minimum(q.min(axis=0), self.origin)
        hi = np.maximum(q.max(axis=0), self.origin + self.extent)
        return float(np.linalg.norm(hi - lo))

    def _query_level(self, level: int, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Closest candidate in the 2×2×2 block of cubes around each query.

        Returns ``(qo, index, d2, radius)``, the last three in the visiting order ``qo`` (M,) int64:
        index (M,) int64 of the closest candidate or −1, d² (M,) float64 (inf when none) and radius
        (M,) float64 — every hashed point closer to the query than ``radius`` lies in its block, so a
        candidate within it is exact.
        Queries are visited in cell order (searchsorted and gathers then walk memory forward) and in
        chunks small enough that temporaries stay small and are reused between chunks.
        """
        side, dims, uniq, starts, counts, spts, order = self._level(level)
        m = len(q)
        top = dims - 1
        qkey = np.empty(m, np.int64)
        for lo in range(0, m, _CHUNK_QUERIES):
            c = np.floor((q[lo:lo + _CHUNK_QUERIES] - self.origin) / side - 0.5).astype(np.int64)
            np.clip(c, 0, top, out=c)
            qkey[lo:lo + _CHUNK_QUERIES] = c[:, 0] + dims[0] * (c[:, 1] + dims[1] * c[:, 2])
        qo = np.argsort(qkey)  # block order: the row keys searched below then increase
        del qkey
        res_i = np.empty(m, dtype=np.int64)
        res_d2 = np.empty(m)
        radius = np.empty(m)
        for lo in range(0, m, _CHUNK_QUERIES):
            hi = min(lo + _CHUNK_QUERIES, m)
            self._block(np.take(q, qo[lo:hi], axis=0), side, dims, uniq, starts, counts, spts,
                        res_i[lo:hi], res_d2[lo:hi], radius[lo:hi])
        found = res_i >= 0
        res_i[found] = order[res_i[found]]
        return qo, res_i, res_d2, radius

    def _block(self, q: np.ndarray, side: float, dims: np.ndarray, uniq: np.ndarray, starts: np.ndarray,
               counts: np.ndarray, spts: np.ndarray, out_i: np.ndarray, out_d2: np.ndarray,
               out_r: np.ndarray) -> None:
        """Nearest candidate (index into the sorted points, d²) and guaranteed radius of a chunk of
        queries (m, 3), written into ``out_i``, ``out_d2``, ``out_r`` (m,) each."""
        m = len(q)
        top = dims - 1
        rel = (q - self.origin) / side
        base_f = np.floor(rel - 0.5)  # the block is cells base and base + 1 on each axis
        rel -= base_f  # position inside the block, in [0.5, 1.5) per axis
        rel -= 1.0
        np.abs(rel, out=rel)
        np.multiply(1.0 - np.maximum(np.maximum(rel[:, 0], rel[:, 1]), rel[:, 2]), side, out=out_r)
        base = base_f.astype(np.int64)
        x0 = np.maximum(base[:, 0], 0)
        two = (base[:, 0] >= 0) & (base[:, 0] < top[0])  # both x-cells of the row exist
        ok_x = (base[:, 0] >= -1) & (base[:, 0] <= top[0])
        nu = len(uniq)
        rs = np.empty((4, m), np.int64)
        rc = np.empty((4, m), np.int64)
        for c, (j, k) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):  # the four x-rows of the block
            y = base[:, 1] + j
            z = base[:, 2] + k
            ok = ok_x & (y >= 0) & (y <= top[1]) & (z >= 0) & (z <= top[2])
            key0 = x0 + dims[0] * (y + dims[1] * z)
            p = np.minimum(np.searchsorted(uniq, key0), nu - 1)
            p1 = np.minimum(p + 1, nu - 1)
            hit0 = ok & (uniq[p] == key0)
            # the second cell of the row follows the first in the sorted keys when present
            key1 = key0 + 1
            hit1 = ok & two & np.where(hit0, uniq[p1] == key1, uniq[p] == key1)
            p_second = np.where(hit0, p1, p)
            rs[c] = np.where(hit0, starts[p], starts[p_second])
            rc[c] = np.where(hit0, counts[p], 0) + np.where(hit1, counts[p_second], 0)
        out_i.fill(-1)
        out_d2.fill(np.inf)
        cc = rc.T.ravel()  # query-major: the candidates of one query are contiguous
        nz = cc > 0
        cc = cc[nz]
        total = int(cc.sum())
        if total == 0:
            return
        cs = rs.T.ravel()[nz]
        owner = np.repeat(np.flatnonzero(nz) // 4, cc)
        cand = np.arange(total, dtype=np.int64) + np.repeat(cs - (np.cumsum(cc) - cc), cc)
        d2 = np.zeros(total)
        for axis in range(3):
            dx = np.take(spts[axis], cand)
            dx -= np.take(q[:, axis], owner)
            dx *= dx
            d2 += dx
        per = np.bincount(owner, minlength=m)
        rows = np.flatnonzero(per)
        best = np.minimum.reduceat(d2, (np.cumsum(per) - per)[rows])
        hits = np.flatnonzero(d2 == np.repeat(best, per[rows]))
        keep = np.ones(len(hits), dtype=bool)
        keep[1:] = owner[hits[1:]] != owner[hits[:-1]]
        chosen = hits[keep]
        out_i[owner[chosen]] = cand[chosen]
        out_d2[owner[chosen]] = d2[chosen]


def grid_hash(grid: GridModel) -> PointHash:
    """The lookup structure of a grid's points (build once, query many times)."""
    return PointHash(grid.points, grid.cell_size * _FIRST_LEVEL_SCALE)


def nearest_grid_points(grid: GridModel | PointHash, points: np.ndarray) -> np.ndarray:
    """(M,) int64 index of the grid point nearest to each of ``points`` (M, 3) float."""
    h = grid if isinstance(grid, PointHash) else grid_hash(grid)
    return h.nearest(points)[0]


def transfer_to_points(grid: GridModel | PointHash, values: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The grid state onto arbitrary points by nearest grid point (vectorized, exact).

    Parameters
    ----------
    grid : GridModel (or a prebuilt :class:`PointHash` of its points)
    values : (N,) or (N, K) array over the grid points (any dtype; float32 state layers)
    points : (M, 3) float positions, e.g. the procedural model's vertices

    Returns
    -------
    (M,) or (M, K) array of ``values``' dtype: the value of each point's nearest grid point.
    """
    h = grid if isinstance(grid, PointHash) else grid_hash(grid)
    values = np.asarray(values)
    if values.ndim == 0 or len(values) != h.n:
        got = values.shape if values.ndim else "a scalar"
        raise GeometryError(f"values to transfer must have one row per grid point ({h.n}); got shape {got}")
    return values[h.nearest(points)[0]]
