"""Rain shadow map: which points see the sky against the rain direction (design.md §9).

An orthographic depth buffer along the rain direction ``d`` (unit, pointing down): a position ``p``
projects to ``(u, v) = (p·e1, p·e2)`` on the image plane (``e1, e2 ⟂ d``) and has depth ``t = p·d``
(smaller = nearer the sky). Triangles are rasterized vectorized in bounding-box chunks: every pixel
centre inside a triangle gets a fragment ``(pixel, depth, triangle)``; the buffer keeps the front-most
fragment per pixel (depth ``Z`` and triangle ``I``).

A point is decided from the four pixel centres around its projection. At each centre the front
triangle's plane is evaluated *at the point's own (u, v)* (so a sloped surface needs no depth bias):

- every centre is covered by a surface lying in front of the point (by more than ``tol``) → shadowed;
- every centre is empty or its surface passes through / behind the point → lit;
- otherwise (a silhouette edge, a crease, a hole border passes by) → an exact test against the
  triangles of the point's bucket (a coarse 2D grid of triangle lists): shadowed when a triangle
  contains the point's projection (border included) and lies in front of it by more than ``tol``.
  The point's own triangles pass through it, so they never shadow it.

The exact test is the ray–triangle test along ``-d`` (orthographic barycentrics equal Möller–Trumbore's),
so the map agrees with brute-force ray casting except for occluders thinner than a pixel.
Occluders (static meshes) are rasterized once; the building's fragments are kept and only re-reduced
when the set of live triangles changes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

CHUNK = 1 << 21  # candidate pixels processed per vectorized chunk
BARY_TOL = 1e-9  # tolerance on barycentric coordinates: borders belong to both triangles (no cracks)
MAX_PIXELS = 1 << 27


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
        return np.stack([pts @ self.e1, pts @ self.e2, pts @ self.d], axis=-1)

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
    """Projected triangles: ``uv`` (T, 3, 2) float64, ``plane`` (T, 3) float64 depth = a·u + b·v + c,
    ``ok`` (T,) bool (non-degenerate in projection)."""

    uv: np.ndarray
    plane: np.ndarray
    ok: np.ndarray

    @classmethod
    def from_points(cls, raster: Raster, corners: np.ndarray) -> Triangles:
        """From (T, 3, 3) float64 world-space triangle corners."""
        uvt = raster.project(corners)
        uv = uvt[..., :2].copy()
        t = uvt[..., 2]
        du1 = uv[:, 1] - uv[:, 0]
        du2 = uv[:, 2] - uv[:, 0]
        area2 = du1[:, 0] * du2[:, 1] - du1[:, 1] * du2[:, 0]
        scale = np.maximum(np.abs(du1).max(axis=1), np.abs(du2).max(axis=1)) ** 2
        ok = np.abs(area2) > 1e-12 * np.maximum(scale, 1e-300)
        safe = np.where(ok, area2, 1.0)
        dt1 = t[:, 1] - t[:, 0]
        dt2 = t[:, 2] - t[:, 0]
        a = (dt1 * du2[:, 1] - dt2 * du1[:, 1]) / safe
        b = (dt2 * du1[:, 0] - dt1 * du2[:, 0]) / safe
        c = t[:, 0] - a * uv[:, 0, 0] - b * uv[:, 0, 1]
        plane = np.stack([a, b, c], axis=1)
        plane[~ok] = 0.0
        return cls(uv, plane, ok)

    def __len__(self) -> int:
        return len(self.uv)

    def depth_at(self, tri: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Depth of the planes of triangles ``tri`` at ``(u, v)`` (all (M,)), float64."""
        p = self.plane[tri]
        return p[:, 0] * u + p[:, 1] * v + p[:, 2]

    def inside(self, tri: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(M,) bool: ``(u, v)`` inside or on the border of triangle ``tri`` (barycentrics >= -BARY_TOL)."""
        q = self.uv[tri]
        b0, b1, b2 = _bary(q, u, v)
        return self.ok[tri] & (b0 >= -BARY_TOL) & (b1 >= -BARY_TOL) & (b2 >= -BARY_TOL)


def _bary(q: np.ndarray, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Barycentrics of ``(u, v)`` (M,) in triangles ``q`` (M, 3, 2)."""
    x0, y0 = q[:, 0, 0], q[:, 0, 1]
    x1, y1 = q[:, 1, 0], q[:, 1, 1]
    x2, y2 = q[:, 2, 0], q[:, 2, 1]
    area2 = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0)
    area2 = np.where(area2 == 0.0, 1.0, area2)
    b0 = ((x1 - u) * (y2 - v) - (y1 - v) * (x2 - u)) / area2
    b1 = ((x2 - u) * (y0 - v) - (y2 - v) * (x0 - u)) / area2
    return b0, b1, 1.0 - b0 - b1


def _bbox_pixels(raster: Raster, tris: Triangles, cell: float, limit_w: int, limit_h: int):
    """Per triangle the inclusive index range of the cells (size ``cell``, origin u0/v0) whose *centres*
    fall inside its bounding box, clamped to ``limit_w`` × ``limit_h``; ``(i0, i1, j0, j1)`` int64."""
    umin = tris.uv[:, :, 0].min(axis=1)
    umax = tris.uv[:, :, 0].max(axis=1)
    vmin = tris.uv[:, :, 1].min(axis=1)
    vmax = tris.uv[:, :, 1].max(axis=1)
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


def rasterize(raster: Raster, tris: Triangles) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fragments of ``tris``: ``(pixel (F,) int64, depth (F,) float64, tri (F,) int32)``.

    A pixel gets a fragment when its centre lies inside the triangle (barycentrics >= -BARY_TOL, so shared
    edges are covered by both triangles and a closed surface has no cracks). Degenerate (edge-on) triangles
    have none. Vectorized over bounding-box chunks of about CHUNK candidate pixels.
    """
    i0, i1, j0, j1 = _bbox_pixels(raster, tris, raster.pixel, raster.width, raster.height)
    bw = np.maximum(i1 - i0 + 1, 0)
    bh = np.maximum(j1 - j0 + 1, 0)
    counts = np.where(tris.ok, bw * bh, 0)
    out_p, out_d, out_t = [], [], []
    for a, b in _chunks(counts, CHUNK):  # a few chunks of whole triangles
        owner, local = _ragged(counts[a:b])
        if len(owner) == 0:
            continue
        tri = owner + a
        w = bw[tri]
        pi = i0[tri] + local % w
        pj = j0[tri] + local // w
        u = raster.u0 + (pi + 0.5) * raster.pixel
        v = raster.v0 + (pj + 0.5) * raster.pixel
        b0, b1, b2 = _bary(tris.uv[tri], u, v)
        inside = (b0 >= -BARY_TOL) & (b1 >= -BARY_TOL) & (b2 >= -BARY_TOL)
        tri = tri[inside]
        out_p.append(pj[inside] * raster.width + pi[inside])
        out_d.append(tris.depth_at(tri, u[inside], v[inside]))
        out_t.append(tri.astype(np.int32))
    if not out_p:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int32)
    return np.concatenate(out_p), np.concatenate(out_d), np.concatenate(out_t)


def front(raster: Raster, pixel: np.ndarray, depth: np.ndarray, tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Depth buffer of fragments: ``(Z (W*H,) float64, +inf where empty; I (W*H,) int32, -1 where empty)``.

    The front-most fragment wins; among equal depths the last fragment in order (deterministic).
    """
    z = np.full(raster.width * raster.height, np.inf)
    ids = np.full(raster.width * raster.height, -1, np.int32)
    if len(pixel):
        np.minimum.at(z, pixel, depth)
        win = depth == z[pixel]
        ids[pixel[win]] = tri[win]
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
        umin = tris.uv[:, :, 0].min(axis=1)
        umax = tris.uv[:, :, 0].max(axis=1)
        vmin = tris.uv[:, :, 1].min(axis=1)
        vmax = tris.uv[:, :, 1].max(axis=1)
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
    """Shadow map of a static occluder part plus a building part whose triangles can die.

    Build with :meth:`build`; :meth:`lit` gives the per-point result for a set of live building triangles.
    """

    raster: Raster
    tris: Triangles  # building triangles first, then occluders
    n_building: int
    frag: tuple[np.ndarray, np.ndarray, np.ndarray]  # building fragments (pixel, depth, tri)
    occ_z: np.ndarray
    occ_i: np.ndarray
    buckets: Buckets
    uvt: np.ndarray  # (N, 3) projected points
    corners: np.ndarray  # (N, 4) int64 pixel indices of the four centres around each point
    tol: float

    @classmethod
    def build(cls, direction, points: np.ndarray, building: np.ndarray, occluders: np.ndarray | None,
              pixel: float, tol: float = 1e-6, bucket_pixels: int = 4) -> ShadowMap:
        """From the points (N, 3), building triangles (Tb, 3, 3) and occluder triangles (To, 3, 3) float64."""
        raster = Raster.around(direction, points, pixel)
        occ = np.zeros((0, 3, 3)) if occluders is None else occluders
        tris = Triangles.from_points(raster, np.concatenate([building.reshape(-1, 3, 3), occ.reshape(-1, 3, 3)]))
        nb = len(building)
        bld = Triangles(tris.uv[:nb], tris.plane[:nb], tris.ok[:nb])
        oct_ = Triangles(tris.uv[nb:], tris.plane[nb:], tris.ok[nb:])
        frag = rasterize(raster, bld)
        op, od, ot = rasterize(raster, oct_)
        occ_z, occ_i = front(raster, op, od, ot + np.int32(nb))
        buckets = Buckets.build(raster, tris, bucket_pixels * raster.pixel)
        uvt = raster.project(points)
        fi = (uvt[:, 0] - raster.u0) / raster.pixel - 0.5
        fj = (uvt[:, 1] - raster.v0) / raster.pixel - 0.5
        i0 = np.clip(np.floor(fi).astype(np.int64), 0, raster.width - 2)
        j0 = np.clip(np.floor(fj).astype(np.int64), 0, raster.height - 2)
        base = j0 * raster.width + i0
        corners = np.stack([base, base + 1, base + raster.width, base + raster.width + 1], axis=1)
        return cls(raster, tris, nb, frag, occ_z, occ_i, buckets, uvt, corners, tol)

    def depth_buffer(self, alive: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Combined ``(Z, I)`` for live building triangles ``alive`` (Tb,) bool (occluders always live)."""
        p, d, t = self.frag
        keep = alive[t]
        bz, bi = front(self.raster, p[keep], d[keep], t[keep])
        closer = bz < self.occ_z
        return np.where(closer, bz, self.occ_z), np.where(closer, bi, self.occ_i)

    def lit(self, alive: np.ndarray, ids: np.ndarray | None = None) -> np.ndarray:
        """(N,) bool: points that see the sky against the rain, given live building triangles ``alive``.

        ``ids`` is the front-triangle buffer from :meth:`depth_buffer` (computed when None).
        """
        if ids is None:
            ids = self.depth_buffer(alive)[1]
        n = len(self.uvt)
        u, v, t = self.uvt[:, 0], self.uvt[:, 1], self.uvt[:, 2]
        all_front = np.ones(n, bool)
        all_clear = np.ones(n, bool)
        for k in range(4):  # the four pixel centres around each point
            g = ids[self.corners[:, k]]
            covered = g >= 0
            gs = np.where(covered, g, 0)
            depth = self.tris.depth_at(gs, u, v)
            in_front = covered & (depth < t - self.tol)
            all_front &= in_front
            all_clear &= ~in_front
        lit = all_clear.copy()
        unsure = np.flatnonzero(~all_front & ~all_clear)
        if len(unsure):
            live = np.concatenate([alive, np.ones(len(self.tris) - self.n_building, bool)])
            lit[unsure] = ~exact_shadowed(self.raster, self.tris, self.buckets, live, self.uvt[unsure], self.tol)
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
