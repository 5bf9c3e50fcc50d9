"""The grammar's cutting step: :func:`core.clip.split_faces` made exact for whole selections.

On top of the slab clipper this handles three things the grammar needs:

- concave faces (footprint caps) that a cut crosses are first cut into convex pieces
  (:func:`core.geom.triangulate.triangulate`, then the Hertel–Mehlhorn merge of triangles across
  non-essential diagonals);
- faces perpendicular to the cut direction (a box's top in a story split) are not clipped but put
  whole into the one slab that holds them, the lower one when they lie exactly on a cut plane, so
  no face is duplicated or lost;
- pieces of zero area (a cut that only touches a corner or an edge) are dropped (by the clipper).
"""

from __future__ import annotations

import numpy as np

from ..clip import split_faces
from ..geom.csr import owners, ranges
from ..geom.triangulate import concave_faces, triangulate
from ..mesh import Mesh, merge
from .common import corner_offsets, face_minmax

FLAT_TOL = 1e-9
"""A face whose extent along the cut direction is below ``FLAT_TOL × max(1, its diameter)`` is flat."""


def convex_pieces(mesh: Mesh, faces: np.ndarray) -> tuple[Mesh, np.ndarray]:
    """The selected faces with every concave one replaced by convex pieces.

    faces : (S,) int64. Returns ``(work, origin)``: a Mesh of convex faces (symbol, facade and
    attributes copied) and ``origin`` (W,) int64, the index into ``faces`` each work face comes from
    (non-decreasing). The Python loop runs over concave faces only (rare: footprint caps).
    """
    faces = np.asarray(faces, np.int64)
    work = take_faces(mesh, faces)
    concave = concave_faces(work.points, work.face_offsets, work.face_points)
    if not concave.any():
        return work, np.arange(len(faces), dtype=np.int64)
    bent = np.flatnonzero(concave)
    corners, offs = corner_offsets(work, bent)
    tris, _ = triangulate(work.points, offs, work.face_points[corners])  # n - 2 per face, face by face
    first = offs - 2 * np.arange(len(bent) + 1)  # face k's triangles: first[k]:first[k + 1]
    nrm = work.normals()
    polys: list[list[int]] = []
    src: list[int] = []
    for k, f in enumerate(bent):  # concave faces only
        for poly in _merge_triangles(work.points, tris[first[k]:first[k + 1]].tolist(), nrm[f]):
            poly = [v for i, v in enumerate(poly) if v != poly[i - 1]]  # a point visited twice in a row
            if len(poly) >= 3:
                polys.append(poly)
                src.append(int(f))
    keep = np.flatnonzero(~concave)
    corners, _ = corner_offsets(work, keep)
    sizes = np.concatenate([work.face_sizes()[keep], [len(p) for p in polys]]).astype(np.int64)
    fp = np.concatenate([work.face_points[corners], np.array([i for p in polys for i in p], np.int64)])
    origin = np.concatenate([keep, np.array(src, np.int64)])
    offsets = np.zeros(len(sizes) + 1, np.int64)
    np.cumsum(sizes, out=offsets[1:])
    both = Mesh(work.points, offsets, fp, work.symbol[origin], list(work.symbols), work.facade[origin],
                {k: v[origin] for k, v in work.attrs.items()})
    order = np.argsort(origin, kind="stable")
    return take_faces(both, order), origin[order]


def take_faces(mesh: Mesh, order: np.ndarray) -> Mesh:
    """The faces ``order`` (S,) int64 of ``mesh``, in that order, with unused points dropped."""
    order = np.asarray(order, np.int64)
    corners, offs = corner_offsets(mesh, order)
    return Mesh(mesh.points, offs, mesh.face_points[corners], mesh.symbol[order], list(mesh.symbols),
                mesh.facade[order], {k: v[order] for k, v in mesh.attrs.items()}).compact()


def _merge_triangles(points: np.ndarray, tris: list[list[int]], normal: np.ndarray) -> list[list[int]]:
    """Hertel–Mehlhorn: merge triangles of one polygon across diagonals while the result stays convex."""
    polys = [list(t) for t in tris]
    changed = True
    while changed:
        changed = False
        for i in range(len(polys)):
            for j in range(i + 1, len(polys)):
                merged = _join(polys[i], polys[j])
                if merged is not None and _is_convex(points[merged], normal):
                    polys[i] = merged
                    polys.pop(j)
                    changed = True
                    break
            if changed:
                break
    return polys


def _join(a: list[int], b: list[int]) -> list[int] | None:
    """Two polygons sharing one edge (a has u→v, b has v→u) joined into one, or None."""
    na = len(a)
    for i in range(na):
        u, v = a[i], a[(i + 1) % na]
        nb = len(b)
        for j in range(nb):
            if b[j] == v and b[(j + 1) % nb] == u:
                # walk a from v around to u, then b from u around to v (exclusive)
                out = [a[(i + 1 + k) % na] for k in range(na)]  # v ... u
                out += [b[(j + 2 + k) % nb] for k in range(nb - 2)]
                return out
    return None


def _is_convex(pts: np.ndarray, normal: np.ndarray) -> bool:
    """True when the polygon (n, 3) turns left at every corner around ``normal``."""
    a = pts
    b = np.roll(pts, -1, axis=0)
    c = np.roll(pts, -2, axis=0)
    turn = np.cross(b - a, c - b) @ normal
    return bool((turn >= -1e-12 * max(1.0, float(np.abs(pts).max()) ** 2)).all())


def split(mesh: Mesh, faces: np.ndarray, direction: np.ndarray, cut_offsets: np.ndarray,
          cuts: np.ndarray) -> tuple[Mesh, np.ndarray, np.ndarray]:
    """Cut the selected faces into slabs between parallel planes, exactly (see the module docstring).

    Parameters
    ----------
    mesh : source mesh; faces : (S,) int64 face indices
    direction : (S, 3) float64 unit plane normal per face
    cut_offsets : (S + 1,) int64 CSR row pointer into ``cuts``
    cuts : (K,) float64 sorted plane offsets per face (planes ``dot(p, direction) = c``)

    Returns ``(pieces, parent, section)`` like :func:`core.clip.split_faces`: parent (Q,) int64 index
    into ``faces``, section (Q,) int64 slab index (slab k lies between cut k − 1 and cut k).
    """
    faces = np.asarray(faces, np.int64)
    direction = np.broadcast_to(np.asarray(direction, np.float64), (len(faces), 3))
    cut_offsets = np.asarray(cut_offsets, np.int64)
    cuts = np.asarray(cuts, np.float64)
    if len(faces) == 0:
        return Mesh.empty(), np.zeros(0, np.int64), np.zeros(0, np.int64)
    corners, offs = corner_offsets(mesh, faces)
    pts = mesh.points[mesh.face_points[corners]]
    owner = owners(np.diff(offs))
    t = np.einsum("ij,ij->i", pts, direction[owner])
    tmin, tmax = face_minmax(t, offs)
    diam = _diameters(pts, offs)
    flat = (tmax - tmin) <= FLAT_TOL * np.maximum(1.0, diam)
    ncut = np.diff(cut_offsets)
    parts: list[tuple[Mesh, np.ndarray, np.ndarray]] = []
    cut = np.flatnonzero(~flat)
    if len(cut):
        work, origin = convex_pieces(mesh, faces[cut])
        face_of = cut[origin]  # index into ``faces`` of each work face
        n = ncut[face_of]
        w_offs = np.zeros(work.n_faces + 1, np.int64)
        np.cumsum(n, out=w_offs[1:])
        src = np.repeat(cut_offsets[:-1][face_of], n) + (np.arange(int(w_offs[-1])) - np.repeat(w_offs[:-1], n))
        pieces, par, sec = split_faces(work, np.arange(work.n_faces), direction[face_of], w_offs, cuts[src])
        parts.append((pieces, face_of[par], sec))
    whole = np.flatnonzero(flat)
    if len(whole):
        # faces perpendicular to the cuts are not clipped: each goes into the slab holding it (the lower
        # one when it lies on a cut plane)
        tm = 0.5 * (tmin + tmax)[whole]
        eps = FLAT_TOL * np.maximum(1.0, np.maximum(np.abs(tm), diam[whole]))
        n = ncut[whole]
        owner_c = owners(n)
        idx = ranges(cut_offsets[:-1][whole], n)
        below = cuts[idx] < (tm - eps)[owner_c]
        sec = np.bincount(owner_c, weights=below, minlength=len(whole)).astype(np.int64)
        parts.append((take_faces(mesh, faces[whole]), whole, sec))
    pieces = merge([p[0] for p in parts]) if len(parts) > 1 else parts[0][0]
    parent = np.concatenate([p[1] for p in parts])
    section = np.concatenate([p[2] for p in parts])
    return pieces, parent, section


def _diameters(pts: np.ndarray, offs: np.ndarray) -> np.ndarray:
    """(W,) float64 bounding-box diagonal of each face from its corners (C, 3) and CSR offsets."""
    if len(offs) <= 1:
        return np.zeros(0)
    lo = np.minimum.reduceat(pts, offs[:-1], axis=0)
    hi = np.maximum.reduceat(pts, offs[:-1], axis=0)
    return np.linalg.norm(hi - lo, axis=1)
