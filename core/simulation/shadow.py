"""Rain shadow map: which points see the sky against the rain direction (design.md §9).

An orthographic depth buffer along the rain direction ``d`` (unit, pointing down): a position ``p``
projects to ``(u, v) = (p·e1, p·e2)`` on the image plane (``e1, e2 ⟂ d``) and has depth ``t = p·d``
(smaller = nearer the sky). Triangles are rasterized vectorized — small ones (grid cells) in groups of
equal bounding-box size by broadcasting, large ones (occluders) in bounding-box chunks: every pixel
centre inside a triangle gets a fragment ``(pixel, depth, triangle)``; the buffer keeps the front-most
fragment per pixel (its triangle ``I``).

A point is decided from the four pixel centres around its projection. At each centre the front
triangle's plane is evaluated *at the point's own (u, v)* — the exact form of a slope-scaled depth
bias, so a sloped or grazing surface never shadows itself:

- every centre is covered by a surface lying in front of the point (by more than ``tol``) → shadowed;
- every centre is empty or its surface passes through / behind the point → lit;
- otherwise (a silhouette edge, a crease, a hole border passes by) → an exact test against the
  triangles of the point's bucket (a coarse 2D grid of triangle lists): shadowed when a triangle
  contains the point's projection (border included) and lies in front of it by more than ``tol``.
  The point's own triangles pass through it, so they never shadow it.

The exact test is the ray–triangle test along ``-d`` (orthographic barycentrics equal Möller–Trumbore's),
so the map agrees with brute-force ray casting except for occluders thinner than a pixel.
Occluders (static meshes) are rasterized once; the building's fragments are kept, and when some
building triangles die (holes) or come back, only the pixels holding their fragments are reduced again
and only the points around those pixels decided again (:meth:`ShadowMap.lit`), with the same rules,
so the answer is bit-identical to a fresh map's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

CHUNK = 1 << 21  # candidate pixels processed per vectorized chunk
BARY_TOL = 1e-9  # tolerance on barycentric coordinates: borders belong to both triangles (no cracks)
MAX_PIXELS = 1 << 25  # about 0.6 GB of buffers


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
    def around(cls, direction, points: np.ndarray, pixel: float, margin: int = 3) -> Raster:
        """A raster covering the projections of ``points`` (N, 3) plus ``margin`` pixels."""
        if not (pixel > 0 and np.isfinite(pixel)):
            raise ParameterError(f"rain_cast.pixel_size = {pixel!r}: expected a positive number of metres")
        d, e1, e2 = rain_basis(direction)
        if len(points) == 0:
            return cls(d, e1, e2, 0.0, 0.0, pixel, 1, 1)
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
    """Projected triangles, each (T,) float64 unless noted.

    ``x0, y0, t0``: the first corner's ``(u, v, t)``; barycentrics are ``b0 = 1 + ga0·du + gb0·dv``,
    ``b1 = ga1·du + gb1·dv``, ``b2 = 1 − b0 − b1`` and the depth plane ``t0 + pa·du + pb·dv`` with
    ``du = u − x0``, ``dv = v − y0`` (local, so large coordinates lose no precision). ``lo``, ``hi``
    (T, 2): bounding box in ``(u, v)``. ``ok`` (T,) bool: not degenerate (edge-on) in projection.
    """

    x0: np.ndarray
    y0: np.ndarray
    t0: np.ndarray
    ga0: np.ndarray
    gb0: np.ndarray
    ga1: np.ndarray
    gb1: np.ndarray
    pa: np.ndarray
    pb: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    ok: np.ndarray

    @classmethod
    def from_points(cls, raster: Raster, corners: np.ndarray) -> Triangles:
        """From (T, 3, 3) float64 world-space triangle corners."""
        c = np.asarray(corners, np.float64).reshape(-1, 3)
        return cls.from_indexed(raster, c, np.arange(len(c), dtype=np.int64).reshape(-1, 3))

    @classmethod
    def from_indexed(cls, raster: Raster, verts: np.ndarray, tris: np.ndarray) -> Triangles:
        """From vertices (V, 3) float64 and triangles (T, 3) int of vertex indices (projected once per vertex)."""
        uvt = raster.project(np.asarray(verts, np.float64))
        pu, pv, pt = (np.ascontiguousarray(uvt[:, k]) for k in range(3))
        a, b, c = (np.ascontiguousarray(tris[:, k]) for k in range(3))
        x0, y0, t0 = pu[a], pv[a], pt[a]
        x1, y1, x2, y2 = pu[b], pv[b], pu[c], pv[c]
        dx1, dy1, dt1 = x1 - x0, y1 - y0, pt[b] - t0
        dx2, dy2, dt2 = x2 - x0, y2 - y0, pt[c] - t0
        area2 = dx1 * dy2 - dy1 * dx2
        scale = np.maximum(np.maximum(np.abs(dx1), np.abs(dy1)), np.maximum(np.abs(dx2), np.abs(dy2))) ** 2
        ok = np.abs(area2) > 1e-12 * np.maximum(scale, 1e-300)
        inv = np.where(ok, 1.0 / np.where(ok, area2, 1.0), 0.0)
        ga0 = (dy1 - dy2) * inv
        gb0 = (dx2 - dx1) * inv
        ga1 = dy2 * inv
        gb1 = -dx2 * inv
        pa = (dt1 * dy2 - dt2 * dy1) * inv
        pb = (dt2 * dx1 - dt1 * dx2) * inv
        lo = np.stack([np.minimum(np.minimum(x0, x1), x2), np.minimum(np.minimum(y0, y1), y2)], axis=1)
        hi = np.stack([np.maximum(np.maximum(x0, x1), x2), np.maximum(np.maximum(y0, y1), y2)], axis=1)
        return cls(x0, y0, t0, ga0, gb0, ga1, gb1, pa, pb, lo, hi, ok)

    @classmethod
    def concat(cls, parts: list[Triangles]) -> Triangles:
        """The triangles of ``parts``, in order."""
        return cls(*(np.concatenate([getattr(p, f) for p in parts]) for f in
                     ("x0", "y0", "t0", "ga0", "gb0", "ga1", "gb1", "pa", "pb", "lo", "hi", "ok")))

    def __len__(self) -> int:
        return len(self.x0)

    def take(self, sel) -> Triangles:
        """The triangles ``sel`` (slice, index or mask)."""
        return Triangles(*(getattr(self, f)[sel] for f in ("x0", "y0", "t0", "ga0", "gb0", "ga1", "gb1", "pa", "pb",
                                                            "lo", "hi", "ok")))

    def depth_at(self, tri: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Depth of the planes of triangles ``tri`` at ``(u, v)`` (all (M,)), float64."""
        return self.t0[tri] + self.pa[tri] * (u - self.x0[tri]) + self.pb[tri] * (v - self.y0[tri])

    def inside(self, tri: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(M,) bool: ``(u, v)`` inside or on the border of triangle ``tri`` (barycentrics >= -BARY_TOL)."""
        du = u - self.x0[tri]
        dv = v - self.y0[tri]
        b0 = 1.0 + self.ga0[tri] * du + self.gb0[tri] * dv
        b1 = self.ga1[tri] * du + self.gb1[tri] * dv
        return self.ok[tri] & (b0 >= -BARY_TOL) & (b1 >= -BARY_TOL) & (1.0 - b0 - b1 >= -BARY_TOL)


def _bbox_pixels(raster: Raster, tris: Triangles, cell: float, limit_w: int, limit_h: int):
    """Per triangle the inclusive index range of the cells (size ``cell``, origin u0/v0) whose *centres*
    fall inside its bounding box, clamped to ``limit_w`` × ``limit_h``; ``(i0, i1, j0, j1)`` int64."""
    umin, vmin = tris.lo[:, 0], tris.lo[:, 1]
    umax, vmax = tris.hi[:, 0], tris.hi[:, 1]
    i0 = np.ceil((umin - raster.u0) / cell - 0.5).astype(np.int64)
    i1 = np.floor((umax - raster.u0) / cell - 0.5).astype(np.int64)
    j0 = np.ceil((vmin - raster.v0) / cell - 0.5).astype(np.int64)
    j1 = np.floor((vmax - raster.v0) / cell - 0.5).astype(np.int64)
    np.clip(i0, 0, limit_w - 1, out=i0)
    np.clip(j0, 0, limit_h - 1, out=j0)
    np.clip(i1, -1, limit_w - 1, out=i1)
    np.clip(j1, -1, limit_h - 1, out=j1)
    return i0, i1, j0, j1


def _ragged(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For counts (T,) int64: ``(owner (S,), local (S,))`` with ``local`` running 0..count-1 per owner."""
    owner = np.repeat(np.arange(len(counts), dtype=np.int64), counts)
    starts = np.cumsum(counts) - counts
    local = np.arange(int(counts.sum()), dtype=np.int64) - np.repeat(starts, counts)
    return owner, local


def _chunks(counts: np.ndarray, limit: int):
    """Consecutive slices of triangles whose total candidate count stays near ``limit``."""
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


def _fragments(raster: Raster, tris: Triangles, tri: np.ndarray, pi: np.ndarray, pj: np.ndarray):
    """Inside test and depth of candidate pixel centres ``(pi, pj)`` of triangles ``tri`` (broadcastable)."""
    du = raster.u0 + (pi + 0.5) * raster.pixel - tris.x0[tri]
    dv = raster.v0 + (pj + 0.5) * raster.pixel - tris.y0[tri]
    b0 = 1.0 + tris.ga0[tri] * du + tris.gb0[tri] * dv
    b1 = tris.ga1[tri] * du + tris.gb1[tri] * dv
    inside = (b0 >= -BARY_TOL) & (b1 >= -BARY_TOL) & (1.0 - b0 - b1 >= -BARY_TOL)
    depth = tris.t0[tri] + tris.pa[tri] * du + tris.pb[tri] * dv
    return inside, depth


SMALL_BOX = 16  # bounding boxes of up to this many pixels are rasterized by exact-size groups


def rasterize(raster: Raster, tris: Triangles) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fragments of ``tris``: ``(pixel (F,) int64, depth (F,) float64, tri (F,) int32)``, sorted by triangle.

    A pixel gets a fragment when its centre lies inside the triangle (barycentrics >= -BARY_TOL, so shared
    edges are covered by both triangles and a closed surface has no cracks). Degenerate (edge-on) triangles
    have none. Small triangles (grid cells) are handled in groups of equal bounding-box size by
    broadcasting; large ones (occluders) in chunks of about CHUNK candidate pixels.
    """
    i0, i1, j0, j1 = _bbox_pixels(raster, tris, raster.pixel, raster.width, raster.height)
    bw = np.maximum(i1 - i0 + 1, 0)
    bh = np.maximum(j1 - j0 + 1, 0)
    counts = np.where(tris.ok, bw * bh, 0)
    out_p, out_d, out_t = [], [], []
    small = (counts > 0) & (counts <= SMALL_BOX)
    key = np.where(small, bh * (SMALL_BOX + 1) + bw, -1)
    for k in np.unique(key[small]):  # a few distinct small box sizes
        h, w = divmod(int(k), SMALL_BOX + 1)
        sel = np.flatnonzero(key == k)
        step = max(1, CHUNK // (w * h))
        for s in range(0, len(sel), step):  # chunks of triangles
            tri = sel[s:s + step][:, None, None]
            pi = i0[tri] + np.arange(w)[None, None, :]
            pj = j0[tri] + np.arange(h)[None, :, None]
            inside, depth = _fragments(raster, tris, tri, pi, pj)
            out_p.append((pj * raster.width + pi)[inside])
            out_d.append(depth[inside])
            out_t.append(np.broadcast_to(tri, inside.shape)[inside].astype(np.int32))
    large = np.where(counts > SMALL_BOX, counts, 0)
    for a, b in _chunks(large, CHUNK):  # a few chunks of whole large triangles
        owner, local = _ragged(large[a:b])
        if len(owner) == 0:
            continue
        tri = owner + a
        w = bw[tri]
        pi = i0[tri] + local % w
        pj = j0[tri] + local // w
        inside, depth = _fragments(raster, tris, tri, pi, pj)
        out_p.append(pj[inside] * raster.width + pi[inside])
        out_d.append(depth[inside])
        out_t.append(tri[inside].astype(np.int32))
    if not out_p:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int32)
    pix, dep, tri = np.concatenate(out_p), np.concatenate(out_d), np.concatenate(out_t)
    order = np.argsort(tri, kind="stable")
    return pix[order], dep[order], tri[order]


def front(raster: Raster, pixel: np.ndarray, depth: np.ndarray, tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Depth buffer of fragments: ``(Z (W*H,) float64, +inf where empty; I (W*H,) int32, -1 where empty)``.

    The front-most fragment wins; among equal depths the highest triangle index.
    """
    z = np.full(raster.width * raster.height, np.inf)
    ids = np.full(raster.width * raster.height, -1, np.int32)
    if len(pixel):
        np.minimum.at(z, pixel, depth)
        win = depth == z[pixel]
        np.maximum.at(ids, pixel[win], tri[win].astype(np.int32))
    return z, ids


@dataclass
class Buckets:
    """Triangle lists per coarse 2D bucket (``size`` metres, same origin as the raster), CSR by bucket."""

    size: float
    width: int
    height: int
    indptr: np.ndarray
    tris: np.ndarray

    @classmethod
    def build(cls, raster: Raster, tris: Triangles, size: float) -> Buckets:
        """Insert every non-degenerate triangle into every bucket its bounding box overlaps."""
        w = max(1, int(np.ceil(raster.width * raster.pixel / size)) + 1)
        h = max(1, int(np.ceil(raster.height * raster.pixel / size)) + 1)
        umin, vmin = tris.lo[:, 0], tris.lo[:, 1]
        umax, vmax = tris.hi[:, 0], tris.hi[:, 1]
        i0 = np.clip(np.floor((umin - raster.u0) / size), 0, w - 1).astype(np.int64)
        i1 = np.clip(np.floor((umax - raster.u0) / size), -1, w - 1).astype(np.int64)
        j0 = np.clip(np.floor((vmin - raster.v0) / size), 0, h - 1).astype(np.int64)
        j1 = np.clip(np.floor((vmax - raster.v0) / size), -1, h - 1).astype(np.int64)
        bw = np.maximum(i1 - i0 + 1, 0)
        bh = np.maximum(j1 - j0 + 1, 0)
        counts = np.where(tris.ok, bw * bh, 0)
        owner, local = _ragged(counts)
        bucket = (j0[owner] + local // bw[owner]) * w + i0[owner] + local % bw[owner]
        order = np.argsort(bucket, kind="stable")
        indptr = np.zeros(w * h + 1, np.int64)
        np.cumsum(np.bincount(bucket, minlength=w * h), out=indptr[1:])
        return cls(size, w, h, indptr, owner[order].astype(np.int32))

    def of(self, raster: Raster, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(M,) int64 bucket index of positions ``(u, v)``."""
        i = np.clip(np.floor((u - raster.u0) / self.size), 0, self.width - 1).astype(np.int64)
        j = np.clip(np.floor((v - raster.v0) / self.size), 0, self.height - 1).astype(np.int64)
        return j * self.width + i


def exact_shadowed(raster: Raster, tris: Triangles, buckets: Buckets, alive: np.ndarray, uvt: np.ndarray,
                   tol: float) -> np.ndarray:
    """(M,) bool: a live triangle contains the projection of each point ``uvt`` (M, 3) (border included) and
    lies in front of it by more than ``tol``. Vectorized over (point, bucket triangle) pairs in chunks."""
    m = len(uvt)
    out = np.zeros(m, bool)
    if m == 0:
        return out
    b = buckets.of(raster, uvt[:, 0], uvt[:, 1])
    start = buckets.indptr[b]
    counts = buckets.indptr[b + 1] - start
    for a, z in _chunks(counts, CHUNK):  # a few chunks of points
        owner, local = _ragged(counts[a:z])
        if len(owner) == 0:
            continue
        pt = owner + a
        tri = buckets.tris[start[pt] + local]
        keep = alive[tri]
        pt, tri = pt[keep], tri[keep]
        u, v, t = uvt[pt, 0], uvt[pt, 1], uvt[pt, 2]
        hit = tris.inside(tri, u, v) & (tris.depth_at(tri, u, v) < t - tol)
        out[pt[hit]] = True
    return out


@dataclass
class ShadowMap:
    """Shadow map of a static occluder part plus a building part whose triangles can die (or come back).

    Build with :meth:`build`; :meth:`lit` gives the per-point result for a set of live building
    triangles. The map remembers its last answer: when only some triangles changed, only the pixels
    holding their fragments are reduced again and only the points around those pixels (or whose exact
    test could involve them) are decided again — with the same rules, so the answer is exactly the one a
    fresh map would give.
    """

    raster: Raster
    tris: Triangles  # building triangles first, then occluders
    n_building: int
    frag: tuple[np.ndarray, np.ndarray, np.ndarray]  # building fragments (pixel, depth, tri), by triangle
    tri_ptr: np.ndarray  # (Tb + 1,) fragment range of each building triangle
    by_pixel: np.ndarray  # fragment indices sorted by pixel (stable)
    upix: np.ndarray  # distinct pixels holding building fragments, sorted
    uptr: np.ndarray  # (len(upix) + 1,) range of each of them in by_pixel
    occ_z: np.ndarray
    occ_i: np.ndarray
    buckets: Buckets
    uvt: np.ndarray  # (N, 3) projected points
    corners: np.ndarray  # (N, 4) int64 pixel indices of the four centres around each point
    point_bucket: np.ndarray  # (N,) int64
    by_base: np.ndarray  # points sorted by their first corner pixel (stable)
    base_sorted: np.ndarray  # that pixel, in the same order
    by_bucket: np.ndarray  # points sorted by bucket (stable)
    bucket_sorted: np.ndarray
    tol: float
    state: dict | None = None  # last answer: alive, ids, lit, unsure

    @classmethod
    def build(cls, direction, points: np.ndarray, building, occluders, pixel: float, tol: float = 1e-6,
              bucket_pixels: int = 4) -> ShadowMap:
        """From the points (N, 3) float64 and the building and occluder triangles, each either a (T, 3, 3)
        float64 array of corners or a pair ``(vertices (V, 3) float64, triangles (T, 3) int)`` (or None)."""
        raster = Raster.around(direction, points, pixel)

        def tri_set(x) -> Triangles:
            if x is None:
                return Triangles.from_points(raster, np.zeros((0, 3, 3)))
            if isinstance(x, tuple):
                return Triangles.from_indexed(raster, x[0], np.asarray(x[1], np.int64).reshape(-1, 3))
            return Triangles.from_points(raster, x)

        bld = tri_set(building)
        oct_ = tri_set(occluders)
        nb = len(bld)
        tris = Triangles.concat([bld, oct_])
        frag = rasterize(raster, bld)
        tri_ptr = np.zeros(nb + 1, np.int64)
        np.cumsum(np.bincount(frag[2], minlength=nb), out=tri_ptr[1:])
        by_pixel = np.argsort(frag[0], kind="stable")
        sp = frag[0][by_pixel]
        starts = np.flatnonzero(np.r_[True, sp[1:] != sp[:-1]]) if len(sp) else np.zeros(0, np.int64)
        upix = sp[starts]
        uptr = np.append(starts, len(sp)).astype(np.int64)
        op, od, ot = rasterize(raster, oct_)
        occ_z, occ_i = front(raster, op, od, ot + np.int32(nb))
        buckets = Buckets.build(raster, tris, bucket_pixels * raster.pixel)
        uvt = raster.project(points)
        fi = (uvt[:, 0] - raster.u0) / raster.pixel - 0.5
        fj = (uvt[:, 1] - raster.v0) / raster.pixel - 0.5
        i0 = np.clip(np.floor(fi).astype(np.int64), 0, max(raster.width - 2, 0))
        j0 = np.clip(np.floor(fj).astype(np.int64), 0, max(raster.height - 2, 0))
        base = j0 * raster.width + i0
        corners = np.stack([base, base + 1, base + raster.width, base + raster.width + 1], axis=1)
        np.minimum(corners, raster.width * raster.height - 1, out=corners)
        point_bucket = buckets.of(raster, uvt[:, 0], uvt[:, 1])
        by_base = np.argsort(corners[:, 0], kind="stable")
        by_bucket = np.argsort(point_bucket, kind="stable")
        return cls(raster, tris, nb, frag, tri_ptr, by_pixel, upix, uptr, occ_z, occ_i, buckets, uvt, corners,
                   point_bucket, by_base, corners[by_base, 0], by_bucket, point_bucket[by_bucket], tol)

    def depth_buffer(self, alive: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Combined ``(Z, I)`` for live building triangles ``alive`` (Tb,) bool (occluders always live).

        Per pixel the nearest fragment wins; among equal depths the highest triangle index; the building
        wins over an occluder only when strictly nearer.
        """
        p, d, t = self.frag
        keep = alive[t]
        bz, bi = front(self.raster, p[keep], d[keep], t[keep])
        closer = bz < self.occ_z
        return np.where(closer, bz, self.occ_z), np.where(closer, bi, self.occ_i)

    def _repixel(self, pixels: np.ndarray, alive: np.ndarray, ids: np.ndarray) -> None:
        """Reduce again the (sorted, distinct) ``pixels`` holding building fragments, in place in ``ids``."""
        pos = np.searchsorted(self.upix, pixels)
        start = self.uptr[pos]
        counts = self.uptr[pos + 1] - start
        owner = np.repeat(np.arange(len(pixels), dtype=np.int64), counts)
        f = self.by_pixel[np.repeat(start - np.cumsum(counts) + counts, counts)
                          + np.arange(int(counts.sum()), dtype=np.int64)]
        d = np.where(alive[self.frag[2][f]], self.frag[1][f], np.inf)
        seg = np.cumsum(counts) - counts
        bz = np.minimum.reduceat(d, seg)
        win = np.isfinite(d) & (d == bz[owner])
        bi = np.maximum.reduceat(np.where(win, self.frag[2][f], -1), seg).astype(np.int32)
        oz = self.occ_z[pixels]
        closer = bz < oz
        ids[pixels] = np.where(closer, bi, self.occ_i[pixels])

    def _decide(self, idx: np.ndarray, ids: np.ndarray, alive: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(lit, unsure)`` (M,) bool for the points ``idx`` (M,) int64 given the front buffer ``ids``."""
        m = len(idx)
        uvt = self.uvt[idx]
        u, v, t = uvt[:, 0], uvt[:, 1], uvt[:, 2]
        all_front = np.ones(m, bool)
        all_clear = np.ones(m, bool)
        for k in range(4):  # the four pixel centres around each point
            g = ids[self.corners[idx, k]]
            covered = g >= 0
            depth = self.tris.depth_at(np.where(covered, g, 0), u, v)
            in_front = covered & (depth < t - self.tol)
            all_front &= in_front
            all_clear &= ~in_front
        lit = all_clear.copy()
        unsure = ~all_front & ~all_clear
        if unsure.any():
            live = np.concatenate([alive, np.ones(len(self.tris) - self.n_building, bool)])
            lit[unsure] = ~exact_shadowed(self.raster, self.tris, self.buckets, live, uvt[unsure], self.tol)
        return lit, unsure

    def _tri_buckets(self, tri: np.ndarray) -> np.ndarray:
        """Sorted distinct buckets the bounding boxes of triangles ``tri`` overlap, int64."""
        bk = self.buckets
        lo = np.floor((self.tris.lo[tri] - [self.raster.u0, self.raster.v0]) / bk.size).astype(np.int64)
        hi = np.floor((self.tris.hi[tri] - [self.raster.u0, self.raster.v0]) / bk.size).astype(np.int64)
        i0, j0 = np.clip(lo[:, 0], 0, bk.width - 1), np.clip(lo[:, 1], 0, bk.height - 1)
        i1, j1 = np.clip(hi[:, 0], -1, bk.width - 1), np.clip(hi[:, 1], -1, bk.height - 1)
        bw = np.maximum(i1 - i0 + 1, 0)
        counts = bw * np.maximum(j1 - j0 + 1, 0)
        owner, local = _ragged(counts)
        return np.unique((j0[owner] + local // bw[owner]) * bk.width + i0[owner] + local % bw[owner])

    @staticmethod
    def _members(keys: np.ndarray, sorted_keys: np.ndarray, order: np.ndarray) -> np.ndarray:
        """Points whose key (``sorted_keys``, in ``order``) is one of ``keys`` (sorted, distinct)."""
        a = np.searchsorted(sorted_keys, keys, side="left")
        b = np.searchsorted(sorted_keys, keys, side="right")
        counts = b - a
        return order[np.repeat(a - np.cumsum(counts) + counts, counts) + np.arange(int(counts.sum()))]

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
        lit, unsure = self._decide(np.arange(len(self.uvt), dtype=np.int64), ids, alive)
        self.state = {"alive": alive.copy(), "ids": ids, "lit": lit, "unsure": unsure}
        return lit

    def _update(self, alive: np.ndarray, changed: np.ndarray) -> np.ndarray:
        st = self.state
        ids = st["ids"]  # updated in place: the map's own buffer
        start = self.tri_ptr[changed]
        counts = self.tri_ptr[changed + 1] - start
        f = np.repeat(start - np.cumsum(counts) + counts, counts) + np.arange(int(counts.sum()), dtype=np.int64)
        pixels = np.unique(self.frag[0][f])
        lit, unsure = st["lit"].copy(), st["unsure"].copy()
        moved = np.zeros(0, np.int64)
        if len(pixels):
            old = ids[pixels].copy()
            self._repixel(pixels, alive, ids)
            moved = pixels[ids[pixels] != old]
        w = self.raster.width
        bases = np.unique(np.concatenate([moved, moved - 1, moved - w, moved - w - 1]))
        redo = [self._members(bases, self.base_sorted, self.by_base)]
        buckets = self._tri_buckets(changed)
        around = self._members(buckets, self.bucket_sorted, self.by_bucket)
        redo.append(around[unsure[around]])
        idx = np.unique(np.concatenate(redo))
        if len(idx):
            lit[idx], unsure[idx] = self._decide(idx, ids, alive)
        self.state = {"alive": alive.copy(), "ids": ids, "lit": lit, "unsure": unsure}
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
