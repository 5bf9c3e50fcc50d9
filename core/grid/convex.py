"""Convex split of the non-convex faces before the lattice cut: cuts along edge extensions at reflex
corners (a triangulation would add a row of grid points along every diagonal)."""

from __future__ import annotations

import numpy as np

from ..geom.csr import offsets_of, ranges, row_gather
from ..mesh import Mesh, merge


def _plane_coords(p3: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(m, n, 2) float64 coordinates of the corners ``p3`` (m, n, 3) in the plane of each face's ``normals``
    (m, 3), relative to the face's first corner."""
    ax = np.where((np.abs(normals[:, 0]) < 0.9)[:, None], np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    u = np.cross(normals, ax)
    u /= np.linalg.norm(u, axis=1)[:, None]
    v = np.cross(normals, u)
    rel = p3 - p3[:, :1]
    return np.stack([np.einsum("mnk,mk->mn", rel, u), np.einsum("mnk,mk->mn", rel, v)], axis=2)


def _convex_split(mesh: Mesh, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                             np.ndarray]:
    """Split the simple polygons ``faces`` (S,) int64 of ``mesh`` into convex pieces, all at once.

    At a reflex corner a polygon is cut along the extension of one of the corner's edges (the shorter of
    the two cuts) up to the nearest boundary crossing; repeated, over every pending piece of every face at
    once, until no reflex corner is left. On a rectilinear footprint every cut is axis-aligned, so the cuts
    add few grid points (a triangulation would add a line of points along every diagonal).

    Returns ``(offsets, corners, parent, new_points, failed)``: the pieces in CSR form (``offsets`` (Q+1,)
    int64, ``corners`` int64 point indices where ``i >= mesh.n_points`` is ``new_points[i - n_points]``
    (E, 3) float64, a point on a face's edge where a cut ends), ``parent`` (Q,) int64 index into ``faces``,
    and ``failed`` (S,) bool: faces for which no cut is found (self-intersecting) and that have no pieces.
    Pieces and new points come in the order of a depth-first split of each face, face after face.
    """
    sizes = mesh.face_sizes()[faces]
    normals = mesh.normals()[faces]
    # every corner of every face gets its own working id, with its plane coordinates
    corner, _ = row_gather(mesh.face_offsets, faces)
    ids = [mesh.face_points[corner]]
    p3 = [mesh.points[ids[0]]]
    p2 = [np.zeros((len(corner), 2))]
    start = np.cumsum(sizes) - sizes
    for n in np.unique(sizes):
        sel = np.flatnonzero(sizes == n)
        at = start[sel][:, None] + np.arange(n)
        p2[0][at] = _plane_coords(p3[0][at], normals[sel])
    lo = np.minimum.reduceat(p2[0], start, axis=0)
    hi = np.maximum.reduceat(p2[0], start, axis=0)
    size = (hi - lo).max(axis=1)
    size = np.where(size > 0, size, 1.0)
    eps = 1e-9 * size
    limit = 4 * sizes + 8
    n_work = len(corner)
    # pending pieces: (offsets, working ids, face, path); path is the piece's place in the split tree
    poff = offsets_of(sizes)
    pids = np.arange(n_work, dtype=np.int64)
    pface = np.arange(len(faces), dtype=np.int64)
    ppath = np.zeros((len(faces), 0), np.int8)
    popped = np.zeros(len(faces), np.int64)
    failed = np.zeros(len(faces), bool)
    out_ids, out_face, out_path, out_size = [], [], [], []
    new_face, new_path = [], []
    while len(pface):
        ppath = np.concatenate([ppath, np.full((len(pface), 1), -1, np.int8)], axis=1)
        np.add.at(popped, pface, 1)
        failed |= popped >= limit
        psz = np.diff(poff)
        P2 = np.concatenate(p2)
        P3 = np.concatenate(p3)
        nxt_off, nxt_ids, nxt_face, nxt_path = [], [], [], []
        for m in np.unique(psz):
            sel = np.flatnonzero(psz == m)
            poly = pids[poff[sel][:, None] + np.arange(m)]  # (k, m)
            f = pface[sel]
            q = P2[poly]  # (k, m, 2)
            a, c = np.roll(q, 1, axis=1), np.roll(q, -1, axis=1)
            e1, e2 = q - a, c - q
            turn = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]
            isref = turn < (-eps[f] * size[f])[:, None]
            has = isref.any(axis=1)
            done = ~has
            out_ids.append(poly[done])
            out_face.append(f[done])
            out_path.append(ppath[sel[done]])
            out_size.append(np.full(int(done.sum()), m, np.int64))
            sel, poly, f, q = sel[has], poly[has], f[has], q[has]
            if len(sel) == 0:
                continue
            k = len(sel)
            r = np.argmax(isref[has], axis=1)
            rows = np.arange(k)
            o = q[rows, r]
            dirs = np.stack([o - q[rows, (r - 1) % m], o - q[rows, (r + 1) % m]], axis=1)  # (k, 2, 2)
            dirs = dirs / np.sqrt((dirs ** 2).sum(axis=2))[..., None]
            ea, eb = q, np.roll(q, -1, axis=1)  # edge j: corner j -> j + 1
            e = eb - ea
            ao = ea - o[:, None]  # (k, m, 2)
            d = dirs[:, :, None, :]  # (k, 2, 1, 2)
            den = d[..., 0] * e[:, None, :, 1] - d[..., 1] * e[:, None, :, 0]  # (k, 2, m)
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (ao[:, None, :, 0] * e[:, None, :, 1] - ao[:, None, :, 1] * e[:, None, :, 0]) / den
                s = (ao[:, None, :, 0] * d[..., 1] - ao[:, None, :, 1] * d[..., 0]) / den
            j = np.arange(m)
            adj = (j[None, :] == r[:, None]) | (((j + 1) % m)[None, :] == r[:, None])
            ok = (~adj[:, None, :] & (np.abs(den) >= 1e-14) & (t > eps[f][:, None, None])
                  & (s >= -1e-9) & (s <= 1 + 1e-9))
            tt = np.where(ok, t, np.inf).reshape(k, 2 * m)
            best = np.argmin(tt, axis=1)
            found = np.isfinite(tt[rows, best])
            failed[f[~found]] = True
            sel, poly, f, q, r, best = sel[found], poly[found], f[found], q[found], r[found], best[found]
            k = len(sel)
            if k == 0:
                continue
            rows = np.arange(k)
            kh = best % m
            sh = np.clip(s.reshape(-1, 2 * m)[found][rows, best], 0.0, 1.0)
            k1 = (kh + 1) % m
            elen = np.sqrt(((q[rows, k1] - q[rows, kh]) ** 2).sum(axis=1))
            at_a = sh * elen <= eps[f]
            at_b = ~at_a & ((1 - sh) * elen <= eps[f])
            make = ~at_a & ~at_b
            pa, pb = poly[rows, kh], poly[rows, k1]
            x = np.where(at_a, pa, pb)
            nm = int(make.sum())
            if nm:
                x[make] = n_work + np.arange(nm)
                n_work += nm
                s_m = sh[make][:, None]
                p3.append(P3[pa[make]] + s_m * (P3[pb[make]] - P3[pa[make]]))
                p2.append(P2[pa[make]] + s_m * (P2[pb[make]] - P2[pa[make]]))
                new_face.append(f[make])
                new_path.append(ppath[sel[make]])
            rot = poly[rows[:, None], (r[:, None] + j) % m]  # the reflex corner first
            kk = (kh - r) % m  # the hit edge runs rot[kk] -> rot[kk + 1], 1 <= kk <= m - 2
            jj = np.arange(m + 1)
            rx = np.concatenate([rot, x[:, None]], axis=1)
            # first piece: rot[0..kk] then x (unless x is rot[kk])
            first = np.where(jj <= kk[:, None], rx[:, :m + 1], x[:, None])
            has1 = x != rot[rows, kk]
            m1 = (jj <= kk[:, None]) | ((jj == kk[:, None] + 1) & has1[:, None])
            # second piece: x (unless x is rot[kk + 1]), rot[kk + 1 .. m - 1], rot[0]
            has2 = x != rot[rows, (kk + 1) % m]
            src = np.clip(kk[:, None] + jj, 0, m - 1)
            second = np.where(jj == 0, x[:, None], np.where(jj <= (m - 1 - kk)[:, None], rot[rows[:, None], src],
                                                              rot[:, :1]))
            m2 = np.where(jj == 0, has2[:, None], jj <= (m - kk)[:, None])
            for piece, mask, bit in ((second, m2, 0), (first, m1, 1)):
                cnt = mask.sum(axis=1)
                keep = cnt >= 3
                nxt_ids.append(piece[keep][mask[keep]])
                nxt_off.append(cnt[keep])
                nxt_face.append(f[keep])
                pth = ppath[sel[keep]].copy()
                pth[:, -1] = bit
                nxt_path.append(pth)
        if not nxt_face:
            break
        cnt = np.concatenate(nxt_off)
        pface = np.concatenate(nxt_face)
        live = ~failed[pface]
        pids = np.concatenate(nxt_ids)[np.repeat(live, cnt)]
        cnt, pface = cnt[live], pface[live]
        poff = offsets_of(cnt)
        ppath = np.concatenate(nxt_path)[live]
    # the depth-first order: by face, then by path (an internal node before its subtrees, second before first)
    depth = max([p.shape[1] for p in out_path + new_path] + [0])
    pad = lambda ps: np.concatenate([np.pad(p, ((0, 0), (0, depth - p.shape[1])), constant_values=-1)  # noqa: E731
                                     for p in ps]) if ps else np.zeros((0, depth), np.int8)
    P3 = np.concatenate(p3)
    base = mesh.n_points
    ids_all = np.concatenate(ids)
    remap = np.full(n_work, -1, np.int64)
    remap[:len(ids_all)] = ids_all
    nf = np.concatenate(new_face) if new_face else np.zeros(0, np.int64)
    keep_new = ~failed[nf]
    npath = pad(new_path)
    order_n = np.lexsort((*npath[keep_new].T[::-1], nf[keep_new]))
    new_work = (len(ids_all) + np.arange(len(nf)))[keep_new][order_n]
    remap[new_work] = base + np.arange(len(new_work))
    new_points = P3[new_work]
    of = np.concatenate(out_face)
    osz = np.concatenate(out_size)
    oid = np.concatenate([o.reshape(-1) for o in out_ids])
    opath = pad(out_path)
    good = ~failed[of]
    order = np.lexsort((*opath[good].T[::-1], of[good]))
    starts = (np.cumsum(osz) - osz)[good][order]
    cnt = osz[good][order]
    offsets = offsets_of(cnt)
    gather = ranges(starts, cnt)
    return offsets, remap[oid[gather]], of[good][order], new_points, failed


def split_convex(mesh: Mesh) -> Mesh:
    """``mesh`` with each non-convex face replaced by convex pieces (split_faces cuts convex faces).

    The non-convex faces are split all at once (:func:`_convex_split`, a loop over split rounds and piece
    sizes); a face that cannot be split falls back to its ear-clipped triangles.
    """
    concave = np.flatnonzero(mesh._concave_faces())
    if len(concave) == 0:
        return mesh
    offsets, fp, parent, new_points, failed = _convex_split(mesh, concave)
    par = concave[parent]
    if failed.any():
        t, tf = mesh.triangulate()
        bad = np.isin(tf, concave[failed])
        tri = t[bad]
        tri_face = tf[bad]
        sizes = np.concatenate([np.diff(offsets), np.full(len(tri), 3, np.int64)])
        fp = np.concatenate([fp, tri.reshape(-1)])
        offsets = np.concatenate([offsets, offsets[-1] + 3 * np.arange(1, len(tri) + 1)])
        par = np.concatenate([par, tri_face])
        order = np.argsort(par, kind="stable")  # the faces in the order of their source faces
        starts = offsets[:-1][order]
        par, cnt = par[order], sizes[order]
        offsets = offsets_of(cnt)
        fp = fp[ranges(starts, cnt)]
    split = Mesh(np.concatenate([mesh.points, new_points]), offsets, fp, mesh.symbol[par], list(mesh.symbols),
                 mesh.facade[par], {k: v[par] for k, v in mesh.attrs.items()})
    keep = np.ones(mesh.n_faces, dtype=bool)
    keep[concave] = False
    return merge([mesh.subset(keep), split.compact()])
