"""Vertical ray casting: where does something dropped from a point land on a mesh (or the ground)?

Rays point straight down (−Z), so a hit is a 2D point-in-triangle test in XY plus the triangle's plane
height there. Triangles are binned into a uniform XY grid (each triangle into every cell its bounding
box touches, sorted by cell key); a ray tests the triangles of its own cell. Vectorized over rays and
candidate pairs; the only loop enlarges the bin size when big triangles would make too many pairs.
"""

from __future__ import annotations

import numpy as np

from ..geom.csr import local_index, owners, ranges
from ..mesh import Mesh

_MAX_PAIRS = 4_000_000


def drop_heights(mesh: Mesh, starts: np.ndarray, ground_z: float, gap: float = 1e-6) -> np.ndarray:
    """Height at which a vertical ray from each start first meets ``mesh`` going down.

    Parameters
    ----------
    mesh : any polygon mesh (triangulated here; vertical faces are ignored: a ray cannot land on them)
    starts : (R, 3) float64 ray origins
    ground_z : float, the ground plane; rays that hit nothing above it land on it
    gap : hits closer than this below the origin are ignored (the surface the ray starts on)

    Returns
    -------
    (R,) float64 landing height (``max(hit z, ground_z)``; ``ground_z`` when nothing is hit).
    """
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, 3)
    r = len(starts)
    out = np.full(r, float(ground_z))
    if r == 0 or mesh.n_faces == 0:
        return out
    tris, _ = mesh.triangulate()
    if len(tris) == 0:
        return out
    p = mesh.points
    a, b, c = p[tris[:, 0]], p[tris[:, 1]], p[tris[:, 2]]
    # 2D signed area: zero for vertical triangles
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    lo = np.minimum(np.minimum(a, b), c)
    hi = np.maximum(np.maximum(a, b), c)
    rlo, rhi = starts[:, :2].min(axis=0), starts[:, :2].max(axis=0)
    keep = ((np.abs(area2) > 1e-14) & (lo[:, 2] < starts[:, 2].max()) & (hi[:, 2] > ground_z)
            & np.all(lo[:, :2] <= rhi, axis=1) & np.all(hi[:, :2] >= rlo, axis=1))
    if not keep.any():
        return out
    a, b, c, area2, lo, hi = a[keep], b[keep], c[keep], area2[keep], lo[keep], hi[keep]
    t = len(a)
    ext = np.maximum(hi[:, :2] - lo[:, :2], 1e-9)
    cell = float(max(np.median(ext.max(axis=1)), 1e-6))
    while True:  # grow the bins until the (triangle, cell) pairs fit the budget; a few passes at most
        c0 = np.floor((lo[:, :2] - rlo) / cell).astype(np.int64)
        c1 = np.floor((hi[:, :2] - rlo) / cell).astype(np.int64)
        span = c1 - c0 + 1
        pairs = int((span[:, 0] * span[:, 1]).sum())
        if pairs <= max(_MAX_PAIRS, 4 * t):
            break
        cell *= 2.0
    rc = np.floor((starts[:, :2] - rlo) / cell).astype(np.int64)
    kx0 = min(int(c0[:, 0].min()), int(rc[:, 0].min()))
    ky0 = min(int(c0[:, 1].min()), int(rc[:, 1].min()))
    width = max(int(c1[:, 0].max()), int(rc[:, 0].max())) - kx0 + 1
    n = span[:, 0] * span[:, 1]
    owner = owners(n)
    local = local_index(n)
    px = c0[owner, 0] + local % span[owner, 0]
    py = c0[owner, 1] + local // span[owner, 0]
    key = (px - kx0) + width * (py - ky0)
    order = np.argsort(key, kind="stable")
    skey, stri = key[order], owner[order]
    rkey = (rc[:, 0] - kx0) + width * (rc[:, 1] - ky0)
    first = np.searchsorted(skey, rkey, side="left")
    count = np.searchsorted(skey, rkey, side="right") - first
    total = int(count.sum())
    if total == 0:
        return out
    ray = owners(count)
    cand = stri[ranges(first, count)]
    x, y = starts[ray, 0], starts[ray, 1]
    ax, ay, bx, by, cx, cy = a[cand, 0], a[cand, 1], b[cand, 0], b[cand, 1], c[cand, 0], c[cand, 1]
    inv = 1.0 / area2[cand]
    w1 = ((x - ax) * (cy - ay) - (y - ay) * (cx - ax)) * inv  # weight of b
    w2 = ((bx - ax) * (y - ay) - (by - ay) * (x - ax)) * inv  # weight of c
    w0 = 1.0 - w1 - w2
    tol = -1e-12
    inside = (w0 >= tol) & (w1 >= tol) & (w2 >= tol)
    z = w0 * a[cand, 2] + w1 * b[cand, 2] + w2 * c[cand, 2]
    below = inside & (z < starts[ray, 2] - gap) & (z > ground_z)
    if below.any():
        np.maximum.at(out, ray[below], z[below])
    return out
