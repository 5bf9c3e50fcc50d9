"""Vectorized slab splitting of convex polygons: the cutting primitives of grammar and grid.

A face is cut by a family of parallel planes ``dot(p, d) = c``. Every output corner is either an
original corner or the crossing of an original edge with a cut plane, computed from the original edge
endpoints, so two neighbouring pieces (or two faces sharing an edge) get bit-identical cut points.

:func:`split_faces` cuts along any direction and gives every piece its own corners;
:func:`slice_lattice` cuts by the axis-aligned planes ``x[axis] = k * cell`` and makes every crossing of
an edge with a plane one point, shared by the pieces and faces on both sides of the edge (no weld needed).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .geom import polygon
from .geom.csr import local_index, offsets_of, owners, ranges, row_blocks, run_starts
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
        owner = owners(k_per)  # local face of each slab
        k = local_index(k_per)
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
    offsets = offsets_of(counts_o)
    corner_src = ranges(starts[order], counts_o)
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


def _below(t: np.ndarray, cell: float) -> np.ndarray:
    """(n,) int64: the largest k with ``k * cell < t`` (exact comparison with the products ``k * cell``)."""
    g = np.floor(t / cell).astype(np.int64)
    g += (g + 1) * cell < t
    g -= g * cell >= t
    return g


def _above(t: np.ndarray, cell: float) -> np.ndarray:
    """(n,) int64: the smallest k with ``k * cell > t``."""
    g = np.floor(t / cell).astype(np.int64)
    g -= (g - 1) * cell > t
    g += g * cell <= t
    return g


def slice_lattice(mesh: Mesh, faces: np.ndarray, axis: int, cell: float, k0: np.ndarray,
                  k1: np.ndarray) -> tuple[Mesh, np.ndarray, np.ndarray]:
    """Cut each selected convex face by the planes ``x[axis] = k * cell``, ``k0[s] <= k <= k1[s]``.

    Parameters
    ----------
    mesh : the source mesh (faces that share an edge share its two point indices)
    faces : (S,) int64 indices of the faces to cut (convex, each listed once)
    axis : 0, 1 or 2; cell : float lattice spacing
    k0, k1 : (S,) int64 first and last plane index of each face (``k1 < k0``: the face stays whole)

    Returns
    -------
    out : Mesh whose points are ``mesh.points`` (same indices) followed by the crossings, and whose faces are
        the faces not in ``faces`` (in order, untouched) followed by the pieces, ordered by (parent, section).
        Each crossing of an edge with a plane is one point, computed once from the edge's end of lower
        ``x[axis]`` (as :func:`split_faces` does) with ``x[axis]`` set to exactly ``k * cell``: the pieces on
        both sides of a chord, and two cut faces sharing an edge, share it. Pieces get their parent's symbol,
        facade and attrs. Empty pieces (fewer than three corners, no area) are dropped, and a face lying in
        a plane goes to the slab below it only (as in :func:`split_faces`). Points no face uses may remain.
    parent : (Q,) int64 index into ``faces`` of each piece
    section : (Q,) int64 slab index of each piece (slab j lies between planes ``k0 + j - 1`` and ``k0 + j``)
    """
    faces = np.asarray(faces, dtype=np.int64)
    k0 = np.asarray(k0, dtype=np.int64)
    k1 = np.maximum(np.asarray(k1, dtype=np.int64), k0 - 1)
    cell = float(cell)
    nslab = k1 - k0 + 2
    sizes = mesh.face_sizes()[faces]
    n_p = mesh.n_points
    # the corners of the selected faces: corner i runs from point pa to point pb
    coff = offsets_of(sizes)
    fl = owners(sizes)
    local = local_index(sizes)
    start = mesh.face_offsets[faces][fl]
    pa = mesh.face_points[start + local]
    pb = mesh.face_points[start + (local + 1) % sizes[fl]]
    t = mesh.points[:, axis]
    ta, tb = t[pa], t[pb]
    # the planes strictly crossing each edge, [ke0, ke1]; those of the corner's face too, [kc0, kc1]
    ke0 = _above(np.minimum(ta, tb), cell)
    ke1 = _below(np.maximum(ta, tb), cell)
    kf0, kf1 = k0[fl], k1[fl]
    kc0, kc1 = np.maximum(ke0, kf0), np.minimum(ke1, kf1)
    ncross = np.maximum(kc1 - kc0 + 1, 0)
    # one point per (edge, plane): each edge some face crosses gets a block of ke1 - ke0 + 1 points
    crossed = np.flatnonzero(ncross)
    low_first = ta[crossed] <= tb[crossed]
    u = np.where(low_first, pa[crossed], pb[crossed])  # the end of lower x[axis]
    v = np.where(low_first, pb[crossed], pa[crossed])
    edge_codes, first, edge = np.unique(u * np.int64(n_p) + v, return_index=True, return_inverse=True)
    eu, ev, ek0 = u[first], v[first], ke0[crossed][first]
    nper = ke1[crossed][first] - ek0 + 1
    ebase = offsets_of(nper)
    owner = owners(nper)
    c = (ek0[owner] + local_index(nper)) * cell
    pu, pv = mesh.points[eu[owner]], mesh.points[ev[owner]]
    tu = pu[:, axis]
    xp = pu + ((c - tu) / (pv[:, axis] - tu))[:, None] * (pv - pu)
    xp[:, axis] = c
    ecross = np.zeros(len(pa), dtype=np.int64)  # point of plane k on corner c's edge: ecross[c] + k
    ecross[crossed] = n_p + ebase[edge] - ke0[crossed]
    del u, v, low_first, edge, owner, c, pu, pv, tu, ke1
    # the pieces, block by block of faces (their temporaries stay small)
    cut = _Slicing(cell, faces, k0, nslab, coff, offsets_of(nslab), fl, pa, pb, ta, tb, kc0, kc1, ncross, ecross)
    pieces = _Pieces.concat([_block_pieces(cut.block(f0, f1)) for f0, f1 in row_blocks(coff, _BLOCK)])
    return _assemble(mesh, cut, pieces, xp)


_BLOCK = 1 << 18  # corners per block of faces in slice_lattice


@dataclass(frozen=True)
class _Slicing:
    """The faces one :func:`slice_lattice` call cuts, their planes and their corners.

    Per face (S,): ``faces`` (mesh face indices), ``k0`` first plane, ``nslab`` slabs, ``coff`` (S + 1,) CSR
    offsets of the corners, ``sbase`` (S + 1,) offsets of the slabs. Per corner (C,), face after face:
    ``fl`` its face (index into ``faces``), ``pa``/``pb`` the points its edge runs from/to, ``ta``/``tb``
    their coordinates along the axis, ``kc0``..``kc1`` the planes of its face crossing the edge, ``ncross``
    how many, ``ecross`` the crossing point of plane k at ``ecross + k``. ``f_base``: index of the first face
    in the whole call (a block of faces counts its faces from 0)."""

    cell: float
    faces: np.ndarray
    k0: np.ndarray
    nslab: np.ndarray
    coff: np.ndarray
    sbase: np.ndarray
    fl: np.ndarray
    pa: np.ndarray
    pb: np.ndarray
    ta: np.ndarray
    tb: np.ndarray
    kc0: np.ndarray
    kc1: np.ndarray
    ncross: np.ndarray
    ecross: np.ndarray
    f_base: int = 0

    def block(self, f0: int, f1: int) -> _Slicing:
        """The faces ``f0:f1`` and their corners, faces counted from ``f0``."""
        c0, c1 = int(self.coff[f0]), int(self.coff[f1])
        per_corner = {k: getattr(self, k)[c0:c1] for k in ("pa", "pb", "ta", "tb", "kc0", "kc1", "ncross", "ecross")}
        return replace(self, faces=self.faces[f0:f1], k0=self.k0[f0:f1], nslab=self.nslab[f0:f1],
                       coff=self.coff[f0:f1 + 1] - c0, sbase=self.sbase[f0:f1 + 1] - self.sbase[f0],
                       fl=self.fl[c0:c1] - f0, f_base=self.f_base + f0, **per_corner)


@dataclass(frozen=True)
class _Pieces:
    """Pieces in CSR form: corner points ``fp`` (sum count,), ``count``, ``parent`` (index into the sliced
    faces) and ``section`` (slab index), each (Q,) int64."""

    fp: np.ndarray
    count: np.ndarray
    parent: np.ndarray
    section: np.ndarray

    @classmethod
    def concat(cls, parts: list[_Pieces]) -> _Pieces:
        if not parts:
            return cls(*(np.zeros(0, np.int64) for _ in range(4)))
        return cls(*(np.concatenate([getattr(p, k) for p in parts]) for k in ("fp", "count", "parent", "section")))


def _block_pieces(cut: _Slicing) -> _Pieces:
    """The pieces of one block of faces (faces with fewer than three corners and those lying in their slab's
    lower plane left out; parent counted from ``cut.f_base``)."""
    cell, sbase, fl, k0, nslab = cut.cell, cut.sbase, cut.fl, cut.k0, cut.nslab
    pa, ta, tb, kc0, kc1, ncross, ecross = cut.pa, cut.ta, cut.tb, cut.kc0, cut.kc1, cut.ncross, cut.ecross
    f_base = cut.f_base
    kf0 = k0[fl]
    # the boundary of each face walked with its crossings: per corner its start point, then its crossings
    # in walking order; element e has point ep[e] and slab es[e] (and es[e] + 1 when it lies on a plane)
    nel = 1 + ncross
    eoff = offsets_of(nel)
    n_e = int(eoff[-1])
    at_corner = eoff[:-1]
    ep = np.empty(n_e, dtype=np.int64)
    es = np.empty(n_e, dtype=np.int64)
    on = np.ones(n_e, dtype=bool)
    ep[at_corner] = pa
    s_v = np.clip(_below(ta, cell) - kf0 + 1, 0, nslab[fl] - 1)
    es[at_corner] = s_v
    on[at_corner] = (s_v < nslab[fl] - 1) & ((kf0 + s_v) * cell == ta)
    crossed = np.flatnonzero(ncross)
    xc = np.repeat(crossed, ncross[crossed])  # corner of each crossing element
    rank = local_index(ncross[crossed])
    kx = np.where(tb[xc] > ta[xc], kc0[xc] + rank, kc1[xc] - rank)
    xe = eoff[xc] + 1 + rank
    ep[xe] = ecross[xc] + kx
    es[xe] = kx - kf0[xc]
    del xc, rank, kx, xe
    # records (slab, element): sorted by slab id, then by the element's order along the boundary
    gid = sbase[np.repeat(fl, nel)] + es
    twin = np.flatnonzero(on)
    shift = max(int(n_e).bit_length(), 1)
    if int(sbase[-1]) < 2 ** (62 - shift):  # one int64 key (slab id, element)
        key = np.concatenate([(gid << shift) + np.arange(n_e, dtype=np.int64), ((gid[twin] + 1) << shift) + twin])
        key.sort()
        rec_g, rec_e = key >> shift, key & ((1 << shift) - 1)
        del key
    else:
        rec_e = np.concatenate([np.arange(n_e, dtype=np.int64), twin])
        rec_g = np.concatenate([gid, gid[twin] + 1])
        order = np.lexsort((rec_e, rec_g))
        rec_g, rec_e = rec_g[order], rec_e[order]
    upper = rec_g == gid[rec_e] + 1
    n = len(rec_g)
    if n == 0:
        return _Pieces.concat([])
    run = run_starts(rec_g)
    starts = np.flatnonzero(run)
    count = np.diff(np.append(starts, n))
    g = rec_g[starts]
    parent = np.searchsorted(sbase, g, side="right") - 1
    section = g - sbase[parent]
    # a piece made only of upper copies of points on a plane lies in its slab's lower plane: drop it
    keep = (count >= 3) & ~np.logical_and.reduceat(upper, starts)
    if keep.all():
        return _Pieces(ep[rec_e], count, parent + f_base, section)
    return _Pieces(ep[rec_e[np.repeat(keep, count)]], count[keep], parent[keep] + f_base, section[keep])


def _assemble(mesh: Mesh, cut: _Slicing, pieces: _Pieces, xp: np.ndarray) -> tuple[Mesh, np.ndarray, np.ndarray]:
    """The output of :func:`slice_lattice` from its ``pieces`` and the crossing points ``xp`` (appended to the
    mesh's points)."""
    faces, cell, k0, nslab, coff = cut.faces, cut.cell, cut.k0, cut.nslab, cut.coff
    fp, count, parent, section = pieces.fp, pieces.count, pieces.parent, pieces.section
    # the extent of each face along the axis, for the pieces' extents
    tmin = np.minimum.reduceat(cut.ta, coff[:-1]) if len(cut.ta) else np.zeros(0)
    tmax = np.maximum.reduceat(cut.ta, coff[:-1]) if len(cut.ta) else np.zeros(0)
    points = np.concatenate([mesh.points, xp])
    offsets = offsets_of(count)
    # pieces without area (a cut through collinear corners, or grazing a corner) are empty: drop them. A
    # piece of a convex face reaching into the open slab has area, so only the pieces thin along the axis
    # are measured: a piece spans [max(lo, tmin), min(hi, tmax)] of its slab [lo, hi] and face [tmin, tmax]
    lo = np.where(section > 0, (k0[parent] + section - 1) * cell, -np.inf)
    hi = np.where(section < nslab[parent] - 1, (k0[parent] + section) * cell, np.inf)
    thin = np.flatnonzero(np.minimum(hi, tmax[parent]) - np.maximum(lo, tmin[parent]) <= 1e-9 * cell)
    del lo, hi
    good = np.ones(len(count), dtype=bool)
    if len(thin):
        tfp, toff = fp[ranges(offsets[thin], count[thin])], offsets_of(count[thin])
        par = np.unique(parent[thin])
        pc, poff = ranges(coff[par], np.diff(coff)[par]), offsets_of(np.diff(coff)[par])
        parent_area = polygon.areas(mesh.points, cut.pa[pc], poff)
        good[thin] = polygon.areas(points, tfp, toff) > SLIVER * parent_area[np.searchsorted(par, parent[thin])]
    if not good.all():
        fp = fp[np.repeat(good, count)]
        count, parent, section = count[good], parent[good], section[good]
        offsets = offsets_of(count)
    src = faces[parent]
    if len(faces) == mesh.n_faces and np.array_equal(faces, np.arange(mesh.n_faces)):  # every face is cut
        out_offsets, out_fp, sel = offsets, fp, src
    else:
        keep_f = np.ones(mesh.n_faces, dtype=bool)
        keep_f[faces] = False
        sizes = mesh.face_sizes()
        out_sizes = np.concatenate([sizes[keep_f], count])
        out_offsets = offsets_of(out_sizes)
        out_fp = np.concatenate([mesh.face_points[np.repeat(keep_f, sizes)], fp])
        sel = np.concatenate([np.flatnonzero(keep_f), src])
    out = Mesh(points, out_offsets, out_fp, mesh.symbol[sel], list(mesh.symbols), mesh.facade[sel],
               {k: v[sel] for k, v in mesh.attrs.items()})
    return out, parent, section
