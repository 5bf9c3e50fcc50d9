"""The lattice cut: faces cut by the world lattice planes ``x[axis] = k * cell_size`` (X, then Y, then Z on
vertical faces only), and the repair of the T-junctions left where differently cut faces meet."""

from __future__ import annotations

import numpy as np

from ..clip import slice_lattice
from ..geom.csr import offsets_of, run_starts
from ..geom.hashing import member
from ..geom.spatial import BoxHash, hash_cell
from ..mesh import Mesh
from .estimate import cut_families
from .model import _edge_codes

CUT_EPS = 1e-6
"""Lattice planes closer than ``CUT_EPS * cell_size`` to a face's extent along an axis do not cut it."""


def cut_lattice_axis(mesh: Mesh, mask: np.ndarray, axis: int, cell: float) -> Mesh:
    """Cut the convex faces in ``mask`` (F,) bool by the lattice planes ``x[axis] = k * cell`` (``axis`` 0, 1
    or 2) strictly inside their extent (by more than ``CUT_EPS * cell``); the other faces are kept. Returns
    the new mesh (uncut faces first, then the pieces by (parent, section)); the pieces share their points
    (:func:`core.clip.slice_lattice`), and points no face uses may remain."""
    if mesh.n_faces == 0:
        return mesh
    coord = mesh.points[mesh.face_points, axis]
    starts = mesh.face_offsets[:-1]
    fmin = np.minimum.reduceat(coord, starts)
    fmax = np.maximum.reduceat(coord, starts)
    k0 = np.ceil(fmin / cell + CUT_EPS).astype(np.int64)
    k1 = np.floor(fmax / cell - CUT_EPS).astype(np.int64)
    cut = np.flatnonzero(mask & (k1 >= k0))
    if len(cut) == 0:
        return mesh
    out, _, _ = slice_lattice(mesh, cut, axis, cell, k0[cut], k1[cut])
    return out


def _faces_of(mesh: Mesh, mask: np.ndarray) -> Mesh:
    """The faces where ``mask`` (F,) bool is true, over the same points (no compaction: indices stay)."""
    sizes = mesh.face_sizes()
    offsets = offsets_of(sizes[mask])
    return Mesh(mesh.points, offsets, mesh.face_points[np.repeat(mask, sizes)], mesh.symbol[mask], mesh.symbols,
                mesh.facade[mask], {k: v[mask] for k, v in mesh.attrs.items()})


def _lattice_cells(mesh: Mesh, cell: float) -> Mesh:
    """The faces of ``mesh`` (convex, welded) cut along X, then Y, then Z by the families :func:`cut_families`
    gives them; pieces share their points.

    The cuts run on a light copy whose only face data is the source face index: faces that need no later cut
    are set aside before each axis (the roofs before Z), so each cut handles only the faces it may cut, and
    symbol, facade and attrs are gathered once at the end. Faces keep their relative order; set-aside faces
    come before the later ones.
    """
    fam = cut_families(mesh.normals()) @ np.array([1, 2, 4])
    cur = Mesh(mesh.points, mesh.face_offsets, mesh.face_points, np.zeros(mesh.n_faces, np.int32), [""],
               np.zeros(mesh.n_faces, np.int64), {"src": np.arange(mesh.n_faces, dtype=np.int64),
                                                  "fam": fam.astype(np.int8)})
    done = []
    for axis in range(3):  # X, then Y, then Z (vertical faces only)
        pending = (cur.attrs["fam"] >> axis) > 0
        if not pending.all():
            done.append(_faces_of(cur, ~pending))
            cur = _faces_of(cur, pending)
        cur = cut_lattice_axis(cur, (cur.attrs["fam"] & (1 << axis)) > 0, axis, cell)
    parts = [*done, cur]
    sizes = np.concatenate([p.face_sizes() for p in parts])
    offsets = offsets_of(sizes)
    src = np.concatenate([p.attrs["src"] for p in parts])
    return Mesh(cur.points, offsets, np.concatenate([p.face_points for p in parts]), mesh.symbol[src],
                list(mesh.symbols), mesh.facade[src], {k: v[src] for k, v in mesh.attrs.items()})


def _repair_t_junctions(mesh: Mesh, tol: float, cell: float) -> tuple[Mesh, np.ndarray]:
    """Insert into each unshared edge the points of other unshared edges that lie on it (within ``tol``).

    A vertical face is cut along Z and its sloped neighbour is not, so the shared edge (a gable's rake)
    has the wall's cut points on one side only; inserting them makes the grid mesh conforming. Returns
    ``(mesh, edges)``: the repaired mesh and its sorted unique undirected edge codes (see :func:`_edge_codes`).
    """
    fp = mesh.face_points
    n = np.int64(mesh.n_points)
    code = _edge_codes(mesh)
    s = np.sort(code)
    new = run_starts(s)
    edges = s[new]
    once = new.copy()
    once[:-1] &= new[1:]
    lone = np.flatnonzero(member(code, s[once]))  # corners whose edge no other face has
    del s, new, once
    if len(lone) == 0:
        return mesh, edges
    ea = fp[lone]
    eb = np.where(code[lone] // n == ea, code[lone] % n, code[lone] // n)  # the other end (code = min n + max)
    del code
    cand = np.unique(np.concatenate([ea, eb]))
    pa, pb = mesh.points[ea], mesh.points[eb]
    lo = np.minimum(pa, pb) - tol
    hi = np.maximum(pa, pb) + tol
    ph = BoxHash(mesh.points[cand], hash_cell(lo, hi, len(cand), cell))
    hit_e, hit_p, hit_t = [], [], []
    for e, j in ph.pairs(lo, hi):
        q = cand[j]
        keep = (q != ea[e]) & (q != eb[e])
        e, q = e[keep], q[keep]
        d = pb[e] - pa[e]
        dd = np.einsum("ij,ij->i", d, d)
        t = np.einsum("ij,ij->i", mesh.points[q] - pa[e], d) / np.where(dd > 0, dd, 1.0)
        off = mesh.points[q] - (pa[e] + t[:, None] * d)
        on = (dd > 0) & (t > 0) & (t < 1) & (np.einsum("ij,ij->i", off, off) < tol * tol)
        hit_e.append(e[on])
        hit_p.append(q[on])
        hit_t.append(t[on])
    if not hit_e or not sum(len(x) for x in hit_e):
        return mesh, edges
    he, hp, ht = np.concatenate(hit_e), np.concatenate(hit_p), np.concatenate(hit_t)
    _, uniq = np.unique(he * n + hp, return_index=True)
    he, hp, ht = he[uniq], hp[uniq], ht[uniq]
    order = np.lexsort((ht, he))
    he, hp = he[order], hp[order]
    corner = lone[he]  # insert after this corner, in order along its edge
    # the new edges: each repaired edge a -> b becomes a -> q1 -> ... -> qk -> b
    run = run_starts(he)
    prev = np.where(run, ea[he], np.roll(hp, 1))
    last = np.append(run[1:], True)
    ends = np.concatenate([np.stack([prev, hp], axis=1), np.stack([hp[last], eb[he[last]]], axis=1)])
    added = np.sort(np.minimum(ends[:, 0], ends[:, 1]) * n + np.maximum(ends[:, 0], ends[:, 1]))
    gone = np.unique(np.minimum(ea[he], eb[he]) * n + np.maximum(ea[he], eb[he]))
    edges = np.union1d(edges[~member(edges, gone)], added)
    # the new corner list: the hits go in after their corner (np.insert keeps their order)
    out = np.insert(fp, corner + 1, hp)
    face = np.searchsorted(mesh.face_offsets, corner, side="right") - 1
    offsets = mesh.face_offsets + np.searchsorted(face, np.arange(mesh.n_faces + 1), side="left")
    return Mesh(mesh.points, offsets, out, mesh.symbol, list(mesh.symbols), mesh.facade, dict(mesh.attrs)), edges
