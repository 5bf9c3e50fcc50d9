"""Vectorized slab splitting of convex polygons: the one cutting primitive of grammar and grid.

A face is cut by a family of parallel planes ``dot(p, d) = c``. Every output corner is either an
original corner or the crossing of an original edge with a cut plane, computed from the original edge
endpoints, so two neighbouring pieces (or two faces sharing an edge) get bit-identical cut points.
"""

from __future__ import annotations

import numpy as np

from .mesh import Mesh

SLIVER = 1e-12
"""Pieces with less than ``SLIVER ×`` their parent face's area are empty and dropped."""


def split_faces(mesh: Mesh, faces: np.ndarray, direction: np.ndarray, cut_offsets: np.ndarray,
                cuts: np.ndarray) -> tuple[Mesh, np.ndarray, np.ndarray]:
    """Cut each selected convex face into slabs.

    Parameters
    ----------
    mesh : the source mesh
    faces : (S,) int64 indices of the faces to cut
    direction : (S, 3) or (3,) float64 plane normal per selected face (need not be unit length)
    cut_offsets : (S + 1,) int64 CSR row pointer into ``cuts``
    cuts : (K,) float64 sorted cut values ``c`` of each face (planes ``dot(p, direction) = c``)

    Returns
    -------
    pieces : Mesh of the pieces (symbol, facade and attrs copied from the parent face); pieces that
        would be empty (fewer than three corners, or no area) are dropped, and a face lying in a cut
        plane goes to the slab below that plane only. Points are not shared between pieces (weld
        afterwards if needed).
    parent : (Q,) int64 index into ``faces`` of each piece's source face
    section : (Q,) int64 slab index k of each piece (slab k lies between cut k-1 and cut k)
    """
    faces = np.asarray(faces, dtype=np.int64)
    s = len(faces)
    direction = np.broadcast_to(np.asarray(direction, dtype=np.float64), (s, 3))
    ncut = np.diff(cut_offsets)
    nslab = ncut + 1
    sizes = mesh.face_sizes()[faces]
    piece_parts: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    for n in np.unique(sizes):  # loop over distinct corner counts only
        sel = np.flatnonzero(sizes == n)
        corner = mesh.face_offsets[faces[sel]][:, None] + np.arange(n)[None, :]
        pidx = mesh.face_points[corner]  # (m, n)
        pos = mesh.points[pidx]  # (m, n, 3)
        t = np.einsum("mnk,mk->mn", pos, direction[sel])
        # slabs of these faces
        k_per = nslab[sel]
        owner = np.repeat(np.arange(len(sel)), k_per)  # local face of each slab
        k = np.arange(int(k_per.sum())) - np.repeat(np.cumsum(k_per) - k_per, k_per)
        lo_idx = cut_offsets[sel][owner] + k - 1
        hi_idx = cut_offsets[sel][owner] + k
        has_lo = k > 0
        has_hi = k < ncut[sel][owner]
        lo = np.where(has_lo, cuts[np.clip(lo_idx, 0, max(len(cuts) - 1, 0))] if len(cuts) else 0.0, -np.inf)
        hi = np.where(has_hi, cuts[np.clip(hi_idx, 0, max(len(cuts) - 1, 0))] if len(cuts) else 0.0, np.inf)
        ts = t[owner]  # (q, n)
        ps = pos[owner]  # (q, n, 3)
        tn = np.roll(ts, -1, axis=1)
        pn = np.roll(ps, -1, axis=1)
        lo_c, hi_c = lo[:, None], hi[:, None]
        inside = (ts >= lo_c) & (ts <= hi_c)
        rising = tn > ts
        # crossing of edge i->i+1 with plane c, strictly between its endpoints
        cross_lo = ((ts < lo_c) & (tn > lo_c)) | ((ts > lo_c) & (tn < lo_c))
        cross_hi = ((ts < hi_c) & (tn > hi_c)) | ((ts > hi_c) & (tn < hi_c))
        # every crossing is computed from the edge's lower end along ``direction``: an edge shared by two
        # faces is walked in opposite directions, and this keeps their cut points bit-identical
        tu = np.where(rising, ts, tn)
        tv = np.where(rising, tn, ts)
        pu = np.where(rising[..., None], ps, pn)
        pv = np.where(rising[..., None], pn, ps)
        with np.errstate(divide="ignore", invalid="ignore"):
            a_lo = (lo_c - tu) / (tv - tu)
            a_hi = (hi_c - tu) / (tv - tu)
            p_lo = np.where(cross_lo[..., None], pu + a_lo[..., None] * (pv - pu), ps)
            p_hi = np.where(cross_hi[..., None], pu + a_hi[..., None] * (pv - pu), ps)
        # order along the edge: rising edges meet lo first, falling edges hi first
        first_p = np.where(rising[..., None], p_lo, p_hi)
        first_m = np.where(rising, cross_lo, cross_hi)
        second_p = np.where(rising[..., None], p_hi, p_lo)
        second_m = np.where(rising, cross_hi, cross_lo)
        cand_p = np.stack([ps, first_p, second_p], axis=2).reshape(len(owner), 3 * n, 3)
        cand_m = np.stack([inside, first_m, second_m], axis=2).reshape(len(owner), 3 * n)
        count = cand_m.sum(axis=1)
        # a face lying in a cut plane belongs to the slab below it only: drop its copy in the slab above
        in_lower_plane = has_lo & ~(first_m | second_m).any(axis=1) & ~(inside & (ts > lo_c)).any(axis=1)
        ok = (count >= 3) & ~in_lower_plane
        par_area = 0.5 * np.linalg.norm(np.cross(pos, np.roll(pos, -1, axis=1)).sum(axis=1), axis=1)
        piece_parts.append((sel[owner[ok]], k[ok], cand_p[ok][cand_m[ok]], count[ok], par_area[owner[ok]]))
    if not piece_parts:
        return Mesh.empty(), np.zeros(0, np.int64), np.zeros(0, np.int64)
    parent = np.concatenate([p[0] for p in piece_parts])
    section = np.concatenate([p[1] for p in piece_parts])
    points = np.concatenate([p[2] for p in piece_parts])
    counts = np.concatenate([p[3] for p in piece_parts])
    order = np.lexsort((section, parent))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    counts_o = counts[order]
    offsets = np.zeros(len(order) + 1, dtype=np.int64)
    np.cumsum(counts_o, out=offsets[1:])
    corner_src = np.repeat(starts[order], counts_o) + (np.arange(int(offsets[-1])) - np.repeat(offsets[:-1], counts_o))
    src = faces[parent[order]]
    pieces = Mesh(points[corner_src], offsets, np.arange(int(offsets[-1]), dtype=np.int64), mesh.symbol[src].copy(),
                  list(mesh.symbols), mesh.facade[src].copy(), {k: v[src].copy() for k, v in mesh.attrs.items()})
    parent, section = parent[order], section[order]
    # pieces without area (a cut through collinear corners, or grazing a corner) are empty: drop them
    parent_area = np.concatenate([p[4] for p in piece_parts])[order]
    good = pieces.areas() > SLIVER * parent_area
    if not good.all():
        pieces, parent, section = pieces.subset(good), parent[good], section[good]
    return pieces, parent, section


def replace_faces(mesh: Mesh, faces: np.ndarray, pieces: Mesh) -> Mesh:
    """``mesh`` with the faces at indices ``faces`` removed and ``pieces`` appended (symbol tables merged)."""
    from .mesh import merge

    keep = np.ones(mesh.n_faces, dtype=bool)
    keep[np.asarray(faces, dtype=np.int64)] = False
    return merge([mesh.subset(keep), pieces])
