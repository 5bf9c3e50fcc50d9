"""Rain shadow map: which points see the sky against the rain direction (docs/DEVELOPING.md,
"Decisions taken here": rain occlusion).

An orthographic depth buffer along the rain direction ``d`` (unit, pointing down): a position ``p``
projects to ``(u, v) = (p·e1, p·e2)`` on the image plane (``e1, e2 ⟂ d``) and has depth ``t = p·d``
(smaller = nearer the sky). Triangles are rasterized vectorized, in chunks — small ones (grid cells) in
groups of equal bounding-box size by broadcasting, large ones (occluders) pixel by pixel: every pixel
centre inside a triangle gets a fragment; per pixel the front-most fragment wins (smallest depth, then
the highest triangle index — a total order, so the buffer does not depend on the order in which fragments
arrive). Each pixel keeps its front triangle and that triangle's depth plane (depth at the pixel centre
and the two slopes); triangle coefficients are computed from the projected vertices when needed, never
stored per triangle.

A point is decided from the four pixel centres around its projection. At each centre the front
triangle's plane is evaluated *at the point's own (u, v)* — the exact form of a slope-scaled depth bias,
so a sloped or grazing surface never shadows itself and a crease never shadows its own points (every face
through a point has its plane through the point):

- all four centres are covered by a surface lying in front of the point (by more than ``tol``) → shadowed;
- none of the four is → lit;
- otherwise (a silhouette edge, a crease, a hole border passes by) → the exact ray–triangle test along
  ``-d`` (orthographic barycentrics equal Möller–Trumbore's, border included) against every live triangle
  whose bounding box meets the point's bucket of FINE × FINE pixels: shadowed when one contains the
  point's projection and lies in front of it by more than ``tol``. A point's own triangles pass through
  it, so they never shadow it.

So the map agrees with brute-force ray casting except where an occluder (or a gap between occluders) thinner
than a pixel passes between the four centres of a point that they all see the same way. A point's answer
is a function of the front triangles of its four centres and of the live triangles over its projection.
Occluders (static meshes) are rasterized once. When building triangles die (holes) or come back
(:meth:`ShadowMap.lit`), the pixels they may cover are reduced again from the live triangles near them
(found through a tile index) and the points near them decided again with the same rules, so the answer is
bit-identical to a fresh map's.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from .raster import (
    CHUNK,
    FINE,
    SPAN_I,
    SPAN_J,
    Buffer,
    Coefs,
    Raster,
    TileIndex,
    _box_cells,
    _chunks,
    _pixel_box,
    _ragged,
    fragments,
)


class ShadowMap:
    """Shadow map of a static occluder part plus a building part whose triangles can die (or come back).

    Build with :meth:`build`; :meth:`lit` gives the per-point result for a set of live building
    triangles. The map remembers its last answer: when only some triangles changed, only the pixels
    they may cover are reduced again and only the points near them are decided again — with the same
    rules, so the answer is exactly the one a fresh map would give.

    Kept per triangle: its vertex indices and its bucket key (17 bytes); per pixel: the front triangle and
    its plane (32 bytes, twice with occluders); per point: its projection and base pixel (32 bytes). The
    indices for updates are built on the first update.
    """

    def __init__(self, raster: Raster, uvt: np.ndarray, tris: np.ndarray, n_building: int, points: np.ndarray,
                 tol: float):
        self.raster = raster
        self.vuvt = uvt  # (V, 3) float64 projected vertices, building then occluders
        self.tris = tris  # (T, 3) int32 vertex indices, building triangles first
        self.n_building = n_building
        self.tol = tol
        self.uvt = points  # (N, 3) float64 projected points
        r = raster
        bi = np.clip(np.floor((points[:, 0] - r.u0) / r.pixel - 0.5).astype(np.int64), 0, r.width - 2)
        bj = np.clip(np.floor((points[:, 1] - r.v0) / r.pixel - 0.5).astype(np.int64), 0, r.height - 2)
        self.base = bj * r.width + bi  # (N,) pixel of the lower-left of the four centres around each point
        self.fw = -(-r.width // FINE)
        self.fh = -(-r.height // FINE)
        # per triangle: the bucket of the lowest corner of its bounding box, -1 when it meets no pixel or is
        # degenerate or big (more than two buckets on an axis: those are listed in ``big``); SPAN_* flags
        self.fkey = np.full(len(tris), -1, np.int32)
        self.fspan = np.zeros(len(tris), np.int8)
        self.keyed = False  # building triangles' keys computed (on the first full pass; occluders' at build)
        self.big: list[np.ndarray] = []
        self.big_box: list[np.ndarray] = []  # (K, 4) int64 bucket boxes (i0, j0, i1, j1), clamped
        self.occ: Buffer | None = None
        self.buf: Buffer | None = None  # building and occluders combined
        self.state: dict | None = None  # last answer: alive, lit
        self._tiles: TileIndex | None = None
        self._point_tiles: TileIndex | None = None
        self._scratch: tuple[np.ndarray, np.ndarray] | None = None

    @classmethod
    def build(cls, direction, points: np.ndarray, building, occluders, pixel: float, tol: float = 1e-6
              ) -> ShadowMap:
        """From the points (N, 3) float64 and the building and occluder triangles, each either a (T, 3, 3)
        float64 array of corners or a pair ``(vertices (V, 3) float64, triangles (T, 3) int)`` (or None).
        The raster covers the points' projections: triangles elsewhere cannot shadow them."""
        points = np.asarray(points, np.float64)
        raster = Raster.around(direction, points, pixel)

        def part(x) -> tuple[np.ndarray, np.ndarray]:
            if x is None:
                return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
            if isinstance(x, tuple):
                return np.asarray(x[0], np.float64), np.asarray(x[1]).reshape(-1, 3)
            c = np.asarray(x, np.float64).reshape(-1, 3)
            return c, np.arange(len(c), dtype=np.int64).reshape(-1, 3)

        (bv, bt), (ov, ot) = part(building), part(occluders)
        if len(ot):
            verts = np.concatenate([bv, ov])
            tris = np.concatenate([bt.astype(np.int32), ot.astype(np.int32) + np.int32(len(bv))])
        else:
            verts, tris = bv, bt.astype(np.int32, copy=False)
        if len(verts) >= 1 << 31:
            raise ParameterError(f"rain_cast: {len(verts)} vertices, more than the shadow map indexes (2^31)")
        smap = cls(raster, raster.project(verts), np.ascontiguousarray(tris), len(bt), raster.project(points), tol)
        if len(ot):
            occ = Buffer(raster.width * raster.height)
            slot = np.empty(raster.width * raster.height, np.int32)
            for tri, c in smap._chunks_of(np.arange(len(bt), len(tris), dtype=np.int64)):
                smap._key(tri, c)
                for frag in fragments(raster, c, np.arange(len(tri)), tri):
                    occ.reduce(slot, *frag)
            smap.occ = occ
        return smap

    def _chunks_of(self, tri: np.ndarray):
        """``(tri chunk, Coefs)`` over ``tri`` (int64) in chunks."""
        for s in range(0, len(tri), CHUNK):
            t = tri[s:s + CHUNK]
            yield t, Coefs(self.vuvt, self.tris[t])

    def _key(self, tri: np.ndarray, c: Coefs) -> None:
        """Compute the bucket keys of triangles ``tri`` (coefficients ``c``)."""
        r = self.raster
        i0, j0, i1, j1 = _pixel_box(r, c)
        over = c.ok & (i1 >= 0) & (j1 >= 0) & (i0 < r.width) & (j0 < r.height)
        bi0 = np.clip(i0 // FINE, 0, self.fw - 1)
        bj0 = np.clip(j0 // FINE, 0, self.fh - 1)
        bi1 = np.clip(i1 // FINE, 0, self.fw - 1)
        bj1 = np.clip(j1 // FINE, 0, self.fh - 1)
        si, sj = bi1 - bi0, bj1 - bj0
        big = over & ((si > 1) | (sj > 1))
        small = over & ~big
        self.fkey[tri] = np.where(small, bj0 * self.fw + bi0, -1)
        self.fspan[tri] = np.where(small, (si == 1) * SPAN_I + (sj == 1) * SPAN_J, 0)
        if big.any():
            self.big.append(tri[big])
            self.big_box.append(np.stack([bi0[big], bj0[big], bi1[big], bj1[big]], axis=1))
            self._tiles = None

    def _bigs(self) -> tuple[np.ndarray, np.ndarray]:
        """``(tri (K,) int64, box (K, 4) int64)`` of the big triangles."""
        if len(self.big) != 1:
            self.big = [np.concatenate(self.big)] if self.big else [np.zeros(0, np.int64)]
            self.big_box = [np.concatenate(self.big_box)] if self.big_box else [np.zeros((0, 4), np.int64)]
        return self.big[0], self.big_box[0]

    def _live(self, tri: np.ndarray, alive: np.ndarray) -> np.ndarray:
        """(K,) bool: triangles ``tri`` that are occluders or live building triangles."""
        keep = tri >= self.n_building
        b = np.flatnonzero(~keep)
        keep[b] = alive[tri[b]]
        return keep

    def _front(self, alive: np.ndarray) -> Buffer:
        """The building's front buffer for live triangles ``alive`` (Tb,) bool, from scratch (the first pass
        also computes every building triangle's bucket key)."""
        r = self.raster
        buf = Buffer(r.width * r.height)
        slot = np.empty(r.width * r.height, np.int32)
        key = not self.keyed
        for s in range(0, self.n_building, CHUNK):  # chunks of triangles
            e = min(self.n_building, s + CHUNK)
            live = np.flatnonzero(alive[s:e])
            if not (key or len(live)):
                continue
            tri = np.arange(s, e, dtype=np.int64)
            c = Coefs(self.vuvt, self.tris[s:e])
            if key:
                self._key(tri, c)
            for frag in fragments(r, c, live, tri):
                buf.reduce(slot, *frag)
        self.keyed = True
        return buf

    def _classify(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(lit, unsure)`` (M,) bool of the points ``idx`` (M,) int64 from their four centres."""
        r = self.raster
        w, p = r.width, r.pixel
        buf = self.buf
        base = self.base[idx]
        u, v, t = (self.uvt[idx, k] for k in range(3))
        du = u - (r.u0 + (base % w + 0.5) * p)  # offset from the lower-left centre
        dv = v - (r.v0 + (base // w + 0.5) * p)
        limit = t - self.tol
        all_front = np.ones(len(idx), bool)
        any_front = np.zeros(len(idx), bool)
        for oi, oj in ((0, 0), (1, 0), (0, 1), (1, 1)):  # the four pixel centres around each point
            c = base + (oj * w + oi)
            row = np.take(buf.plane, c, axis=0)
            depth = (row[:, 0] + row[:, 1] * (du - oi * p)) + row[:, 2] * (dv - oj * p)
            in_front = (depth < limit) & (row[:, 3] > 0)
            all_front &= in_front
            any_front |= in_front
        return ~any_front, any_front & ~all_front

    def _decide(self, idx: np.ndarray, alive: np.ndarray, cand=None) -> np.ndarray:
        """(M,) bool lit for the points ``idx`` (M,) int64; the exact test pairs them with the triangles
        ``cand`` (None: every triangle, else a function of the unsure points giving candidates)."""
        lit = np.empty(len(idx), bool)
        unsure = []
        for s in range(0, len(idx), CHUNK):  # chunks of points
            lt, un = self._classify(idx[s:s + CHUNK])
            lit[s:s + CHUNK] = lt
            unsure.append(np.flatnonzero(un) + s)
        unsure = np.concatenate(unsure) if unsure else np.zeros(0, np.int64)
        if len(unsure):
            pts = idx[unsure]
            tri = None if cand is None else cand(pts)
            lit[unsure] = ~self._exact(pts, alive, tri)
        return lit

    def _exact(self, idx: np.ndarray, alive: np.ndarray, cand: np.ndarray | None) -> np.ndarray:
        """(M,) bool: a live triangle contains the projection of each point ``idx`` (border included) and lies
        in front of it by more than ``tol``. Candidates: ``cand`` (int64 triangles) or all; a point and a
        triangle are tested when the triangle's bounding box meets the point's bucket."""
        r = self.raster
        u, v, t = (self.uvt[idx, k] for k in range(3))
        qi = np.clip(np.floor((u - r.u0) / r.pixel).astype(np.int64) // FINE, 0, self.fw - 1)
        qj = np.clip(np.floor((v - r.v0) / r.pixel).astype(np.int64) // FINE, 0, self.fh - 1)
        bucket = qj * self.fw + qi
        order = np.argsort(bucket, kind="stable")
        ub, first, n = np.unique(bucket[order], return_index=True, return_counts=True)
        if self._scratch is None:
            self._scratch = (np.zeros(self.fw * self.fh, np.int64), np.zeros(self.fw * self.fh, np.int64))
        count, start = self._scratch
        count[ub] = n
        start[ub] = first
        out = np.zeros(len(idx), bool)
        fw = self.fw

        def test(tri: np.ndarray, cells: np.ndarray) -> None:
            k = count[cells]
            hit = np.flatnonzero(k)
            if len(hit) == 0:
                return
            tri, cells, k = tri[hit], cells[hit], k[hit]
            for a, b in _chunks(k, CHUNK):  # chunks of (triangle, point) pairs
                po, pl = _ragged(k[a:b])
                pt = order[start[cells[a:b][po]] + pl]
                c = Coefs(self.vuvt, self.tris[tri[a:b][po]])
                hit = c.shadows(u[pt], v[pt], t[pt], self.tol)
                out[pt[hit]] = True

        try:
            chunks = ((np.arange(s, min(s + CHUNK, len(self.tris)), dtype=np.int64),) for s in
                      range(0, len(self.tris), CHUNK)) if cand is None else ((cand[s:s + CHUNK],) for s in
                                                                             range(0, len(cand), CHUNK))
            for (tri,) in chunks:  # chunks of candidate triangles
                tri = tri[self._live(tri, alive)]
                key = self.fkey[tri].astype(np.int64)
                span = self.fspan[tri]
                inb = key >= 0
                tri, key, span = tri[inb], key[inb], span[inb]
                test(tri, key)
                for flag, off in ((SPAN_I, 1), (SPAN_J, fw)):
                    m = np.flatnonzero(span & flag)
                    test(tri[m], key[m] + off)
                m = np.flatnonzero(span == (SPAN_I | SPAN_J))
                test(tri[m], key[m] + (fw + 1))
            btri, bbox = self._bigs()
            if len(btri):
                keep = self._live(btri, alive)
                if cand is not None:
                    keep &= np.isin(btri, cand)
                btri, bbox = btri[keep], bbox[keep]
                owner, cells = _box_cells(bbox[:, 0], bbox[:, 1], bbox[:, 2], bbox[:, 3], fw)
                test(btri[owner], cells)
        finally:
            count[ub] = 0
        return out

    def lit(self, alive: np.ndarray, full_above: float = 0.05) -> np.ndarray:
        """(N,) bool: points that see the sky against the rain, given live building triangles ``alive`` (Tb,).

        When fewer than ``full_above`` of the triangles changed since the last call, the previous answer
        is updated; otherwise everything is recomputed. Both give the same result (a new array each call).
        """
        alive = np.array(alive, bool)
        st = self.state
        if st is not None:
            changed = np.flatnonzero(alive != st["alive"])
            if len(changed) == 0:
                return st["lit"].copy()
            if len(changed) <= full_above * max(self.n_building, 1):
                return self._update(alive, changed).copy()
        return self._full(alive).copy()

    def change(self, tri: np.ndarray, alive: np.ndarray, full_above: float = 0.05) -> np.ndarray | None:
        """Building triangles ``tri`` (K,) int64 are now live or not (``alive`` (K,) bool); the map's answer
        (``state["lit"]``, updated in place) follows. Returns the points (int64) whose answer may have changed,
        or None when all were decided again (more than ``full_above`` of the triangles changed). Requires a
        first :meth:`lit`. Work is proportional to the change (the same answer as :meth:`lit`)."""
        st = self.state
        if st is None:
            raise ValueError("ShadowMap.change before a first ShadowMap.lit: there is no answer to update")
        cur = st["alive"]
        tri = np.asarray(tri, np.int64)
        alive = np.asarray(alive, bool)
        flip = np.flatnonzero(cur[tri] != alive)
        tri = np.unique(tri[flip])
        if len(tri) == 0:
            return np.zeros(0, np.int64)
        cur[tri] = ~cur[tri]
        if len(tri) > full_above * max(self.n_building, 1):
            self._full(cur)
            return None
        self._update(cur, tri)
        return self.state["redo"]

    def _full(self, alive: np.ndarray) -> np.ndarray:
        """Decide every point from scratch for live triangles ``alive`` (Tb,) bool (kept as the state)."""
        buf = self._front(alive)
        self.buf = buf if self.occ is None else buf.merge(self.occ)
        lit = self._decide(np.arange(len(self.uvt), dtype=np.int64), alive)
        self.state = {"alive": alive, "lit": lit, "redo": None}
        return lit

    def _tile_index(self) -> TileIndex:
        """Triangles (not big, over the raster) by the tile of their lowest bucket; built on first use."""
        if self._tiles is None:
            side = TileIndex.side_for(self.raster)
            tri = np.flatnonzero(self.fkey >= 0).astype(np.int32)
            key = self.fkey[tri]
            self._tiles = TileIndex.build(self.raster, side, tri, (key % self.fw) * FINE, (key // self.fw) * FINE)
        return self._tiles

    def _points_index(self) -> TileIndex:
        """Points by the tile of their base pixel; built on first use."""
        if self._point_tiles is None:
            w = self.raster.width
            self._point_tiles = TileIndex.build(self.raster, TileIndex.side_for(self.raster),
                                                np.arange(len(self.uvt), dtype=np.int64), self.base % w,
                                                self.base // w)
        return self._point_tiles

    def _near(self, i0: np.ndarray, j0: np.ndarray, i1: np.ndarray, j1: np.ndarray) -> np.ndarray:
        """Triangles (live or not) whose bounding box may meet a pixel of the boxes ``[i0, i1] × [j0, j1]``
        (each (M,) int64): those indexed in tiles up to a tile lower, and the big ones meeting the hull."""
        index = self._tile_index()
        s = index.side
        cand = index.members(index.tiles_in(i0 - s + 1, j0 - s + 1, i1, j1))
        btri, bbox = self._bigs()
        if len(btri) and len(i0):
            hit = ((bbox[:, 0] * FINE <= i1.max()) & ((bbox[:, 2] + 1) * FINE > i0.min())
                   & (bbox[:, 1] * FINE <= j1.max()) & ((bbox[:, 3] + 1) * FINE > j0.min()))
            cand = np.concatenate([cand, btri[hit]])
        return cand

    def _near_points(self, pts: np.ndarray) -> np.ndarray:
        """Candidate triangles for the exact test of points ``pts`` (int64)."""
        r = self.raster
        i = np.floor((self.uvt[pts, 0] - r.u0) / r.pixel).astype(np.int64)
        j = np.floor((self.uvt[pts, 1] - r.v0) / r.pixel).astype(np.int64)
        return self._near(i, j, i, j)

    def _update(self, alive: np.ndarray, changed: np.ndarray) -> np.ndarray:
        """The answer for live triangles ``alive`` (Tb,) bool when only ``changed`` (int64) changed since the
        last one: updated in place (and returned); ``alive`` becomes the state."""
        r = self.raster
        w = r.width
        lit = self.state["lit"]
        buf = self.buf  # updated in place
        c = Coefs(self.vuvt, self.tris[changed])
        i0, j0, i1, j1 = _pixel_box(r, c)
        pixels = np.unique(_box_cells(np.clip(i0, 0, w - 1), np.clip(j0, 0, r.height - 1), np.minimum(i1, w - 1),
                                      np.minimum(j1, r.height - 1), w)[1])  # every pixel they may cover
        if len(pixels):
            pi, pj = pixels % w, pixels // w
            cand = self._near(pi, pj, pi, pj)
            cand = cand[cand < self.n_building]
            cand = np.unique(cand[alive[cand]])
            part = Buffer(len(pixels))
            slot = np.empty(len(pixels), np.int32)
            for tri, cc in self._chunks_of(cand):
                for pix, depth, t, pa, pb in fragments(r, cc, np.arange(len(tri)), tri):
                    pos = np.minimum(np.searchsorted(pixels, pix), len(pixels) - 1)
                    keep = np.flatnonzero(pixels[pos] == pix)
                    part.reduce(slot, pos[keep], depth[keep], t[keep], pa[keep], pb[keep])
            if self.occ is not None:
                part = part.merge(self.occ, pixels)
            buf.plane[pixels] = part.plane
        # the points whose four centres or exact test may involve a changed triangle: their base pixel lies
        # at most one pixel below / left of its bounding box
        index = self._points_index()
        idx = index.members(index.tiles_in(i0 - 1, j0 - 1, i1, j1))
        if len(idx):
            lit[idx] = self._decide(idx, alive, self._near_points)
        self.state = {"alive": alive, "lit": lit, "redo": idx}
        return lit
