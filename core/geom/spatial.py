"""Spatial hashes of fixed points: :class:`BoxHash` answers box queries (every point inside each box),
:class:`NearestHash` the exact nearest point of each query.

:class:`BoxHash` sorts the points by the hash of their cube of side ``h`` and looks the cubes a box covers up
in the sorted hashes (:func:`hash_cell` picks ``h`` for a set of boxes).

:class:`NearestHash` finds the exact nearest point, vectorized, in two stages:

1. A uniform-cube hash of the points (sorted by cell key; ``searchsorted`` over the unique keys).
   A query scans the 2×2×2 block of cubes around it: every point closer than the distance from
   the query to the block's boundary (at least half a cube) lies in the block, so a candidate within
   that radius is the exact answer. Model points on or near the surface resolve here, with a handful of
   candidates each; a second pass with cubes twice as large catches most of the rest.
2. Queries still open (far from every point: a model part the grid does not cover) descend an
   implicit octree built over the occupied cubes: (query, cell) pairs are expanded level by level and
   pruned when the cell's box is farther than the best distance known (the distance to a point of some
   cell), so the cost grows with the distance, not with the size of the surface.

Every step is numpy over all pairs of a level; Python loops run over levels and memory-bounded chunks.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from ..errors import GeometryError
from .csr import local_index, ranges
from .hashing import hash_rows

_CHUNK_QUERIES = 1 << 15  # queries per chunk: temporaries of a few MB, reused between chunks
_MAX_PAIRS = 1 << 22  # (query, cell) pairs of one descent step before the queries are split
_SLACK = 1e-9  # relative slack of the pruning test against rounding at cube boundaries


class BoxHash:
    """A uniform hash grid over points for box queries: every (box, point) pair with the point in the box.

    points : (N, 3) float64; h : cell size of the hash (metres).
    """

    def __init__(self, points: np.ndarray, h: float) -> None:
        self.points = np.asarray(points, dtype=np.float64)
        self.h = float(h)
        hv = hash_rows(np.floor(self.points / self.h).astype(np.int64))
        self.order = np.argsort(hv, kind="stable")
        self.sorted = hv[self.order]

    def pairs(self, lo: np.ndarray, hi: np.ndarray, max_pairs: int = 1 << 22) -> Iterator[tuple[np.ndarray,
                                                                                                 np.ndarray]]:
        """Yield ``(box (K,) int64, point (K,) int64)`` chunks of the pairs with ``lo <= point <= hi``.

        lo, hi : (M, 3) float64 box corners. Each chunk holds at most about ``max_pairs`` candidate pairs;
        a pair may (rarely, on a hash collision) be yielded twice.
        """
        lo = np.asarray(lo, dtype=np.float64).reshape(-1, 3)
        hi = np.asarray(hi, dtype=np.float64).reshape(-1, 3)
        if len(lo) == 0 or len(self.points) == 0:
            return
        k0 = np.floor(lo / self.h).astype(np.int64)
        ext = np.maximum(np.floor(hi / self.h).astype(np.int64) - k0 + 1, 0)
        ncell = ext.prod(axis=1)
        csum = np.cumsum(ncell)
        b0 = 0
        while b0 < len(lo):
            base = csum[b0 - 1] if b0 else 0
            b1 = max(int(np.searchsorted(csum, base + max_pairs, side="right")), b0 + 1)
            yield from self._pairs_of(np.arange(b0, b1), k0, ext, ncell, lo, hi, max_pairs)
            b0 = b1

    def _pairs_of(self, boxes, k0, ext, ncell, lo, hi, max_pairs):
        nc = ncell[boxes]
        b = np.repeat(boxes, nc)
        local = local_index(nc)
        ey, ez = ext[b, 1], ext[b, 2]
        cell = k0[b] + np.stack([local // (ey * ez), (local // ez) % ey, local % ez], axis=1)
        hv = hash_rows(cell)
        left = np.searchsorted(self.sorted, hv, side="left")
        cnt = np.searchsorted(self.sorted, hv, side="right") - left
        keep = cnt > 0
        b, left, cnt = b[keep], left[keep], cnt[keep]
        ccum = np.cumsum(cnt)
        c0 = 0
        while c0 < len(cnt):
            base = ccum[c0 - 1] if c0 else 0
            c1 = max(int(np.searchsorted(ccum, base + max_pairs, side="right")), c0 + 1)
            cc = cnt[c0:c1]
            pb = np.repeat(b[c0:c1], cc)
            off = local_index(cc)
            pi = self.order[np.repeat(left[c0:c1], cc) + off]
            p = self.points[pi]
            ok = np.all((p >= lo[pb]) & (p <= hi[pb]), axis=1)
            yield pb[ok], pi[ok]
            c0 = c1


def hash_cell(lo: np.ndarray, hi: np.ndarray, n_points: int, base: float) -> float:
    """A hash cell size for querying boxes (M, 3) ``lo``/``hi`` against ``n_points`` points: ``base``
    doubled until the cells the boxes cover number at most about four times the points plus 27 per box.

    A box covers at least 8 cells however large they are, so the per-box allowance must exceed 8: with
    less, many small boxes over few points (M > N) would double the cell until one cell held every point
    and each box were tested against all of them (M × N pairs)."""
    h = float(base)
    if len(lo) == 0:
        return h
    size = np.maximum(np.asarray(hi) - np.asarray(lo), 0.0)
    budget = 4.0 * n_points + 27.0 * len(lo)
    for _ in range(60):
        cells = np.prod(np.floor(size / h) + 2.0, axis=1).sum()
        if cells <= budget:
            break
        h *= 2.0
    return h


class NearestHash:
    """A uniform-cube hash of fixed points for exact nearest-neighbour queries (see the module docstring).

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
        self._tree: list[tuple] | None = None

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
            order = np.argsort(key)  # any deterministic order will do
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
        for level in (0, 1):  # block passes
            sub = q if level == 0 else np.take(q, todo, axis=0)
            qo, found_i, found_d2, radius = self._query_level(level, sub)
            rows = todo[qo]  # query of each result (results come in visiting order)
            better = found_d2 < dist2[rows]
            index[rows[better]] = found_i[better]
            dist2[rows[better]] = found_d2[better]
            todo = rows[dist2[rows] > radius * radius]
            if len(todo) == 0:
                break
        if len(todo):
            i, d2 = self._descend(np.take(q, todo, axis=0), dist2[todo])
            better = d2 < dist2[todo]
            index[todo[better]] = i[better]
            dist2[todo[better]] = d2[better]
        return index, np.sqrt(dist2)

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
        base_q = base_f.astype(np.int64)
        # queries come in block order: consecutive queries in the same block share its row lookups
        new = np.ones(m, dtype=bool)
        new[1:] = ((base_q[1:, 0] != base_q[:-1, 0]) | (base_q[1:, 1] != base_q[:-1, 1])
                   | (base_q[1:, 2] != base_q[:-1, 2]))
        grp = np.cumsum(new) - 1
        base = base_q[new]
        x0 = np.maximum(base[:, 0], 0)
        two = (base[:, 0] >= 0) & (base[:, 0] < top[0])  # both x-cells of the row exist
        ok_x = (base[:, 0] >= -1) & (base[:, 0] <= top[0])
        nu = len(uniq)
        nb = len(base)
        rs = np.empty((4, nb), np.int64)
        rc = np.empty((4, nb), np.int64)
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
        if nb < m:
            rs, rc = rs[:, grp], rc[:, grp]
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
        cand = ranges(cs, cc)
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

    def _hierarchy(self) -> list[tuple]:
        """Implicit octree over the occupied level-0 cubes, built once on demand.

        One tuple per level, bottom (0) to top (every cell coordinate 0 or 1): ``(cells (U, 3) int64,
        child_start (U,), child_count (U,), rep (U,))`` — children are ranges of the level below (of the
        sorted points at level 0), ``rep`` one sorted point inside the cell.
        """
        if self._tree is None:
            side, dims, uniq, starts, counts, _spts, _order = self._level(0)
            cells = np.stack([uniq % dims[0], (uniq // dims[0]) % dims[1], uniq // (dims[0] * dims[1])], axis=1)
            levels = [[cells, starts, counts, starts.copy()]]
            lvl = 0
            while cells.max(initial=0) > 1:
                lvl += 1
                parent = cells >> 1
                pd = parent.max(axis=0) + 1
                pkey = parent[:, 0] + pd[0] * (parent[:, 1] + pd[1] * parent[:, 2])
                order = np.argsort(pkey)
                below = levels[-1]
                for k in range(4):  # the level below, regrouped by parent so children are contiguous
                    below[k] = below[k][order]
                pk = pkey[order]
                first = np.ones(len(pk), dtype=bool)
                first[1:] = pk[1:] != pk[:-1]
                cstart = np.flatnonzero(first)
                ccount = np.diff(np.append(cstart, len(pk)))
                cells = parent[order][cstart]
                levels.append([cells, cstart, ccount, below[3][cstart]])
            self._tree = [tuple(v) for v in levels]
        return self._tree

    def _descend(self, q: np.ndarray, best_d2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact nearest point of queries ``q`` (k, 3) by pruned octree descent; ``best_d2`` (k,) is a
        known upper bound of each squared distance (inf when none). Returns (index (k,), d² (k,))."""
        tree = self._hierarchy()
        k = len(q)
        out_i = np.full(k, -1, dtype=np.int64)
        out_d2 = np.full(k, np.inf)
        stack = [np.arange(k, dtype=np.int64)]
        while stack:  # chunks of queries; a chunk whose pairs outgrow the budget is split in two
            rows = stack.pop()
            res = self._descend_chunk(q[rows], best_d2[rows].copy(), tree)
            if res is None:
                half = len(rows) // 2
                stack.extend([rows[:half], rows[half:]])
                continue
            out_i[rows], out_d2[rows] = res
        return out_i, out_d2

    def _descend_chunk(self, q: np.ndarray, u2: np.ndarray, tree: list[tuple]):
        """Descent for one chunk; None when it would exceed the pair budget (and has more than one query)."""
        side0, _dims, _uniq, _starts, _counts, spts, order = self._level(0)
        k = len(q)
        top = len(tree) - 1
        n_top = len(tree[top][0])
        qi = np.repeat(np.arange(k, dtype=np.int64), n_top)
        ci = np.tile(np.arange(n_top, dtype=np.int64), k)
        for lvl in range(top, -1, -1):
            cells, cstart, ccount, rep = tree[lvl]
            side = side0 * (2.0 ** lvl)
            # tighten the bound with a point of every candidate cell, then prune far cells
            d_rep = np.zeros(len(ci))
            lb = np.zeros(len(ci))
            for axis in range(3):
                qa = q[qi, axis]
                t = np.take(spts[axis], rep[ci]) - qa
                d_rep += t * t
                lo = self.origin[axis] + cells[ci, axis] * side
                t = np.maximum(np.maximum(lo - qa, qa - (lo + side)), 0.0)
                lb += t * t
            np.minimum.at(u2, qi, d_rep)
            keep = lb <= u2[qi] * (1.0 + _SLACK) + 1e-300
            qi, ci = qi[keep], ci[keep]
            n = ccount[ci]
            total = int(n.sum())
            if total > _MAX_PAIRS and k > 1:
                return None
            child = ranges(cstart[ci], n)
            qi = np.repeat(qi, n)
            ci = child
        # level 0 expanded into points: exact distances, first minimum per query
        d2 = np.zeros(len(ci))
        for axis in range(3):
            t = np.take(spts[axis], ci) - q[qi, axis]
            d2 += t * t
        best = np.full(k, np.inf)
        np.minimum.at(best, qi, d2)
        hit = np.flatnonzero(d2 == best[qi])
        keep = np.ones(len(hit), dtype=bool)
        keep[1:] = qi[hit[1:]] != qi[hit[:-1]]
        chosen = hit[keep]
        out_i = np.full(k, -1, dtype=np.int64)
        out_d2 = np.full(k, np.inf)
        out_i[qi[chosen]] = order[ci[chosen]]
        out_d2[qi[chosen]] = d2[chosen]
        return out_i, out_d2
