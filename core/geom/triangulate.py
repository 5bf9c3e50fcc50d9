"""The project's one polygon triangulator: CSR polygons in, triangles grouped by face out.

Every face of ``n >= 3`` corners gives exactly ``n - 2`` triangles (faces of fewer corners give none),
oriented like the face's Newell normal, and no polygon makes it raise (self-intersecting, degenerate or
non-finite ones included).

- **Fast path**, vectorized over all faces: each face is fanned from its first corner, and the fan is
  kept when none of its triangles turns against the face's Newell normal (beyond ``FAN_EPS`` of the
  face's area). Such a fan is a valid triangulation: the fan triangles' signed indicator functions sum
  to the polygon's winding number, so with no reversed triangle they cannot overlap. Convex faces, and
  concave ones that are star-shaped from their first corner, never leave this path.
- **Robust path**, per face (the rest, which are few): the corners are projected onto the plane of the
  Newell normal and ear-clipped (:func:`triangulate_polygon`). Degenerate corners (repeated or collinear,
  slits and spikes) are clipped first as zero-area triangles; an ear is a convex corner whose triangle
  holds no reflex corner (epsilon-inclusive test) and into which no other visit of one of its corners
  (self-touching polygons: a hole bridged by a slit) turns. When no such ear exists (self-intersection,
  numerical trouble) the least violated convex ear is clipped, so clipping always ends.
"""

from __future__ import annotations

import numpy as np

from .csr import owners

FAN_EPS = 1e-12
"""A fan triangle counts as reversed when its area against the face normal is below ``-FAN_EPS`` × the face's."""

DEGENERATE_EPS = 1e-12
"""A corner is degenerate when its triangle's area is below ``DEGENERATE_EPS`` × the polygon's (or float noise)."""

DIST_EPS = 1e-12
"""Point-in-triangle and coincidence tolerance, × the polygon's extent."""

_SMALL = 24
"""Polygons with at most this many live corners re-evaluate every ear each step (one vectorized call)."""

_CHUNK = 1 << 15
"""Corners per block of the fan check."""

_BLOCK = 1 << 20
"""Largest candidates × corners block evaluated at once."""


def triangulate(points: np.ndarray, face_offsets: np.ndarray, face_points: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate CSR polygons.

    Parameters
    ----------
    points : (P, 3) float64 positions
    face_offsets : (F + 1,) int64 CSR row pointer into ``face_points`` (face ``f`` has the corners
        ``face_offsets[f]:face_offsets[f + 1]``)
    face_points : (C,) int64 corner → point index

    Returns ``(tris (T, 3) int64 point indices, tri_face (T,) int64 source face)``, grouped by face in face
    order, ``max(n - 2, 0)`` triangles for a face of ``n`` corners, each oriented like the face's Newell
    normal (degenerate, zero-area triangles where corners are repeated or collinear).
    """
    points = np.asarray(points, dtype=np.float64)
    offsets = np.asarray(face_offsets, dtype=np.int64)
    fp = np.asarray(face_points, dtype=np.int64)
    if len(offsets) and (offsets[0] != 0 or len(fp) != offsets[-1]):  # a window of a larger CSR array
        fp, offsets = fp[offsets[0]:offsets[-1]], offsets - offsets[0]
    sizes = np.diff(offsets)
    ntri = np.maximum(sizes - 2, 0)
    first_tri = np.cumsum(ntri) - ntri
    tri_face = owners(ntri)
    inner = np.ones(len(fp), dtype=bool)  # corners that are the middle one of a fan triangle
    nonempty = sizes > 0
    inner[offsets[:-1][nonempty]] = False
    inner[offsets[1:][nonempty] - 1] = False
    mid = np.flatnonzero(inner)
    tris = np.empty((len(mid), 3), np.int64)
    tris[:, 0] = fp.take(offsets.take(tri_face))
    tris[:, 1] = fp.take(mid)
    tris[:, 2] = fp.take(mid + 1)
    if len(tris) == 0:
        return tris, tri_face
    with np.errstate(invalid="ignore", over="ignore"):  # non-finite points keep their fan
        bad = _bad_fans(points, offsets, fp)
    for f in bad:  # the few faces a fan gets wrong
        s, e = offsets[f], offsets[f + 1]
        idx = fp[s:e]
        tris[first_tri[f]:first_tri[f] + e - s - 2] = idx[triangulate_polygon(points[idx])]
    return tris, tri_face


def triangulate_polygon(pts: np.ndarray) -> np.ndarray:
    """Triangulate one polygon ``pts`` (n, 3) float64 (any n >= 3; concave, self-touching, non-planar).

    Returns (n - 2, 3) int64 local corner indices, oriented like the polygon's Newell normal; (0, 3) for
    n < 3. The polygon is projected onto the plane of its Newell normal and ear-clipped (see the module
    docstring); faces without a normal (all corners collinear) are fanned.
    """
    pts = np.asarray(pts, dtype=np.float64)
    n = len(pts)
    if n < 3:
        return np.zeros((0, 3), np.int64)
    fan = np.stack([np.zeros(n - 2, np.int64), np.arange(1, n - 1), np.arange(2, n)], axis=1)
    if n == 3 or not np.isfinite(pts).all():
        return fan
    q = pts - pts.mean(axis=0)
    normal = _cross(q, np.roll(q, -1, axis=0)).sum(axis=0)
    length = float(np.linalg.norm(normal))
    if not length > 0.0:  # no Newell normal (figure eight): the largest fan triangle's, else nothing to do
        t = _cross(q[1:-1] - q[0], q[2:] - q[0])
        k = int(np.argmax(np.einsum("ij,ij->i", t, t)))
        normal, length = t[k], float(np.linalg.norm(t[k]))
        if not length > 0.0:
            return fan
    nz = normal / length
    u = np.cross(nz, np.eye(3)[int(np.argmin(np.abs(nz)))])
    u /= np.linalg.norm(u)
    v = np.cross(nz, u)  # (u, v, nz) right-handed: counter-clockwise in (u, v) is positive about nz
    return _ear_clip(np.stack([q @ u, q @ v], axis=1))


def concave_faces(points: np.ndarray, face_offsets: np.ndarray, face_points: np.ndarray) -> np.ndarray:
    """(F,) bool: faces with a reflex corner, one turning against the face's Newell normal by more than
    1e-9 of the face's area (triangles never are). ``points`` (P, 3) float64, ``face_offsets`` (F + 1,)
    int64, ``face_points`` (C,) int64 as in :func:`triangulate`."""
    offsets = np.asarray(face_offsets, dtype=np.int64)
    fp = np.asarray(face_points, dtype=np.int64)
    if len(offsets) and (offsets[0] != 0 or len(fp) != offsets[-1]):  # a window of a larger CSR array
        fp, offsets = fp[offsets[0]:offsets[-1]], offsets - offsets[0]
    sizes = np.diff(offsets)
    out = np.zeros(len(sizes), dtype=bool)
    big = np.flatnonzero(sizes > 3)
    if len(big) == 0:
        return out
    sz = sizes[big]
    offs = np.zeros(len(big) + 1, np.int64)
    np.cumsum(sz, out=offs[1:])
    local = np.arange(int(offs[-1]), dtype=np.int64) - np.repeat(offs[:-1], sz)
    start = np.repeat(offsets[big], sz)
    size = np.repeat(sz, sz)
    a = points[fp[start + local]]
    b = points[fp[start + (local + 1) % size]]
    c = points[fp[start + (local + 2) % size]]
    va = np.add.reduceat(_cross(a, b), offs[:-1], axis=0)
    turn = np.einsum("ij,ij->i", _cross(b - a, c - b), np.repeat(va, sz, axis=0))
    scale = np.repeat(np.einsum("ij,ij->i", va, va), sz) + 1e-300
    out[big] = np.logical_or.reduceat(turn < -1e-9 * scale, offs[:-1])
    return out


# ---------------------------------------------------------------------------------------------- fast path
def _bad_fans(points: np.ndarray, offsets: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """(B,) int64 faces whose fan from the first corner has a triangle reversed against the face's Newell
    normal by more than ``FAN_EPS`` of its area (non-finite faces compare false and keep their fan).

    Triangles are always right; quads (grid cells, the bulk) are checked on an (F4, 4) corner block, larger
    faces on their CSR corners. Blocks of about ``_CHUNK`` corners, one coordinate at a time, keep the
    temporaries in cache."""
    cols = [np.ascontiguousarray(points[:, axis]) for axis in range(3)]
    sizes = np.diff(offsets)
    bad = []
    quads = np.flatnonzero(sizes == 4)
    for q0 in range(0, len(quads), _CHUNK // 4):
        sel = quads[q0:q0 + _CHUNK // 4]
        corners = fp.take(offsets.take(sel) + np.arange(4)[:, None])  # (4, K): one row per corner
        e = [[col.take(corners[k]) for col in cols] for k in range(4)]
        for k in (3, 2, 1):
            e[k] = [ek - e0 for ek, e0 in zip(e[k], e[0])]
        t1 = _cross_soa(e[1], e[2])
        t2 = _cross_soa(e[2], e[3])
        a = t1[0] * t1[0] + t1[1] * t1[1] + t1[2] * t1[2]
        b = t2[0] * t2[0] + t2[1] * t2[1] + t2[2] * t2[2]
        c = t1[0] * t2[0] + t1[1] * t2[1] + t1[2] * t2[2]
        limit = -FAN_EPS * (a + b + 2.0 * c)  # t · (t1 + t2) >= -eps |t1 + t2|² for t = t1, t2
        bad.append(sel[(a + c < limit) | (b + c < limit)])
    big = np.flatnonzero(sizes > 4)
    if len(big):
        offs = np.zeros(len(big) + 1, np.int64)
        np.cumsum(sizes[big], out=offs[1:])
        corners = fp.take(np.repeat(offsets.take(big) - offs[:-1], sizes[big]) + np.arange(int(offs[-1])))
        cuts = np.unique(np.r_[0, np.searchsorted(offs, np.arange(0, len(corners), _CHUNK), side="right") - 1,
                               len(big)])
        for f0, f1 in zip(cuts[:-1], cuts[1:]):
            bad.append(big[f0 + _bad_polygon_fans(cols, offs[f0:f1 + 1] - offs[f0], corners[offs[f0]:offs[f1]])])
    return np.sort(np.concatenate(bad)) if bad else np.zeros(0, np.int64)


def _bad_polygon_fans(cols: list[np.ndarray], off: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """The faces (local indices) of the CSR block ``off`` (K + 1,) int64, ``corners`` (C,) int64 point
    indices (every face with at least three corners) whose fan has a reversed triangle; ``cols`` are the
    three (P,) float64 coordinate columns.

    With ``d`` each corner's offset from its face's first corner, ``d[c] × d[c + 1]`` is twice the vector
    area of the fan triangle whose middle corner is ``c``, and zero at a face's first and last corners
    (``d = 0`` at the first corner of this face and of the next): one pass over the corners gives every
    fan triangle, and the Newell vectors are their per-face sums."""
    sizes = np.diff(off)
    corner_face = owners(sizes)
    lead = off.take(corner_face)
    d = []
    for col in cols:
        p = col.take(corners)
        d.append(p - p.take(lead))
    dot = np.zeros(len(corners))
    scale = np.zeros(len(sizes))
    for i, j in ((1, 2), (2, 0), (0, 1)):
        c = np.zeros(len(corners))
        c[:-1] = d[i][:-1] * d[j][1:] - d[j][:-1] * d[i][1:]
        n = np.add.reduceat(c, off[:-1])
        dot += c * n.take(corner_face)
        scale += n * n
    return np.unique(corner_face[dot < -FAN_EPS * scale.take(corner_face)])


def _cross_soa(a: list[np.ndarray], b: list[np.ndarray]) -> list[np.ndarray]:
    """Cross products of vectors given as three (K,) float64 coordinate arrays each."""
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


# ---------------------------------------------------------------------------------------------- robust path
def _ear_clip(xy: np.ndarray) -> np.ndarray:
    """Ear-clip the 2D polygon ``xy`` (n, 2) float64, n >= 4, positive (counter-clockwise) in the main.

    Returns (n - 2, 3) int64 local index triples. Each step clips one corner: a degenerate one if any,
    else the best strict ear (largest area over squared perimeter), else the least violated convex ear,
    else (every corner reflex: only after numerical trouble) the least reflex one."""
    n = len(xy)
    x, y = xy[:, 0], xy[:, 1]
    prv = np.roll(np.arange(n), 1)
    nxt = np.roll(np.arange(n), -1)
    alive = np.ones(n, dtype=bool)
    extent = float(max(np.ptp(x), np.ptp(y)))
    area2 = float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
    tol_d = DIST_EPS * extent
    tol_c = max(DEGENERATE_EPS * abs(area2), 4.0 * np.finfo(float).eps * extent * extent)
    cross = _corner_cross(xy, prv, nxt, np.arange(n))
    twin = _twins(xy, tol_d)
    # A clip only removes a corner and shrinks its neighbours' angles, so a strict ear stays strict, except
    # where a corner is visited twice (the other visit's edges move): only then are cached ears rechecked
    # (and all of them after a clip that turned a neighbour reflex, which only a spike's clip can do).
    touching = bool(twin.any())
    ctx = (xy, prv, nxt, alive, cross, twin, tol_c, tol_d)
    viol = np.full(n, np.inf)  # cached violation of each corner's ear (-inf: a strict ear); stale ones are rechecked
    quality = np.zeros(n)
    degenerate = set(np.flatnonzero(np.abs(cross) <= tol_c).tolist())
    out = np.empty((n - 2, 3), np.int64)
    fresh = False  # whether the cache was evaluated for every live corner since the last clip
    for step in range(n - 3):
        m = n - step
        if degenerate:
            b = degenerate.pop()
        elif m <= _SMALL:  # small: one vectorized evaluation of every ear
            live = np.flatnonzero(alive)
            viol[live], quality[live] = _evaluate(live, ctx)
            strict = live[viol[live] == -np.inf]
            b = int(strict[np.argmax(quality[strict])]) if len(strict) else _fallback(alive, viol, cross, tol_c)
        else:
            while True:
                strict = np.flatnonzero(alive & (viol == -np.inf))
                if len(strict):
                    b = int(strict[np.argmax(quality[strict])])
                    if fresh or not touching:
                        break
                    v, qv = _evaluate(np.array([b]), ctx)  # a twin's edges may have moved: check it again
                    viol[b], quality[b] = v[0], qv[0]
                    if v[0] == -np.inf:
                        break
                elif fresh:
                    b = _fallback(alive, viol, cross, tol_c)
                    break
                else:
                    live = np.flatnonzero(alive)
                    viol[live], quality[live] = _evaluate(live, ctx)
                    fresh = True
        fresh = False
        a, c = int(prv[b]), int(nxt[b])
        out[step] = (a, b, c)
        alive[b] = False
        nxt[a], prv[c] = c, a
        pair = np.array([a, c])
        before = cross[pair]
        cross[pair] = _corner_cross(xy, prv, nxt, pair)
        if ((before > tol_c) & (cross[pair] <= tol_c)).any():  # a neighbour turned reflex (after a spike): a
            viol[:] = np.inf  # new blocker, so no cached ear is trusted
        for i in (a, c):
            if abs(cross[i]) <= tol_c:
                degenerate.add(i)
            else:
                degenerate.discard(i)
        if m - 1 > _SMALL:
            viol[pair], quality[pair] = _evaluate(pair, ctx)
    last = np.flatnonzero(alive)
    b = int(last[0])
    out[n - 3] = (prv[b], b, nxt[b])
    return out


def _fallback(alive: np.ndarray, viol: np.ndarray, cross: np.ndarray, tol_c: float) -> int:
    """The corner to clip when there is no strict ear: the least violated convex one (largest area among
    equals), or the least reflex one when no corner is convex."""
    live = np.flatnonzero(alive)
    convex = live[cross[live] > tol_c]
    if len(convex):
        order = np.lexsort((-cross[convex], viol[convex]))
        return int(convex[order[0]])
    return int(live[np.argmax(cross[live])])


def _corner_cross(xy: np.ndarray, prv: np.ndarray, nxt: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """(K,) float64 twice the signed area of the triangles (prev, corner, next) of the corners ``idx``."""
    a, b, c = xy[prv[idx]], xy[idx], xy[nxt[idx]]
    return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])


def _twins(xy: np.ndarray, tol: float) -> np.ndarray:
    """(n,) bool corners with another corner at the same position (within ``tol``): self-touching polygons."""
    order = np.lexsort((xy[:, 1], xy[:, 0]))
    s = xy[order]
    close = (np.abs(np.diff(s, axis=0)) <= tol).all(axis=1)
    out = np.zeros(len(xy), dtype=bool)
    out[order[:-1][close]] = True
    out[order[1:][close]] = True
    return out


def _evaluate(cands: np.ndarray, ctx: tuple) -> tuple[np.ndarray, np.ndarray]:
    """``(violation (K,), quality (K,))`` float64 of the ears of the corners ``cands`` (K,) int64.

    The violation is -inf for a strict ear; otherwise the depth (a length) by which the worst blocker
    enters it: a reflex or collinear live corner inside or on the triangle (not at its corners), or
    another visit of one of its corners whose edge turns into the triangle's angle there. Reflex and
    degenerate candidates get +inf. Quality is the triangle's area over its squared perimeter."""
    xy, prv, nxt, alive, cross, twin, tol_c, tol_d = ctx
    viol = np.full(len(cands), np.inf)
    quality = np.zeros(len(cands))
    convex = cross[cands] > tol_c
    if not convex.any():
        return viol, quality
    ks = cands[convex]
    a, c = prv[ks], nxt[ks]
    A, B, C = xy[a], xy[ks], xy[c]
    ab, bc, ca = B - A, C - B, A - C
    lab, lbc, lca = (np.hypot(e[:, 0], e[:, 1]) + 1e-300 for e in (ab, bc, ca))
    per = lab + lbc + lca
    quality[convex] = cross[ks] / (per * per)
    blockers = np.flatnonzero(alive & ((cross <= tol_c) | twin))
    v = np.full(len(ks), -np.inf)
    step = max(1, _BLOCK // max(len(blockers), 1))
    px, py = xy[blockers, 0][None, :], xy[blockers, 1][None, :]
    for k0 in range(0, len(ks) if len(blockers) else 0, step):
        sl = slice(k0, k0 + step)

        def dist(U, e, ln, sl=sl, px=px, py=py):
            return (e[sl, 0, None] * (py - U[sl, 1, None]) - e[sl, 1, None] * (px - U[sl, 0, None])) / ln[sl, None]

        depth = np.minimum(np.minimum(dist(A, ab, lab), dist(B, bc, lbc)), dist(C, ca, lca))
        j = blockers[None, :]
        own = (j == a[sl, None]) | (j == ks[sl, None]) | (j == c[sl, None])
        near = [((px - X[sl, 0, None]) ** 2 + (py - X[sl, 1, None]) ** 2 <= tol_d * tol_d) & ~own for X in (A, B, C)]
        at_corner = near[0] | near[1] | near[2]
        inside = ~own & ~at_corner & (cross[blockers] <= tol_c)[None, :] & (depth >= -tol_d)
        vk = np.where(inside, depth, -np.inf).max(axis=1)
        if at_corner.any():  # another visit of a corner: does one of its edges turn into the ear's angle?
            for (X, U, W), mask in zip(((A, B, C), (B, C, A), (C, A, B)), near):
                kk, jj = np.nonzero(mask)
                if len(kk) == 0:
                    continue
                kg = kk + k0
                o = X[kg]
                u, w = U[kg] - o, W[kg] - o
                u /= np.hypot(u[:, 0], u[:, 1])[:, None] + 1e-300
                w /= np.hypot(w[:, 0], w[:, 1])[:, None] + 1e-300
                for nb in (prv, nxt):
                    d = xy[nb[blockers[jj]]] - o
                    into = np.minimum(u[:, 0] * d[:, 1] - u[:, 1] * d[:, 0], d[:, 0] * w[:, 1] - d[:, 1] * w[:, 0])
                    hit = into > tol_d
                    np.maximum.at(vk, kk[hit], into[hit])
        v[sl] = vk
    viol[convex] = v
    return viol, quality


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of two (K, 3) float64 arrays (faster than np.cross for tall arrays)."""
    out = np.empty_like(a, dtype=np.float64)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out
