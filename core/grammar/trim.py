"""Trim planes (CGA's ``trim``): inserted roof tiles cut where their roof plane meets a neighbouring plane.

Two roof planes of one solid meeting at a hip, a valley or a ridge share an edge; the plane through that edge
halfway between them (normal ``n1 − n2``) is where the tiles of either side must end. Each slot face is matched to
the roof plane of the solids it lies in (same part, same plane, the nearest such face), and gets that plane's trim
planes as ``(a, h)`` rows: geometry with ``a·x <= h`` stays. :func:`clip_triangles` cuts an instance's triangles
by them when the model is realized (the cut is not capped: the neighbouring plane's tiles meet it).
"""

from __future__ import annotations

import numpy as np

from ..mesh import Mesh

NO_PLANE = np.array([0.0, 0.0, 0.0, 1.0])
"""A plane row that keeps everything (0 <= 1): the padding of slots with fewer planes."""

_UP = 1e-6  # faces whose normal's z exceeds this are roof planes (facing up)
_FLAT = 1e-9  # normals closer than this (1 - cos) are one plane


def roof_trim_planes(solids: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Trim planes of the roof planes (faces facing up) of ``solids``: ``(planes (P, 4) float64, face (P,)
    int64)`` — each row ``(a, h)`` keeps ``a·x <= h`` on the side of roof face ``face`` (an index into
    ``solids``), one per edge it shares with a non-coplanar roof plane of the same part."""
    nrm = solids.normals()
    roof = np.flatnonzero(nrm[:, 2] > _UP)
    if len(roof) < 2:
        return np.zeros((0, 4)), np.zeros(0, np.int64)
    sub = solids.subset(np.isin(np.arange(solids.n_faces), roof))
    sub = sub.weld(1e-9 * max(1.0, float(np.abs(sub.points).max())))
    a = sub.face_points
    b = a[sub.next_corner()]
    face = sub.corner_face()
    key = np.sort(np.stack([a, b], axis=1), axis=1)
    _, inv, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    order = np.argsort(inv, kind="stable")
    pair = count[inv[order]] == 2
    c1, c2 = order[pair][0::2], order[pair][1::2]  # the two corners of each shared edge
    f1, f2 = face[c1], face[c2]
    part = sub.attrs["part"] if "part" in sub.attrs else np.zeros(sub.n_faces, np.int64)
    n1, n2 = sub.normals()[f1], sub.normals()[f2]
    live = (part[f1] == part[f2]) & (np.einsum("ij,ij->i", n1, n2) < 1 - _FLAT)
    f1, f2, n1, n2, p = f1[live], f2[live], n1[live], n2[live], sub.points[a[c1[live]]]
    cent = sub.centroids()
    rows, owner = [], []
    for fa, na, nb in ((f1, n1, n2), (f2, n2, n1)):  # each side of each edge
        nrm_t = na - nb
        nrm_t /= np.linalg.norm(nrm_t, axis=1, keepdims=True)
        h = np.einsum("ij,ij->i", nrm_t, p)
        flip = np.einsum("ij,ij->i", nrm_t, cent[fa]) > h  # keep the side of the face's own centroid
        sign = np.where(flip, -1.0, 1.0)
        rows.append(np.c_[nrm_t * sign[:, None], h * sign])
        owner.append(roof[fa])
    return np.concatenate(rows), np.concatenate(owner).astype(np.int64)


def slot_trim_planes(solids: Mesh | None, mesh: Mesh, faces: np.ndarray) -> np.ndarray:
    """(S, K, 4) float64 trim planes of the slot faces ``faces`` of ``mesh`` (K the most any slot has, rows of
    :data:`NO_PLANE` padding): the planes of the roof face of ``solids`` each slot lies in."""
    faces = np.asarray(faces, np.int64)
    if solids is None or len(faces) == 0:
        return np.zeros((len(faces), 0, 4))
    planes, owner = roof_trim_planes(solids)
    if len(planes) == 0:
        return np.zeros((len(faces), 0, 4))
    roofs = np.unique(owner)
    rn, rc = solids.normals()[roofs], solids.centroids()[roofs]
    rpart = solids.attrs["part"][roofs] if "part" in solids.attrs else np.zeros(len(roofs), np.int64)
    sn, sc = mesh.normals()[faces], mesh.centroids()[faces]
    spart = mesh.attrs["part"][faces] if "part" in mesh.attrs else np.zeros(len(faces), np.int64)
    scale = 1e-6 * max(1.0, float(np.abs(sc).max(initial=0.0)))
    # slots × roof planes (thousands of tiles × tens of planes)
    same = ((np.abs(sn @ rn.T - 1.0) < 1e-6) & (spart[:, None] == rpart[None, :])
            & (np.abs(np.einsum("sk,rk->sr", sc, rn) - np.einsum("rk,rk->r", rc, rn)[None, :]) < scale))
    dist = np.where(same, np.linalg.norm(sc[:, None, :] - rc[None, :, :], axis=2), np.inf)
    best = np.argmin(dist, axis=1)
    src = np.where(np.isfinite(dist[np.arange(len(faces)), best]), roofs[best], -1)
    per = np.bincount(np.searchsorted(roofs, owner), minlength=len(roofs))
    k = int(per.max())
    table = np.broadcast_to(NO_PLANE, (len(roofs), k, 4)).copy()
    order = np.argsort(owner, kind="stable")
    slot_in = np.arange(len(owner)) - np.repeat(np.cumsum(per) - per, per)
    table[np.searchsorted(roofs, owner[order]), slot_in] = planes[order]
    out = np.broadcast_to(NO_PLANE, (len(faces), k, 4)).copy()
    hit = src >= 0
    out[hit] = table[np.searchsorted(roofs, src[hit])]
    return out


def clip_triangles(tri: np.ndarray, plane: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cut triangles (N, 3, 3) float64 by one plane each (N, 4) ``(a, h)``, keeping ``a·x <= h``.

    Returns ``(triangles (M, 3, 3), source (M,) int64 index into tri)``, orientation kept: a triangle wholly
    kept stays, one wholly cut off goes, one with one corner kept becomes a triangle, with two a quad (two
    triangles). Vectorized."""
    s = np.einsum("nvk,nk->nv", tri, plane[:, :3]) - plane[:, 3:4]
    inside = s <= 1e-12
    count = inside.sum(axis=1)
    n = np.arange(len(tri))
    keep = count == 3
    out = [tri[keep]]
    src = [n[keep]]

    def cut(i, j, rows):  # the point on edge i → j where s = 0
        si, sj = s[rows, i], s[rows, j]
        t = np.clip(si / np.where(si == sj, -1.0, si - sj), 0.0, 1.0)  # corners within 1e-12 of it stay put
        return tri[rows, i] + t[:, None] * (tri[rows, j] - tri[rows, i])

    one = np.flatnonzero(count == 1)
    if len(one):
        r = np.argmax(inside[one], axis=1)  # the corner kept
        a, b, c = r, (r + 1) % 3, (r + 2) % 3
        out.append(np.stack([tri[one, a], cut(a, b, one), cut(a, c, one)], axis=1))
        src.append(one)
    two = np.flatnonzero(count == 2)
    if len(two):
        r = np.argmax(~inside[two], axis=1)  # the corner cut off
        c, a, b = r, (r + 1) % 3, (r + 2) % 3
        bc, ca = cut(b, c, two), cut(c, a, two)
        pa, pb = tri[two, a], tri[two, b]
        out += [np.stack([pa, pb, bc], axis=1), np.stack([pa, bc, ca], axis=1)]
        src += [two, two]
    return np.concatenate(out), np.concatenate(src).astype(np.int64)
