"""Rain shadow map: which points see the sky against the rain direction (design.md §9).

An orthographic depth buffer along the rain direction ``d`` (unit, pointing down): a position ``p``
projects to ``(u, v) = (p·e1, p·e2)`` on the image plane (``e1, e2 ⟂ d``) and has depth ``t = p·d``
(smaller = nearer the sky). Triangles are rasterized vectorized — small ones (grid cells) in groups of
equal bounding-box size by broadcasting, large ones (occluders) in chunks: every pixel centre inside a
triangle gets a fragment ``(pixel, depth, triangle)``; per pixel the front-most fragment wins (smallest
depth, then the highest triangle index — a total order, so the buffer does not depend on the order in
which fragments arrive), and the buffer keeps its triangle.

A point is decided from the pixel centres around its projection. At a centre the front triangle's plane
is evaluated *at the point's own (u, v)* — the exact form of a slope-scaled depth bias, so a sloped or
grazing surface never shadows itself and a crease never shadows its own points (every face through a
point has its plane through the point):

- all four centres around the point are covered by a surface lying in front of it (by more than
  ``tol``) → shadowed;
- none of the four is → lit;
- otherwise (a silhouette edge, a crease, a hole border passes by) → the exact ray–triangle test along
  ``-d`` (orthographic barycentrics, border included) against the front triangles of the
  ``(2·REACH)²`` centres around the point: shadowed when one of them contains the point's projection and
  lies in front of it by more than ``tol``. A triangle that covers the point's projection is the front
  one at some centre nearby unless it is thinner than a pixel or seen only through a gap thinner than a
  pixel, so the map agrees with brute-force ray casting except for such features.

A point's answer is a function of the front triangles of the ``(2·REACH)²`` centres around it only.
Occluders (static meshes) are rasterized once. When building triangles die (holes) or come back
(:meth:`ShadowMap.lit`), the pixels they cover are reduced again from the live triangles near them
(found through a tile index) and the points near the pixels whose front triangle changed are decided
again with the same rules, so the answer is bit-identical to a fresh map's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

CHUNK = 1 << 16  # triangles, points or (point, triangle) pairs per vectorized batch (temporaries stay in cache)
BARY_TOL = 1e-9  # tolerance on barycentric coordinates: borders belong to both triangles (no cracks)
MAX_PIXELS = 1 << 25  # about 0.6 GB of buffers
SMALL_BOX = 16  # bounding boxes of up to this many pixel centres are rasterized by exact-size groups
REACH = 3  # the exact test reads the front triangles of the (2·REACH)² pixel centres around a point
TILE = 16  # side (pixels) of the tiles indexing triangles and points for updates (grown to fit uint16)
FINE = 4  # side (pixels) of the buckets that pair unsure points with the triangles over them

X0, Y0, T0, PA, PB, GA0, GB0, GA1, GB1 = range(9)  # columns of Triangles.coef


def rain_basis(direction) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(d, e1, e2)``: the unit rain direction and two unit vectors spanning the image plane, each (3,)."""
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    helper = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(d, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    return d, e1, e2


@dataclass
class Raster:
    """The pixel grid of a shadow map: origin ``(u0, v0)``, pixel size, ``width`` × ``height`` pixels."""

    d: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    u0: float
    v0: float
    pixel: float
    width: int
    height: int

    def project(self, pts: np.ndarray) -> np.ndarray:
        """(..., 3) float64 positions → (..., 3) float64 ``(u, v, t)``."""
        return pts @ np.stack([self.e1, self.e2, self.d], axis=1)

    @classmethod
    def around(cls, direction, points: np.ndarray, pixel: float, margin: int = REACH) -> Raster:
        """A raster covering the projections of ``points`` (N, 3) plus ``margin`` pixels."""
        if not (pixel > 0 and np.isfinite(pixel)):
            raise ParameterError(f"rain_cast.pixel_size = {pixel!r}: expected a positive number of metres")
        d, e1, e2 = rain_basis(direction)
        if len(points) == 0:
            return cls(d, e1, e2, 0.0, 0.0, pixel, 2 * margin + 1, 2 * margin + 1)
        u = points @ e1
        v = points @ e2
        u0 = float(u.min()) - margin * pixel
        v0 = float(v.min()) - margin * pixel
        w = int(np.ceil((u.max() - u0) / pixel)) + margin + 1
        h = int(np.ceil((v.max() - v0) / pixel)) + margin + 1
        if w * h > MAX_PIXELS:
            raise ParameterError(f"rain_cast.pixel_size = {pixel!r}: the shadow map would need {w} x {h} pixels "
                                 f"(limit {MAX_PIXELS}); use a pixel size of at least "
                                 f"{pixel * np.sqrt(w * h / MAX_PIXELS):.3g} m")
        return cls(d, e1, e2, u0, v0, float(pixel), w, h)


@dataclass
class Triangles:
    """Projected triangles.

    ``coef`` (T + 1, 9) float64, one row per triangle plus a last all-NaN row (so the index -1 of an
    empty pixel reads a triangle that contains nothing and is in front of nothing). Columns
    ``X0, Y0, T0``: the first corner's ``(u, v, t)``; with ``du = u − x0``, ``dv = v − y0`` (local, so
    large coordinates lose no precision) the depth plane is ``t0 + pa·du + pb·dv`` and the barycentrics
    ``b0 = 1 + ga0·du + gb0·dv``, ``b1 = ga1·du + gb1·dv``, ``b2 = 1 − b0 − b1``. ``box`` (4, T) float64:
    the bounding box ``(u_min, v_min, u_max, v_max)`` in rows. ``ok`` (T,) bool: not degenerate (edge-on)
    in projection.
    """

    coef: np.ndarray
    box: np.ndarray
    ok: np.ndarray

    @classmethod
    def from_points(cls, raster: Raster, corners: np.ndarray) -> Triangles:
        """From (T, 3, 3) float64 world-space triangle corners."""
        c = np.asarray(corners, np.float64).reshape(-1, 3)
        return cls.from_parts(raster, [(raster.project(c), np.arange(len(c), dtype=np.int64).reshape(-1, 3))])

    @classmethod
    def from_indexed(cls, raster: Raster, verts: np.ndarray, tris: np.ndarray) -> Triangles:
        """From vertices (V, 3) float64 and triangles (T, 3) int of vertex indices (projected once per vertex)."""
        return cls.from_parts(raster, [(raster.project(np.asarray(verts, np.float64)), tris)])

    @classmethod
    def from_parts(cls, raster: Raster, parts: list[tuple[np.ndarray, np.ndarray]]) -> Triangles:
        """The triangles of every part ``(uvt (V, 3) float64 projected vertices, tris (T, 3) int)``, in order."""
        parts = [(uvt, np.asarray(tris).reshape(-1, 3)) for uvt, tris in parts]
        n = sum(len(tris) for _, tris in parts)
        coef = np.empty((n + 1, 9))
        coef[n] = np.nan
        box = np.empty((4, n))
        ok = np.empty(n, bool)
        step = CHUNK // 4  # rows of coef written column by column stay in cache
        offset = 0
        for uvt, tris in parts:
            uvt = np.ascontiguousarray(uvt, np.float64)
            for s in range(0, len(tris), step):  # chunks of triangles
                e = min(len(tris), s + step)
                # one row gather per corner: a vertex's (u, v, t) share a cache line
                a, b, c = (np.take(uvt, np.ascontiguousarray(tris[s:e, k]), axis=0) for k in range(3))
                x0, y0, t0 = a[:, 0], a[:, 1], a[:, 2]
                x1, y1, x2, y2 = b[:, 0], b[:, 1], c[:, 0], c[:, 1]
                dx1, dy1, dt1 = x1 - x0, y1 - y0, b[:, 2] - t0
                dx2, dy2, dt2 = x2 - x0, y2 - y0, c[:, 2] - t0
                area2 = dx1 * dy2 - dy1 * dx2
                scale = np.maximum(np.maximum(np.abs(dx1), np.abs(dy1)), np.maximum(np.abs(dx2), np.abs(dy2)))
                good = np.abs(area2) > 1e-12 * np.maximum(scale * scale, 1e-300)
                inv = np.divide(1.0, area2, out=np.zeros(e - s), where=good)
                o0, o1 = offset + s, offset + e
                rows = coef[o0:o1]
                rows[:, X0:T0 + 1] = a
                rows[:, PA] = (dt1 * dy2 - dt2 * dy1) * inv
                rows[:, PB] = (dt2 * dx1 - dt1 * dx2) * inv
                rows[:, GA0] = (dy1 - dy2) * inv
                rows[:, GB0] = (dx2 - dx1) * inv
                rows[:, GA1] = dy2 * inv
                rows[:, GB1] = -dx2 * inv
                np.minimum(np.minimum(x0, x1), x2, out=box[0, o0:o1])
                np.minimum(np.minimum(y0, y1), y2, out=box[1, o0:o1])
                np.maximum(np.maximum(x0, x1), x2, out=box[2, o0:o1])
                np.maximum(np.maximum(y0, y1), y2, out=box[3, o0:o1])
                ok[o0:o1] = good
            offset += len(tris)
        return cls(coef, box, ok)

    def __len__(self) -> int:
        return len(self.ok)

    def rows(self, tri: np.ndarray) -> np.ndarray:
        """(..., 9) float64 coefficient rows of triangles ``tri`` (int, any shape; -1 = the NaN row)."""
        return np.take(self.coef, tri, axis=0)

    def depth_at(self, tri: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Depth of the planes of triangles ``tri`` at ``(u, v)`` (all broadcastable), float64 (NaN for -1)."""
        c = self.rows(tri)
        return (c[..., T0] + c[..., PA] * (u - c[..., X0])) + c[..., PB] * (v - c[..., Y0])

    def inside(self, tri: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """bool: ``(u, v)`` inside or on the border of triangle ``tri`` (barycentrics >= -BARY_TOL)."""
        c = self.rows(tri)
        du = u - c[..., X0]
        dv = v - c[..., Y0]
        b0 = (1.0 + c[..., GA0] * du) + c[..., GB0] * dv
        b1 = c[..., GA1] * du + c[..., GB1] * dv
        return (b0 >= -BARY_TOL) & (b1 >= -BARY_TOL) & (1.0 - b0 - b1 >= -BARY_TOL)

    def shadows(self, tri: np.ndarray, u: np.ndarray, v: np.ndarray, t: np.ndarray, tol: float) -> np.ndarray:
        """bool: triangle ``tri`` contains ``(u, v)`` (border included) and lies in front of depth ``t`` by more
        than ``tol`` (all (M,)): the ray–triangle test along ``-d``."""
        c = self.rows(tri)
        du = u - c[:, X0]
        dv = v - c[:, Y0]
        b0 = (1.0 + c[:, GA0] * du) + c[:, GB0] * dv
        b1 = c[:, GA1] * du + c[:, GB1] * dv
        depth = (c[:, T0] + c[:, PA] * du) + c[:, PB] * dv
        return (b0 >= -BARY_TOL) & (b1 >= -BARY_TOL) & (1.0 - b0 - b1 >= -BARY_TOL) & (depth < t - tol)


@dataclass
class Ranges:
    """Per triangle the pixel centres its bounding box holds: columns ``i0 .. i0 + bw − 1`` and rows
    ``j0 .. j0 + bh − 1``, clamped to the raster; each (T,) int64, ``bw = bh = 0`` for degenerate ones."""

    i0: np.ndarray
    j0: np.ndarray
    bw: np.ndarray
    bh: np.ndarray

    @classmethod
    def of(cls, raster: Raster, tris: Triangles, sel: np.ndarray) -> Ranges:
        """The ranges of triangles ``sel`` (K,) int64 of ``tris``."""
        p = raster.pixel
        umin, vmin, umax, vmax = np.take(tris.box, sel, axis=1)
        i0 = np.ceil((umin - raster.u0) / p - 0.5).astype(np.int64)
        i1 = np.floor((umax - raster.u0) / p - 0.5).astype(np.int64)
        j0 = np.ceil((vmin - raster.v0) / p - 0.5).astype(np.int64)
        j1 = np.floor((vmax - raster.v0) / p - 0.5).astype(np.int64)
        np.clip(i0, 0, raster.width - 1, out=i0)
        np.clip(j0, 0, raster.height - 1, out=j0)
        np.clip(i1, -1, raster.width - 1, out=i1)
        np.clip(j1, -1, raster.height - 1, out=j1)
        ok = tris.ok[sel]
        bw = np.where(ok, np.maximum(i1 - i0 + 1, 0), 0)
        bh = np.where(ok, np.maximum(j1 - j0 + 1, 0), 0)
        return cls(i0, j0, bw, bh)

    def take(self, sel: np.ndarray) -> Ranges:
        """The ranges of triangles ``sel``."""
        return Ranges(self.i0[sel], self.j0[sel], self.bw[sel], self.bh[sel])

    def count(self) -> np.ndarray:
        """(T,) int64 pixel centres per triangle's bounding box."""
        return self.bw * self.bh

    def pixels(self, width: int) -> np.ndarray:
        """(S,) int64 every pixel of every range (with repeats across triangles)."""
        owner, local = _ragged(self.count())
        bw = self.bw[owner]
        return (self.j0[owner] + local // bw) * width + self.i0[owner] + local % bw


def _ragged(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For counts (T,) int64: ``(owner (S,), local (S,))`` with ``local`` running 0..count-1 per owner."""
    owner = np.repeat(np.arange(len(counts), dtype=np.int64), counts)
    starts = np.cumsum(counts) - counts
    local = np.arange(int(counts.sum()), dtype=np.int64) - np.repeat(starts, counts)
    return owner, local


def _chunks(counts: np.ndarray, limit: int):
    """Consecutive slices of items whose total count stays near ``limit``."""
    csum = np.cumsum(counts)
    start = 0
    n = len(counts)
    base = 0
    while start < n:
        stop = int(np.searchsorted(csum, base + limit, side="right"))
        stop = max(stop, start + 1)
        yield start, stop
        base = int(csum[stop - 1])
        start = stop


def fragments(raster: Raster, tris: Triangles, sel: np.ndarray):
    """Fragments of triangles ``sel`` (K,) int64 of ``tris``, in batches
    ``(pixel (F,) int64, depth (F,) float64, tri (F,) int64)``.

    A pixel gets a fragment when its centre lies inside the triangle (barycentrics >= -BARY_TOL, so shared
    edges are covered by both triangles and a closed surface has no cracks). A fragment's depth is a
    function of its triangle and pixel only (whatever the batch), so any subset rasterizes identically.
    Triangles go in chunks; in a chunk, small bounding boxes in groups of one size by broadcasting.
    """
    w_all = raster.width
    p = raster.pixel
    c_all = tris.coef
    for s in range(0, len(sel), CHUNK):  # chunks of triangles
        part = sel[s:s + CHUNK]
        rng = Ranges.of(raster, tris, part)
        counts = rng.count()
        small = (counts > 0) & (counts <= SMALL_BOX)
        key = np.where(small, rng.bh * (SMALL_BOX + 1) + rng.bw, -1)
        for k in np.unique(key[small]):  # a few distinct small box sizes
            h, w = divmod(int(k), SMALL_BOX + 1)
            g = np.flatnonzero(key == k)
            t = part[g]
            c = np.take(c_all, t, axis=0)
            i0, j0 = rng.i0[g], rng.j0[g]
            du = (raster.u0 + ((i0[:, None] + np.arange(w)) + 0.5) * p) - c[:, X0, None]  # (K, w)
            dv = (raster.v0 + ((j0[:, None] + np.arange(h)) + 0.5) * p) - c[:, Y0, None]  # (K, h)
            b0 = (1.0 + c[:, GA0, None] * du)[:, None, :] + (c[:, GB0, None] * dv)[:, :, None]
            b1 = (c[:, GA1, None] * du)[:, None, :] + (c[:, GB1, None] * dv)[:, :, None]
            inside = (b0 >= -BARY_TOL) & (b1 >= -BARY_TOL) & (1.0 - b0 - b1 >= -BARY_TOL)
            kk, yy, xx = np.nonzero(inside)
            depth = (c[:, T0, None] + c[:, PA, None] * du)[kk, xx] + (c[:, PB, None] * dv)[kk, yy]
            yield (j0[kk] + yy) * w_all + (i0[kk] + xx), depth, t[kk]
        large = np.where(counts > SMALL_BOX, counts, 0)
        for a, b in _chunks(large, CHUNK):  # whole large triangles, about CHUNK pixels at a time
            owner, local = _ragged(large[a:b])
            if len(owner) == 0:
                continue
            g = owner + a
            t = part[g]
            c = np.take(c_all, t, axis=0)
            w = rng.bw[g]
            pi = rng.i0[g] + local % w
            pj = rng.j0[g] + local // w
            du = (raster.u0 + (pi + 0.5) * p) - c[:, X0]
            dv = (raster.v0 + (pj + 0.5) * p) - c[:, Y0]
            b0 = (1.0 + c[:, GA0] * du) + c[:, GB0] * dv
            b1 = c[:, GA1] * du + c[:, GB1] * dv
            inside = (b0 >= -BARY_TOL) & (b1 >= -BARY_TOL) & (1.0 - b0 - b1 >= -BARY_TOL)
            depth = (c[inside, T0] + c[inside, PA] * du[inside]) + c[inside, PB] * dv[inside]
            yield pj[inside] * w_all + pi[inside], depth, t[inside]


def reduce_front(z: np.ndarray, ids: np.ndarray, slot: np.ndarray, loc: np.ndarray, depth: np.ndarray,
                 tri: np.ndarray) -> None:
    """In place: ``z[loc]``, ``ids[loc]`` become the front-most of themselves and the fragments
    ``(depth, tri)`` (smallest depth, then highest triangle index), whatever the order of the fragments.

    ``z`` float64, ``ids`` int32 and ``slot`` int32 (scratch) share one shape; ``loc``, ``depth``, ``tri``
    are (F,). Each round writes one winner per location and drops the fragments no better than it.
    """
    while len(loc):
        cz = z[loc]
        better = (depth < cz) | ((depth == cz) & (tri > ids[loc]))
        loc, depth, tri = loc[better], depth[better], tri[better]
        if len(loc) == 0:
            return
        k = np.arange(len(loc), dtype=slot.dtype)
        slot[loc] = k
        won = slot[loc] == k
        z[loc[won]] = depth[won]
        ids[loc[won]] = tri[won]
        lost = ~won
        loc, depth, tri = loc[lost], depth[lost], tri[lost]


def front(raster: Raster, tris: Triangles, sel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Depth buffer of triangles ``sel`` (K,) int64: ``(Z (W*H,) float64, +inf where empty; I (W*H,) int32,
    -1 where empty)``; per pixel the front-most fragment, among equal depths the highest triangle index."""
    size = raster.width * raster.height
    z = np.full(size, np.inf)
    ids = np.full(size, -1, np.int32)
    slot = np.empty(size, np.int32)
    for pix, depth, tri in fragments(raster, tris, sel):
        reduce_front(z, ids, slot, pix, depth, tri)
    return z, ids


def _pixel_box(raster: Raster, box: np.ndarray):
    """Inclusive pixel ranges ``(i0, j0, i1, j1)`` (each (K,) int64, not clamped) of the bounding boxes
    ``box`` (4, K) float64: the pixels whose squares they overlap."""
    p = raster.pixel
    origin = (raster.u0, raster.v0, raster.u0, raster.v0)
    return tuple(np.floor((box[k] - origin[k]) / p).astype(np.int64) for k in range(4))


WIDE = -2  # tile key of a triangle spanning more than a tile (-1: none, no pixel of the raster under it)


def _tile_keys(raster: Raster, tris: Triangles, side: int) -> np.ndarray:
    """(T,) int64 per triangle the tile of the lowest pixel its bounding box meets (clamped to the raster),
    WIDE when the box spans more than ``side`` pixels on an axis, -1 when degenerate or off the raster."""
    w, h = raster.width, raster.height
    tw = -(-w // side)
    out = np.empty(len(tris), np.int64)
    for s in range(0, len(tris), CHUNK):  # chunks of triangles
        e = min(len(tris), s + CHUNK)
        i0, j0, i1, j1 = _pixel_box(raster, tris.box[:, s:e])
        over = tris.ok[s:e] & (i1 >= 0) & (j1 >= 0) & (i0 < w) & (j0 < h)
        np.clip(i0, 0, w - 1, out=i0)
        np.clip(j0, 0, h - 1, out=j0)
        np.clip(i1, 0, w - 1, out=i1)
        np.clip(j1, 0, h - 1, out=j1)
        key = (j0 // side) * tw + i0 // side
        key[(i1 - i0 >= side) | (j1 - j0 >= side)] = WIDE
        key[~over] = -1
        out[s:e] = key
    return out


@dataclass
class TileIndex:
    """Items grouped by the ``side`` × ``side`` pixel tile of a pixel of theirs (CSR over ``tw × th`` tiles)."""

    side: int
    tw: int
    th: int
    ptr: np.ndarray  # (tw·th + 1,) int64
    items: np.ndarray  # (K,) int64

    @staticmethod
    def side_for(raster: Raster) -> int:
        """The tile side (pixels, at least TILE) for which the tile count fits 16 bits."""
        side = TILE
        while -(-raster.width // side) * -(-raster.height // side) > 1 << 16:
            side *= 2
        return side

    @classmethod
    def build(cls, raster: Raster, side: int, items: np.ndarray, i: np.ndarray, j: np.ndarray) -> TileIndex:
        """Group ``items`` (K,) int64 by the tile of their pixel ``(i, j)`` (each (K,) int64, in the raster)."""
        return cls.from_keys(raster, side, items, (j // side) * -(-raster.width // side) + i // side)

    @classmethod
    def from_keys(cls, raster: Raster, side: int, items: np.ndarray, key: np.ndarray) -> TileIndex:
        """Group ``items`` (K,) int64 by their tile ``key`` (K,) int (``row · tw + column``)."""
        tw = -(-raster.width // side)
        th = -(-raster.height // side)
        order = np.argsort(key.astype(np.uint16), kind="stable")  # a radix sort: the keys fit 16 bits
        ptr = np.zeros(tw * th + 1, np.int64)
        np.cumsum(np.bincount(key, minlength=tw * th), out=ptr[1:])
        return cls(side, tw, th, ptr, items[order])

    def tiles_in(self, i0: np.ndarray, j0: np.ndarray, i1: np.ndarray, j1: np.ndarray) -> np.ndarray:
        """Sorted distinct tiles meeting the pixel boxes ``[i0, i1] × [j0, j1]`` (each (M,) int64; clamped)."""
        ti0 = np.clip(i0 // self.side, 0, self.tw - 1)
        tj0 = np.clip(j0 // self.side, 0, self.th - 1)
        ti1 = np.clip(i1 // self.side, 0, self.tw - 1)
        tj1 = np.clip(j1 // self.side, 0, self.th - 1)
        bw = np.maximum(ti1 - ti0 + 1, 0)
        owner, local = _ragged(bw * np.maximum(tj1 - tj0 + 1, 0))
        bw = bw[owner]
        return np.unique((tj0[owner] + local // bw) * self.tw + ti0[owner] + local % bw)

    def members(self, tiles: np.ndarray) -> np.ndarray:
        """The items of ``tiles`` (distinct), tile by tile."""
        start = self.ptr[tiles]
        counts = self.ptr[tiles + 1] - start
        return self.items[np.repeat(start - np.cumsum(counts) + counts, counts) + np.arange(int(counts.sum()))]


@dataclass
class ShadowMap:
    """Shadow map of a static occluder part plus a building part whose triangles can die (or come back).

    Build with :meth:`build`; :meth:`lit` gives the per-point result for a set of live building
    triangles. The map remembers its last answer: when only some triangles changed, only the pixels
    they cover are reduced again and only the points near them are decided again — with the same rules,
    so the answer is exactly the one a fresh map would give.
    """

    raster: Raster
    tris: Triangles  # building triangles first, then occluders
    n_building: int
    tiles: TileIndex  # triangles over the raster spanning at most a tile, by the tile of their lowest pixel
    wide: np.ndarray  # (K,) int64 the other triangles over the raster
    wide_box: np.ndarray  # (K, 4) int64 their pixel boxes (i0, j0, i1, j1), clamped to the raster
    occ_z: np.ndarray | None  # (W*H,) float64 occluder depth buffer (None: no occluder fragment)
    occ_i: np.ndarray | None  # (W*H,) int32
    uvt: np.ndarray  # (N, 3) projected points
    base: np.ndarray  # (N,) int64 pixel of the lower-left of the four centres around each point
    point_tiles: TileIndex  # points by the tile of their base pixel
    tol: float
    state: dict | None = None  # last answer: alive, ids, lit
    scratch: dict | None = None  # per-bucket arrays of the exact test (kept zeroed between calls)

    @classmethod
    def build(cls, direction, points: np.ndarray, building, occluders, pixel: float, tol: float = 1e-6
              ) -> ShadowMap:
        """From the points (N, 3) float64 and the building and occluder triangles, each either a (T, 3, 3)
        float64 array of corners or a pair ``(vertices (V, 3) float64, triangles (T, 3) int)`` (or None).
        The raster covers the points' projections: triangles elsewhere cannot shadow them."""
        points = np.asarray(points, np.float64)
        raster = Raster.around(direction, points, pixel)
        uvt = raster.project(points)

        def part(x) -> tuple[np.ndarray, np.ndarray]:
            if x is None:
                return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
            if isinstance(x, tuple):
                verts = np.asarray(x[0], np.float64)
                return (uvt if verts is points else raster.project(verts)), x[1]
            c = np.asarray(x, np.float64).reshape(-1, 3)
            return raster.project(c), np.arange(len(c), dtype=np.int64).reshape(-1, 3)

        parts = [part(building), part(occluders)]
        nb = len(parts[0][1])
        tris = Triangles.from_parts(raster, parts)
        del parts
        w, h = raster.width, raster.height
        side = TileIndex.side_for(raster)
        key = _tile_keys(raster, tris, side)
        small = np.flatnonzero(key >= 0)
        tiles = TileIndex.from_keys(raster, side, small, key[small])
        wide = np.flatnonzero(key == WIDE)
        i0, j0, i1, j1 = _pixel_box(raster, np.take(tris.box, wide, axis=1))
        wide_box = np.stack([np.clip(i0, 0, w - 1), np.clip(j0, 0, h - 1), np.clip(i1, 0, w - 1),
                             np.clip(j1, 0, h - 1)], axis=1)
        occ = np.arange(nb, len(tris), dtype=np.int64)
        occ_z, occ_i = front(raster, tris, occ) if len(occ) else (None, None)
        fi = (uvt[:, 0] - raster.u0) / raster.pixel - 0.5
        fj = (uvt[:, 1] - raster.v0) / raster.pixel - 0.5
        bi = np.clip(np.floor(fi).astype(np.int64), 0, w - 2)
        bj = np.clip(np.floor(fj).astype(np.int64), 0, h - 2)
        point_tiles = TileIndex.build(raster, side, np.arange(len(points), dtype=np.int64), bi, bj)
        return cls(raster, tris, nb, tiles, wide, wide_box, occ_z, occ_i, uvt, bj * w + bi, point_tiles, tol)

    def _combine(self, bz: np.ndarray, bi: np.ndarray, pixels=slice(None)) -> np.ndarray:
        """Front triangle of building ``(bz, bi)`` and occluders at ``pixels``: the building wins only when
        strictly nearer."""
        if self.occ_z is None:
            return bi
        return np.where(bz < self.occ_z[pixels], bi, self.occ_i[pixels])

    def depth_buffer(self, alive: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Combined ``(Z (W*H,) float64, I (W*H,) int32)`` for live building triangles ``alive`` (Tb,) bool
        (occluders always live), computed from scratch.

        Per pixel the nearest fragment wins; among equal depths the highest triangle index; the building
        wins over an occluder only when strictly nearer.
        """
        sel = np.flatnonzero(alive)
        bz, bi = front(self.raster, self.tris, sel)
        ids = self._combine(bz, bi)
        return (bz if self.occ_z is None else np.minimum(bz, self.occ_z)), ids

    def _near(self, i0: np.ndarray, j0: np.ndarray, i1: np.ndarray, j1: np.ndarray) -> np.ndarray:
        """Triangles (building and occluders, live or not) whose bounding box may meet a pixel of the boxes
        ``[i0, i1] × [j0, j1]`` (each (M,) int64): those of the tiles holding a pixel up to a tile side
        lower, and the wide ones meeting the boxes' hull."""
        s = self.tiles.side
        cand = self.tiles.members(self.tiles.tiles_in(i0 - s + 1, j0 - s + 1, i1, j1))
        if len(self.wide) and len(i0):
            b = self.wide_box
            hit = (b[:, 0] <= i1.max()) & (b[:, 2] >= i0.min()) & (b[:, 1] <= j1.max()) & (b[:, 3] >= j0.min())
            cand = np.concatenate([cand, self.wide[hit]])
        return cand

    def _live(self, tri: np.ndarray, alive: np.ndarray) -> np.ndarray:
        """The triangles of ``tri`` that are occluders or live building triangles."""
        keep = tri >= self.n_building
        b = np.flatnonzero(~keep)
        keep[b] = alive[tri[b]]
        return tri[keep]

    def _decide(self, idx: np.ndarray, ids: np.ndarray, alive: np.ndarray) -> np.ndarray:
        """(M,) bool lit for the points ``idx`` (M,) int64 given the front buffer ``ids``."""
        coef = self.tris.coef
        w = self.raster.width
        out = np.empty(len(idx), bool)
        step = CHUNK
        for s in range(0, len(idx), step):  # chunks of points
            pt = idx[s:s + step]
            base = self.base[pt]
            u, v, t = (self.uvt[pt, k] for k in range(3))
            limit = t - self.tol
            all_front = np.ones(len(pt), bool)
            any_front = np.zeros(len(pt), bool)
            for off in (0, 1, w, w + 1):  # the four pixel centres around each point
                c = np.take(coef, ids[base + off], axis=0)
                in_front = (c[:, T0] + c[:, PA] * (u - c[:, X0])) + c[:, PB] * (v - c[:, Y0]) < limit
                all_front &= in_front
                any_front |= in_front
            lit = ~any_front
            unsure = np.flatnonzero(any_front & ~all_front)
            if len(unsure):
                lit[unsure] = ~self._exact(pt[unsure], alive)
            out[s:s + step] = lit
        return out

    def _exact(self, idx: np.ndarray, alive: np.ndarray) -> np.ndarray:
        """(M,) bool: a live triangle contains the projection of each point ``idx`` (border included) and lies
        in front of it by more than ``tol`` (the ray–triangle test along ``-d``).

        Points and the triangles near them are paired through buckets of FINE × FINE pixels: a pair when the
        triangle's bounding box meets the point's bucket."""
        r = self.raster
        uvt = self.uvt[idx]
        u, v, t = uvt[:, 0], uvt[:, 1], uvt[:, 2]
        qi = np.floor((u - r.u0) / r.pixel).astype(np.int64)
        qj = np.floor((v - r.v0) / r.pixel).astype(np.int64)
        out = np.zeros(len(idx), bool)
        cand = self._live(self._near(qi, qj, qi, qj), alive)
        if len(cand) == 0:
            return out
        fw = -(-r.width // FINE)
        fh = -(-r.height // FINE)
        if self.scratch is None:
            self.scratch = {"count": np.zeros(fw * fh, np.int64), "start": np.zeros(fw * fh, np.int64)}
        count, start = self.scratch["count"], self.scratch["start"]
        bucket = (qj // FINE) * fw + qi // FINE
        order = np.argsort(bucket, kind="stable")
        ub, first, n = np.unique(bucket[order], return_index=True, return_counts=True)
        count[ub] = n
        start[ub] = first
        try:
            bi0, bj0, bi1, bj1 = (np.clip(x // FINE, 0, lim - 1) for x, lim in
                                  zip(_pixel_box(r, np.take(self.tris.box, cand, axis=1)), (fw, fh, fw, fh)))
            bw = bi1 - bi0 + 1
            owner, local = _ragged(bw * (bj1 - bj0 + 1))
            bwo = bw[owner]
            b = (bj0[owner] + local // bwo) * fw + bi0[owner] + local % bwo
            k = count[b]
            keep = np.flatnonzero(k)
            owner, b, k = owner[keep], b[keep], k[keep]
            for a, z in _chunks(k, CHUNK):  # chunks of (triangle, point) pairs
                po, pl = _ragged(k[a:z])
                tri = cand[owner[a:z][po]]
                pt = order[start[b[a:z][po]] + pl]
                hit = self.tris.shadows(tri, u[pt], v[pt], t[pt], self.tol)
                out[pt[hit]] = True
        finally:
            count[ub] = 0
        return out

    def lit(self, alive: np.ndarray, full_above: float = 0.05) -> np.ndarray:
        """(N,) bool: points that see the sky against the rain, given live building triangles ``alive`` (Tb,).

        When fewer than ``full_above`` of the triangles changed since the last call, the previous answer
        is updated; otherwise everything is recomputed. Both give the same result.
        """
        alive = np.asarray(alive, bool)
        st = self.state
        if st is not None:
            changed = np.flatnonzero(alive != st["alive"])
            if len(changed) == 0:
                return st["lit"]
            if len(changed) <= full_above * max(self.n_building, 1):
                return self._update(alive, changed)
        ids = self.depth_buffer(alive)[1]
        lit = self._decide(np.arange(len(self.uvt), dtype=np.int64), ids, alive)
        self.state = {"alive": alive.copy(), "ids": ids, "lit": lit}
        return lit

    def _update(self, alive: np.ndarray, changed: np.ndarray) -> np.ndarray:
        st = self.state
        ids = st["ids"]  # updated in place: the map's own buffer
        lit = st["lit"].copy()
        r = self.raster
        w = r.width
        rng = Ranges.of(r, self.tris, changed)
        pixels = np.unique(rng.pixels(w))  # every pixel centre a changed triangle may cover
        if len(pixels):
            pi, pj = pixels % w, pixels // w
            cand = self._near(pi, pj, pi, pj)
            cand = cand[cand < self.n_building]
            cand = cand[alive[cand]]
            bz = np.full(len(pixels), np.inf)
            bi = np.full(len(pixels), -1, np.int32)
            slot = np.empty(len(pixels), np.int32)
            for pix, depth, tri in fragments(r, self.tris, cand):
                pos = np.minimum(np.searchsorted(pixels, pix), len(pixels) - 1)
                keep = pixels[pos] == pix
                reduce_front(bz, bi, slot, pos[keep], depth[keep], tri[keep])
            ids[pixels] = self._combine(bz, bi, pixels)
        # the points whose four centres or exact test may involve a changed triangle: their base pixel lies
        # at most one pixel below / left of its bounding box
        i0, j0, i1, j1 = _pixel_box(r, np.take(self.tris.box, changed, axis=1))
        idx = self.point_tiles.members(self.point_tiles.tiles_in(i0 - 1, j0 - 1, i1, j1))
        if len(idx):
            lit[idx] = self._decide(idx, ids, alive)
        self.state = {"alive": alive.copy(), "ids": ids, "lit": lit}
        return lit


def brute_force_shadowed(points: np.ndarray, corners: np.ndarray, direction, tol: float = 1e-6) -> np.ndarray:
    """(N,) bool reference by Möller–Trumbore: the ray ``p + s·(-d)``, ``s > tol``, hits a triangle (border
    included: barycentrics >= -BARY_TOL). ``corners`` (T, 3, 3) float64. O(N·T): for small scenes and tests."""
    d = np.asarray(direction, np.float64)
    rx, ry, rz = -d / np.linalg.norm(d)
    out = np.zeros(len(points), bool)
    v0 = corners[:, 0]
    e1 = corners[:, 1] - v0
    e2 = corners[:, 2] - v0
    pv = np.cross(-d / np.linalg.norm(d), e2)
    det = np.einsum("ij,ij->i", e1, pv)
    good = np.abs(det) > 1e-14
    inv = np.where(good, 1.0 / np.where(good, det, 1.0), 0.0)
    step = max(1, (1 << 21) // max(1, len(corners)))
    for s in range(0, len(points), step):  # chunks of points, all triangles at once
        p = points[s:s + step]
        tx = p[:, 0:1] - v0[:, 0]
        ty = p[:, 1:2] - v0[:, 1]
        tz = p[:, 2:3] - v0[:, 2]
        uu = (tx * pv[:, 0] + ty * pv[:, 1] + tz * pv[:, 2]) * inv
        qx = ty * e1[:, 2] - tz * e1[:, 1]
        qy = tz * e1[:, 0] - tx * e1[:, 2]
        qz = tx * e1[:, 1] - ty * e1[:, 0]
        vv = (rx * qx + ry * qy + rz * qz) * inv
        tt = (e2[:, 0] * qx + e2[:, 1] * qy + e2[:, 2] * qz) * inv
        hit = good & (uu >= -BARY_TOL) & (vv >= -BARY_TOL) & (1.0 - uu - vv >= -BARY_TOL) & (tt > tol)
        out[s:s + step] = hit.any(axis=1)
    return out
