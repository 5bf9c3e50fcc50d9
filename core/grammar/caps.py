"""Closing the cuts of a 3D split (CGA): every piece of a solid cut by planes gets the faces of its cuts.

A solid's pieces between two cut planes keep their outer faces; the edges those faces have on a cut plane
form closed loops (the cross-section), and each loop, wound against the edges, is the cap that closes the
piece: the piece below a plane gets it facing along the cut direction, the piece above facing against it,
so every piece is a closed shell. Everything is vectorized: edges are chained by sorted keys and the loops
ordered by pointer jumping (log of the longest loop in numpy passes), with no loop over faces or caps.
"""

from __future__ import annotations

import numpy as np

from ..geom.csr import owners
from ..geom.weld import weld_rounded
from ..mesh import Mesh, merge
from .common import ensure_attrs

WELD_TOL = 1e-7
"""Points of different pieces closer than this (metres, rounded keys) are one cap corner."""


def _cycle_order(succ: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cycles of the permutation ``succ`` (N,) int64: ``(cycle (N,) int64 dense id, rank (N,) int64 position in
    its cycle from its lowest index)``, by pointer jumping (O(N log N), no Python loop over elements)."""
    n = len(succ)
    idx = np.arange(n, dtype=np.int64)
    low = idx.copy()
    jump = succ.copy()
    for _ in range(max(int(np.ceil(np.log2(max(n, 2)))) + 1, 1)):  # log2 of the longest cycle
        low = np.minimum(low, low[jump])
        jump = jump[jump]
    # list ranking: cut each cycle before its lowest element, then count the steps to that element
    nxt = np.where(succ == low, idx, succ)  # the element before the start points to itself: the end
    dist = np.where(nxt == idx, 0, 1).astype(np.int64)
    for _ in range(max(int(np.ceil(np.log2(max(n, 2)))) + 1, 1)):
        dist = dist + dist[nxt]  # the end has distance 0 and points to itself
        nxt = nxt[nxt]
    # dist: steps to the cycle's last element; rank from the start = length − 1 − dist
    _, cycle, length = np.unique(low, return_inverse=True, return_counts=True)
    cycle = cycle.reshape(-1)
    return cycle.astype(np.int64), (length[cycle] - 1 - dist).astype(np.int64)


def _met_both_ways(key: np.ndarray, u: np.ndarray, v: np.ndarray, live: np.ndarray) -> np.ndarray:
    """(M,) bool: edges ``u → v`` (M,) int64 of a ``key`` whose reverse ``v → u`` of the same key is among the
    ``live`` ones (rows compared as bytes, so no key arithmetic can overflow)."""
    rows = np.ascontiguousarray(np.stack([key, u, v], axis=1).astype(np.int64))
    back = np.ascontiguousarray(np.stack([key, v, u], axis=1).astype(np.int64))[live]
    view = np.dtype((np.void, 24))
    return np.isin(rows.view(view).reshape(-1), back.view(view).reshape(-1))


def cap_faces(pieces: Mesh, group: np.ndarray, plane: np.ndarray, direction: np.ndarray,
              offset: np.ndarray) -> tuple[Mesh, np.ndarray]:
    """The caps closing the pieces on their cut planes.

    pieces : the cut faces; group : (Q,) int64 the closed piece (part and slab) each face belongs to;
    plane : (Q, 2) bool whether the piece's lower (0) and upper (1) boundary is an interior cut;
    direction : (Q, 3) float64 unit cut direction; offset : (Q, 2) float64 the lower and upper planes' offsets.

    Returns ``(caps, cap_group (C,) int64)``: one face per loop of edges on a plane (its piece's group), the
    attributes of the first face of its group copied (facade −1). Loops that do not close (numerical trouble)
    make no cap.
    """
    q = pieces.n_faces
    if q == 0 or not plane.any():
        return Mesh.empty(), np.zeros(0, np.int64)
    sizes = pieces.face_sizes()
    face = owners(sizes)
    a = pieces.face_points
    b = a[pieces.next_corner()]
    pa, pb = pieces.points[a], pieces.points[b]
    d = direction[face]
    ta = np.einsum("ij,ij->i", pa, d)
    tb = np.einsum("ij,ij->i", pb, d)
    scale = max(1.0, float(np.abs(pieces.points).max()))
    eps = 1e-9 * scale
    edges, sides = [], []
    for side in (0, 1):  # the lower and the upper plane of each piece
        c = offset[face, side]
        on = plane[face, side] & (np.abs(ta - c) <= eps) & (np.abs(tb - c) <= eps)
        edges.append(np.flatnonzero(on))
        sides.append(np.full(int(on.sum()), side, np.int64))
    e = np.concatenate(edges)
    side = np.concatenate(sides)
    if len(e) == 0:
        return Mesh.empty(), np.zeros(0, np.int64)
    # cap edges run against the faces' edges: v → u
    _, weld = weld_rounded(np.concatenate([pb[e], pa[e]]), WELD_TOL * scale)
    u, v = weld[:len(e)], weld[len(e):]
    key = group[face[e]] * 2 + side
    keep = u != v
    # an edge met both ways on one plane (a face lying in the cut plane beside the section) cancels out
    big = int(weld.max()) + 1 if len(weld) else 1
    keep &= ~_met_both_ways(key, u, v, keep)
    e, side, u, v, key = e[keep], side[keep], u[keep], v[keep], key[keep]
    m = len(e)
    if m == 0:
        return Mesh.empty(), np.zeros(0, np.int64)
    start = key * big + u
    order = np.argsort(start, kind="stable")
    pos = np.searchsorted(start[order], key * big + v)
    pos = np.minimum(pos, m - 1)
    succ = order[pos]
    closed = (start[succ] == key * big + v)
    # a loop closes when every edge of its key finds its successor, once
    bad_key = np.unique(key[~closed])
    dup = np.bincount(succ[closed], minlength=m) > 1
    bad_key = np.union1d(bad_key, key[dup[succ] & closed])
    ok = ~np.isin(key, bad_key)
    if not ok.any():
        return Mesh.empty(), np.zeros(0, np.int64)
    e, side, u, key, succ = e[ok], side[ok], u[ok], key[ok], succ[ok]
    renum = np.cumsum(ok) - 1
    succ = renum[succ]
    cycle, rank = _cycle_order(succ)
    ordr = np.lexsort((rank, cycle))
    counts = np.bincount(cycle)
    good = counts >= 3
    corner_pts = np.concatenate([pb[e], pa[e]])[:len(e)][ordr]  # each cap corner: the start of its edge
    cyc_sorted = cycle[ordr]
    keepc = good[cyc_sorted]
    corner_pts = corner_pts[keepc]
    counts = counts[good]
    first_edge = ordr[np.concatenate([[0], np.cumsum(np.bincount(cycle))[:-1]])][good]
    src_face = face[e[first_edge]]
    offs = np.zeros(len(counts) + 1, np.int64)
    np.cumsum(counts, out=offs[1:])
    caps = Mesh(corner_pts, offs, np.arange(len(corner_pts), dtype=np.int64), pieces.symbol[src_face].copy(),
                list(pieces.symbols), np.full(len(counts), -1, np.int64),
                {k: v[src_face].copy() for k, v in pieces.attrs.items()})
    ensure_attrs(caps)
    caps.attrs["slot"][:] = 0
    return caps, group[src_face]


def close_split(pieces: Mesh, parent: np.ndarray, section: np.ndarray, faces_part: np.ndarray,
                direction: np.ndarray, offsets: np.ndarray, cuts: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                first_part: int) -> Mesh:
    """The pieces of a 3D split with their caps, every closed piece a part of its own.

    pieces : (Q faces) the split's pieces; parent (Q,) int64 index of the cut face, section (Q,) int64 its slab;
    faces_part (S,) int64 the part of each cut face; direction (S, 3) float64; offsets (S + 1,) int64 and cuts
    (K,) float64 the absolute cut offsets per face (CSR); lo, hi (S,) float64 the part's scope along the
    direction. Parts are renumbered from ``first_part`` by (part, slab). Pieces without area (slivers a cut
    leaves at a corner) are dropped: they would make a closed piece of nothing. Returns a new Mesh.
    """
    span = float(np.max(hi - lo, initial=1.0))
    keep = pieces.areas() > 1e-9 * max(span, 1.0) ** 2  # a sliver a nanometre of the span thin
    if not keep.all():
        pieces, parent, section = pieces.subset(keep), parent[keep], section[keep]
    key = faces_part[parent] * (int(section.max(initial=0)) + 2) + section
    _, group = np.unique(key, return_inverse=True)
    group = group.reshape(-1).astype(np.int64)
    ncut = np.diff(offsets)
    j = section
    if len(cuts) == 0:  # nothing was cut: every piece is its part, whole
        cuts = np.zeros(1)
    tol = 1e-9 * np.maximum(1.0, np.abs(hi - lo))
    lower = np.where(j > 0, cuts[np.minimum(offsets[parent] + j - 1, len(cuts) - 1)], -np.inf)
    upper = np.where(j < ncut[parent], cuts[np.minimum(offsets[parent] + j, len(cuts) - 1)], np.inf)
    plane = np.stack([(j > 0) & (lower > lo[parent] + tol[parent]) & (lower < hi[parent] - tol[parent]),
                      (j < ncut[parent]) & (upper > lo[parent] + tol[parent]) & (upper < hi[parent] - tol[parent])],
                     axis=1)
    offset = np.stack([np.where(np.isfinite(lower), lower, 0.0), np.where(np.isfinite(upper), upper, 0.0)], axis=1)
    caps, cap_group = cap_faces(pieces, group, plane, direction[parent], offset)
    out_parts = [pieces]
    if caps.n_faces:
        out_parts.append(caps)
    out = merge(out_parts) if len(out_parts) > 1 else pieces.copy()
    ensure_attrs(out)
    out.attrs["part"] = (first_part + np.concatenate([group, cap_group])).astype(np.int64)
    return out
