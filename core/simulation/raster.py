"""The rasterizer of the rain shadow map (:mod:`core.simulation.shadow`, whose docstring describes the method):
the image plane of a rain direction, projected triangles' depth planes and barycentrics, their fragments, the
per-pixel front buffer and the tile index used for updates."""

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
