"""Rain shadow map: which points see the sky against the rain direction (design.md §9).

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

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..geom.csr import local_index, offsets_of, owners, row_entries

CHUNK = 1 << 16  # triangles, points or (point, triangle) pairs per vectorized batch (temporaries stay in cache)
BARY_TOL = 1e-9  # tolerance on barycentric coordinates: borders belong to both triangles (no cracks)
MAX_PIXELS = 1 << 25  # 36 bytes a pixel (72 with occluders): 1.2 GB at the limit
SMALL_BOX = 16  # bounding boxes of up to this many pixel centres are rasterized by exact-size groups
MARGIN = 2  # pixels around the points' projections
FINE = 4  # side (pixels) of the buckets that pair unsure points with the triangles over them
TILE = 16  # side (pixels, a multiple of FINE) of the tiles indexing triangles and points for updates
SPAN_I, SPAN_J = 1, 2  # a triangle's bounding box meets the next bucket column / row too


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
    def around(cls, direction, points: np.ndarray, pixel: float, margin: int = MARGIN) -> Raster:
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



class Coefs:
    """Coefficients of projected triangles, each (K,) float64 (structure of arrays).

    ``x0, y0, t0``: the first corner's ``(u, v, t)``; with ``du = u − x0``, ``dv = v − y0`` (local, so
    large coordinates lose no precision) the depth plane is ``t0 + pa·du + pb·dv`` and the barycentrics
    ``b0 = 1 + ga0·du + gb0·dv``, ``b1 = ga1·du + gb1·dv``, ``b2 = 1 − b0 − b1``; degenerate (edge-on)
    triangles have NaN gradients and planes, so they contain nothing and lie in front of nothing.
    ``umin, vmin, umax, vmax``: bounding box; ``ok`` (K,) bool: not degenerate.
    """

    __slots__ = ("x0", "y0", "t0", "pa", "pb", "ga0", "gb0", "ga1", "gb1", "umin", "vmin", "umax", "vmax", "ok")

    def __init__(self, uvt: np.ndarray, tris: np.ndarray):
        """From projected vertices ``uvt`` (V, 3) float64 and triangles ``tris`` (K, 3) int."""
        a, b, c = (np.take(uvt, tris[:, k], axis=0) for k in range(3))  # a vertex's (u, v, t) share a cache line
        self.x0, self.y0, self.t0 = a[:, 0], a[:, 1], a[:, 2]
        x1, y1, x2, y2 = b[:, 0], b[:, 1], c[:, 0], c[:, 1]
        dx1, dy1, dt1 = x1 - self.x0, y1 - self.y0, b[:, 2] - self.t0
        dx2, dy2, dt2 = x2 - self.x0, y2 - self.y0, c[:, 2] - self.t0
        area2 = dx1 * dy2 - dy1 * dx2
        scale = np.maximum(np.maximum(np.abs(dx1), np.abs(dy1)), np.maximum(np.abs(dx2), np.abs(dy2)))
        self.ok = np.abs(area2) > 1e-12 * np.maximum(scale * scale, 1e-300)
        inv = np.divide(1.0, area2, out=np.full(len(tris), np.nan), where=self.ok)
        self.pa = (dt1 * dy2 - dt2 * dy1) * inv
        self.pb = (dt2 * dx1 - dt1 * dx2) * inv
        self.ga0 = (dy1 - dy2) * inv
        self.gb0 = (dx2 - dx1) * inv
        self.ga1 = dy2 * inv
        self.gb1 = -dx2 * inv
        self.umin = np.minimum(np.minimum(self.x0, x1), x2)
        self.vmin = np.minimum(np.minimum(self.y0, y1), y2)
        self.umax = np.maximum(np.maximum(self.x0, x1), x2)
        self.vmax = np.maximum(np.maximum(self.y0, y1), y2)

    def shadows(self, u: np.ndarray, v: np.ndarray, t: np.ndarray, tol: float) -> np.ndarray:
        """(K,) bool: triangle k contains ``(u[k], v[k])`` (border included: barycentrics >= -BARY_TOL) and lies
        in front of depth ``t[k]`` by more than ``tol`` — the ray–triangle test along ``-d``."""
        du = u - self.x0
        dv = v - self.y0
        b0 = (1.0 + self.ga0 * du) + self.gb0 * dv
        b1 = self.ga1 * du + self.gb1 * dv
        depth = (self.t0 + self.pa * du) + self.pb * dv
        return (b0 >= -BARY_TOL) & (b1 >= -BARY_TOL) & (1.0 - b0 - b1 >= -BARY_TOL) & (depth < t - tol)


def _pixel_box(raster: Raster, c: Coefs, local=slice(None)):
    """Inclusive pixel ranges ``(i0, j0, i1, j1)`` (each (K,) int64, not clamped) of the bounding boxes of
    triangles ``local`` of ``c``: the pixels whose squares they overlap."""
    p = raster.pixel
    return (np.floor((c.umin[local] - raster.u0) / p).astype(np.int64),
            np.floor((c.vmin[local] - raster.v0) / p).astype(np.int64),
            np.floor((c.umax[local] - raster.u0) / p).astype(np.int64),
            np.floor((c.vmax[local] - raster.v0) / p).astype(np.int64))


def _ragged(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For counts (T,) int64: ``(owner (S,), local (S,))`` with ``local`` running 0..count-1 per owner."""
    return owners(counts), local_index(counts)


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


def _box_cells(i0: np.ndarray, j0: np.ndarray, i1: np.ndarray, j1: np.ndarray, width: int) -> tuple:
    """``(owner, cell)``: every cell ``j·width + i`` of every box ``[i0, i1] × [j0, j1]`` (int64 each)."""
    bw = np.maximum(i1 - i0 + 1, 0)
    owner, local = _ragged(bw * np.maximum(j1 - j0 + 1, 0))
    bwo = bw[owner]
    return owner, (j0[owner] + local // bwo) * width + i0[owner] + local % bwo


def fragments(raster: Raster, c: Coefs, local: np.ndarray, tri: np.ndarray):
    """Fragments of triangles ``local`` (K,) int64 of ``c`` (global indices ``tri`` (len(c),) int64), in
    batches ``(pixel (F,) int64, depth (F,) float64, tri (F,) int64, pa (F,), pb (F,) float64)``.

    A pixel gets a fragment when its centre lies inside the triangle (barycentrics >= -BARY_TOL, so shared
    edges are covered by both triangles and a closed surface has no cracks). A fragment's values are a
    function of its triangle and pixel only (whatever the batch), so any subset rasterizes identically.
    """
    w_all = raster.width
    p = raster.pixel
    i0 = np.ceil((c.umin[local] - raster.u0) / p - 0.5).astype(np.int64)
    i1 = np.floor((c.umax[local] - raster.u0) / p - 0.5).astype(np.int64)
    j0 = np.ceil((c.vmin[local] - raster.v0) / p - 0.5).astype(np.int64)
    j1 = np.floor((c.vmax[local] - raster.v0) / p - 0.5).astype(np.int64)
    np.clip(i0, 0, raster.width - 1, out=i0)
    np.clip(j0, 0, raster.height - 1, out=j0)
    np.clip(i1, -1, raster.width - 1, out=i1)
    np.clip(j1, -1, raster.height - 1, out=j1)
    ok = c.ok[local]
    bw = np.where(ok, np.maximum(i1 - i0 + 1, 0), 0)
    bh = np.where(ok, np.maximum(j1 - j0 + 1, 0), 0)
    counts = bw * bh
    small = (counts > 0) & (counts <= SMALL_BOX)
    key = np.where(small, bh * (SMALL_BOX + 1) + bw, -1)
    for k in np.unique(key[small]):  # a few distinct small box sizes
        h, w = divmod(int(k), SMALL_BOX + 1)
        g = np.flatnonzero(key == k)
        lg = local[g]
        x0, y0, t0, pa, pb = (x[lg][:, None] for x in (c.x0, c.y0, c.t0, c.pa, c.pb))
        gi, gj = i0[g], j0[g]
        du = (raster.u0 + ((gi[:, None] + np.arange(w)) + 0.5) * p) - x0  # (K, w)
        dv = (raster.v0 + ((gj[:, None] + np.arange(h)) + 0.5) * p) - y0  # (K, h)
        b0 = (1.0 + c.ga0[lg][:, None] * du)[:, None, :] + (c.gb0[lg][:, None] * dv)[:, :, None]
        b1 = (c.ga1[lg][:, None] * du)[:, None, :] + (c.gb1[lg][:, None] * dv)[:, :, None]
        inside = (b0 >= -BARY_TOL) & (b1 >= -BARY_TOL) & (1.0 - b0 - b1 >= -BARY_TOL)
        kk, yy, xx = np.nonzero(inside)
        depth = (t0 + pa * du)[kk, xx] + (pb * dv)[kk, yy]
        yield (gj[kk] + yy) * w_all + (gi[kk] + xx), depth, tri[lg[kk]], pa[kk, 0], pb[kk, 0]
    large = np.where(counts > SMALL_BOX, counts, 0)
    for a, b in _chunks(large, CHUNK):  # whole large triangles, about CHUNK pixels at a time
        owner, loc = _ragged(large[a:b])
        if len(owner) == 0:
            continue
        g = owner + a
        lg = local[g]
        pi = i0[g] + loc % bw[g]
        pj = j0[g] + loc // bw[g]
        du = (raster.u0 + (pi + 0.5) * p) - c.x0[lg]
        dv = (raster.v0 + (pj + 0.5) * p) - c.y0[lg]
        b0 = (1.0 + c.ga0[lg] * du) + c.gb0[lg] * dv
        b1 = c.ga1[lg] * du + c.gb1[lg] * dv
        inside = np.flatnonzero((b0 >= -BARY_TOL) & (b1 >= -BARY_TOL) & (1.0 - b0 - b1 >= -BARY_TOL))
        li = lg[inside]
        depth = (c.t0[li] + c.pa[li] * du[inside]) + c.pb[li] * dv[inside]
        yield pj[inside] * w_all + pi[inside], depth, tri[li], c.pa[li], c.pb[li]


class Buffer:
    """Per pixel the front triangle and its plane: ``plane`` (P, 4) float64 rows ``(z, pa, pb, id)`` — the
    depth at the pixel centre, the slopes along u and v, and the triangle index + 1 (0: an empty pixel,
    whose other values are 0). One pixel is half a cache line; a new buffer is all zeros (its memory is only
    touched where triangles land). P is the raster's pixel count or the length of a pixel list."""

    __slots__ = ("plane",)

    def __init__(self, n: int):
        self.plane = np.zeros((n, 4))

    @property
    def z(self) -> np.ndarray:
        """(P,) float64 depth at the pixel centres, +inf where empty."""
        return np.where(self.plane[:, 3] > 0, self.plane[:, 0], np.inf)

    @property
    def ids(self) -> np.ndarray:
        """(P,) int32 front triangle, -1 where empty."""
        return (self.plane[:, 3] - 1).astype(np.int32)

    def reduce(self, slot: np.ndarray, loc: np.ndarray, depth: np.ndarray, tri: np.ndarray, pa: np.ndarray,
               pb: np.ndarray) -> None:
        """In place: locations ``loc`` keep the front-most of themselves and the fragments (smallest depth,
        then highest triangle index), whatever the order of the fragments.

        ``slot`` (P,) int32 scratch; the fragment arrays are (F,). Each round writes one winner per location
        and drops the fragments no better than it.
        """
        plane = self.plane
        key = tri + 1.0
        while len(loc):
            cur = np.take(plane, loc, axis=0)
            cz = np.where(cur[:, 3] > 0, cur[:, 0], np.inf)
            better = (depth < cz) | ((depth == cz) & (key > cur[:, 3]))
            keep = np.flatnonzero(better)
            loc, depth, key, pa, pb = loc[keep], depth[keep], key[keep], pa[keep], pb[keep]
            if len(loc) == 0:
                return
            k = np.arange(len(loc), dtype=slot.dtype)
            slot[loc] = k
            won = slot[loc] == k
            plane[loc[won]] = np.stack([depth[won], pa[won], pb[won], key[won]], axis=1)
            lost = np.flatnonzero(~won)
            loc, depth, key, pa, pb = loc[lost], depth[lost], key[lost], pa[lost], pb[lost]

    def merge(self, other: Buffer, at=slice(None)) -> Buffer:
        """``self`` where strictly nearer than ``other`` (at pixels ``at``), else ``other``: a new Buffer."""
        mine, theirs = self.plane, other.plane[at]
        closer = (mine[:, 3] > 0) & ((theirs[:, 3] == 0) | (mine[:, 0] < theirs[:, 0]))
        out = Buffer.__new__(Buffer)
        out.plane = np.where(closer[:, None], mine, theirs)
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
        """The tile side (pixels, TILE times a power of two) for which the tile count fits 16 bits."""
        side = TILE
        while -(-raster.width // side) * -(-raster.height // side) > 1 << 16:
            side *= 2
        return side

    @classmethod
    def build(cls, raster: Raster, side: int, items: np.ndarray, i: np.ndarray, j: np.ndarray) -> TileIndex:
        """Group ``items`` (K,) int by the tile of their pixel ``(i, j)`` (each (K,) int, in the raster)."""
        tw = -(-raster.width // side)
        th = -(-raster.height // side)
        key = (j // side).astype(np.uint16)  # tile counts fit 16 bits
        key *= np.uint16(tw)
        key += (i // side).astype(np.uint16)
        order = np.argsort(key, kind="stable")  # a radix sort of 16-bit keys
        ptr = offsets_of(np.bincount(key, minlength=tw * th))
        return cls(side, tw, th, ptr, items[order])

    def tiles_in(self, i0: np.ndarray, j0: np.ndarray, i1: np.ndarray, j1: np.ndarray) -> np.ndarray:
        """Sorted distinct tiles meeting the pixel boxes ``[i0, i1] × [j0, j1]`` (each (M,) int64; clamped)."""
        ti0 = np.clip(i0 // self.side, 0, self.tw - 1)
        tj0 = np.clip(j0 // self.side, 0, self.th - 1)
        ti1 = np.clip(i1 // self.side, 0, self.tw - 1)
        tj1 = np.clip(j1 // self.side, 0, self.th - 1)
        return np.unique(_box_cells(ti0, tj0, ti1, tj1, self.tw)[1])

    def members(self, tiles: np.ndarray) -> np.ndarray:
        """The items of ``tiles`` (distinct), tile by tile."""
        return self.items[row_entries(self.ptr, tiles)[0]]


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

    def depth_buffer(self, alive: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Combined ``(Z (W*H,) float64, I (W*H,) int32)`` for live building triangles ``alive`` (Tb,) bool
        (occluders always live), computed from scratch.

        Per pixel the nearest fragment wins; among equal depths the highest triangle index; the building
        wins over an occluder only when strictly nearer.
        """
        buf = self._front(np.asarray(alive, bool))
        if self.occ is not None:
            buf = buf.merge(self.occ)
        return buf.z, buf.ids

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
