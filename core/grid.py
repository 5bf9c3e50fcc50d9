"""The grid model (thesis 4.2 "Grid Model"): points on the building surface with a CSR neighbour graph.

``subdivide_grid`` (thesis 5.3.1 "Subdivide Grid") cuts a building surface by a world lattice of spacing
``cell_size`` and welds the pieces into one connected surface; ``GridModel.from_mesh`` turns an already
fine mesh into a grid model (points welded, adjacency from the mesh edges).

Axes: the thesis works in Houdini (Y up) and cuts along X, then Z (the two horizontal axes), then Y (up)
on vertical faces only. Here Z is up, so the cuts run along X, then Y, then Z on vertical faces only:
horizontal and sloped faces already get a grid from the two horizontal families, and a vertical cut
would add a second family of lines parallel to one of them (the thesis' "double splits").
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from .clip import slice_lattice
from .errors import BudgetError, GeometryError, ParameterError
from .mesh import Mesh, merge
from .schema import NodeSchema, Param, register

VERTICAL_NZ = 1e-3
"""A face is vertical (gets the Z cut) when the Z component of its unit normal is below this."""

CUT_EPS = 1e-6
"""Lattice planes closer than ``CUT_EPS * cell_size`` to a face's extent along an axis do not cut it."""

WELD_REL = 1e-4
"""Points closer than about ``WELD_REL * cell_size`` are one grid point."""

_BLOCK = 1 << 18  # corners per block of the blockwise corner passes

_M1, _M2, _M3 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB), np.uint64(0x9E3779B97F4A7C15)


@dataclass
class GridModel:
    """Simulation points on the surface.

    Attributes
    ----------
    points : (N, 3) float64 positions (metres, Z up)
    normals : (N, 3) float32 unit normals (area-weighted mean of the adjacent faces)
    symbol : (N,) int32 index into ``symbols`` (the symbol of the point's dominant face)
    symbols : list[str]
    facade : (N,) int64 facade id of the point's dominant face
    indptr : (N + 1,) int64 CSR row pointer of the neighbour graph (undirected, no self loops)
    indices : (E2,) int32 neighbour point indices
    cell_size : float, lattice spacing in metres
    mesh : Mesh, the grid surface itself (faces over these points), for display and rain casting
    """

    points: np.ndarray
    normals: np.ndarray
    symbol: np.ndarray
    symbols: list[str]
    facade: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    cell_size: float
    mesh: Mesh
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of grid points N."""
        return len(self.points)

    def degree(self) -> np.ndarray:
        """(N,) int64 neighbour count per point."""
        return np.diff(self.indptr)

    def select(self, names) -> np.ndarray:
        """(N,) bool mask of points whose symbol is in ``names`` ("*" = all)."""
        if isinstance(names, str):
            names = [names]
        names = list(names)
        if "*" in names:
            return np.ones(self.n, dtype=bool)
        ids = [self.symbols.index(s) for s in names if s in self.symbols]
        return np.isin(self.symbol, np.array(ids, dtype=np.int32))

    @classmethod
    def from_mesh(cls, mesh: Mesh, cell_size: float, weld_tol: float | None = None) -> GridModel:
        """Build a grid model whose points are the (welded) points of ``mesh`` and whose graph is its edges.

        ``weld_tol`` defaults to ``cell_size * WELD_REL``; 0 takes the points as they are (the mesh is
        already welded). Welding is robust: points closer than ``weld_tol / 64`` always merge, whatever
        their position (see :func:`weld_labels`). Point symbol and facade
        come from the adjacent face of largest area (ties: lowest face index).
        """
        tol = cell_size * WELD_REL if weld_tol is None else float(weld_tol)
        m = weld_mesh(mesh, tol) if tol > 0 else _drop_repeated_corners(mesh)
        return _grid_model(cls, m, np.unique(_edge_codes(m)), cell_size)


def _grid_model(cls, m: Mesh, edges: np.ndarray, cell_size: float) -> GridModel:
    """The :class:`GridModel` over the points and faces of ``m`` (welded, no repeated corners), whose graph is
    the sorted unique undirected edge codes ``edges`` (see :func:`_edge_codes`)."""
    n = m.n_points
    a = m.face_points
    # both directions of each edge sorted by (src, dst): the CSR rows
    lo, hi = edges // n, edges % n
    code = np.concatenate([edges, hi * np.int64(n) + lo])
    del lo, hi
    code.sort()
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(code // n, minlength=n), out=indptr[1:])
    dst = (code % n).astype(np.int32)
    del code
    # one Newell pass gives face normals and areas; normals: area-weighted face normals at the points
    cf = m.corner_face()
    newell = np.ascontiguousarray(_newell(m).T)
    fa = 0.5 * np.sqrt(newell[0] ** 2 + newell[1] ** 2 + newell[2] ** 2)
    acc = np.stack([np.bincount(a, weights=newell[k][cf], minlength=n) for k in range(3)])
    ln = np.sqrt(acc[0] ** 2 + acc[1] ** 2 + acc[2] ** 2)
    normals = (acc / np.where(ln > 0, ln, 1.0)).T.astype(np.float32)
    # symbol and facade of the dominant face; a point whose faces agree on both takes any of them
    dom = _dominant_face(a, cf, fa, n, _facade_code(m))
    return cls(m.points.copy(), normals, m.symbol[dom].astype(np.int32), list(m.symbols),
               m.facade[dom].astype(np.int64), indptr, dst, float(cell_size), m)


def _drop_repeated_corners(mesh: Mesh) -> Mesh:
    """``mesh.drop_repeated_corners()``, or ``mesh`` itself when it has no repeated corner, no face with
    fewer than three corners and no unused point (checked without building a new mesh)."""
    fp = mesh.face_points
    used = np.zeros(mesh.n_points, dtype=bool)
    used[fp] = True
    if (mesh.n_faces == 0 or mesh.face_sizes().min() >= 3) and used.all() and not (fp == fp[mesh.next_corner()]).any():
        return mesh
    return mesh.drop_repeated_corners()


def _facade_code(mesh: Mesh) -> np.ndarray | None:
    """(F,) int64 equal for faces with equal (symbol, facade), or None when the facade ids are too large."""
    if mesh.n_faces == 0:
        return None
    lo, hi = int(mesh.facade.min()), int(mesh.facade.max())
    ns = max(len(mesh.symbols), 1)
    if (hi - lo + 1) * ns >= 2 ** 62:
        return None
    return (mesh.facade - lo) * ns + mesh.symbol


def _dominant_face(point: np.ndarray, face: np.ndarray, area: np.ndarray, n: int,
                   same: np.ndarray | None = None) -> np.ndarray:
    """(n,) int64: for each point the face of largest ``area`` among its corners, ties to the lowest index.

    point, face : (C,) int64 point and face of each corner; area : (F,) float64. With ``same`` (F,) int64,
    faces of equal ``same`` are interchangeable: a point whose faces all have one value gets any of them
    (only the other points are ranked). A point no corner uses gets face 0. The corners are grouped by
    point with one sort of an int64 key (point, corner)."""
    dom = np.zeros(n, dtype=np.int64)
    if len(point) == 0:
        return dom
    if same is not None:
        dom[point] = face  # any face of each point
        code = same[face]
        mixed = np.zeros(n, dtype=bool)
        mixed[point[code != same[dom[point]]]] = True
        del code
        sel = np.flatnonzero(mixed[point])
        point, face = point[sel], face[sel]
        if len(point) == 0:
            return dom
    n_c = len(point)
    if n * n_c < 2 ** 62:
        order = np.sort(point * np.int64(n_c) + np.arange(n_c, dtype=np.int64)) % n_c
    else:
        order = np.argsort(point, kind="stable")
    p, f = point[order], face[order]
    run = _run_starts(p)
    starts = np.flatnonzero(run)
    fa = area[f]
    best = np.maximum.reduceat(fa, starts)
    lowest = np.minimum.reduceat(np.where(fa == best[np.cumsum(run) - 1], f, np.iinfo(np.int64).max), starts)
    dom[p[starts]] = lowest
    return dom


def _face_blocks(offsets: np.ndarray, block: int = _BLOCK) -> Iterator[tuple[int, int]]:
    """Yield ``(f0, f1)`` ranges of consecutive faces with about ``block`` corners each (at least one face):
    corner-level temporaries of one block stay small enough to be reused from the cache."""
    n_f = len(offsets) - 1
    f0 = 0
    while f0 < n_f:
        f1 = min(max(int(np.searchsorted(offsets, offsets[f0] + block, side="right")) - 1, f0 + 1), n_f)
        yield f0, f1
        f0 = f1


def _newell(mesh: Mesh) -> np.ndarray:
    """(F, 3) float64 Newell vector of each face: twice its vector area (normal × 2 area); block by block."""
    out = np.zeros((mesh.n_faces, 3))
    cols = np.ascontiguousarray(mesh.points.T)  # gathers of contiguous columns are cheaper than of rows
    off = mesh.face_offsets
    for f0, f1 in _face_blocks(off):
        o = off[f0:f1 + 1] - off[f0]
        fp = mesh.face_points[off[f0]:off[f1]]
        sizes = np.diff(o)
        nxt = np.arange(1, len(fp) + 1)
        nxt[o[1:][sizes > 0] - 1] = o[:-1][sizes > 0]
        p = [c[fp] for c in cols]
        q = [c[fp[nxt]] for c in cols]
        for k in range(3):
            a, b = (k + 1) % 3, (k + 2) % 3
            out[f0:f1, k] = np.add.reduceat(p[a] * q[b] - p[b] * q[a], np.minimum(o[:-1], max(len(fp) - 1, 0)))
        out[f0:f1][sizes == 0] = 0.0
    return out


# ---------------------------------------------------------------------------------------------- hashing
def _mix(x: np.ndarray) -> np.ndarray:
    """The splitmix64 finalizer on (P,) uint64 (wrapping arithmetic), in place."""
    x ^= x >> np.uint64(30)
    x *= _M1
    x ^= x >> np.uint64(27)
    x *= _M2
    x ^= x >> np.uint64(31)
    return x


def _hash3(keys: np.ndarray) -> np.ndarray:
    """(P,) int64 hash of (P, 3) int64 rows: equal rows give equal hashes; distinct rows, structured or
    not (lattice indices, float bit patterns), collide only by chance (about P² / 2**64)."""
    k = np.ascontiguousarray(keys, dtype=np.int64).view(np.uint64)
    with np.errstate(over="ignore"):
        h = _mix(k[:, 0] + _M3)
        h = _mix(h ^ k[:, 1])
        h = _mix(h ^ k[:, 2])
    return h.view(np.int64)


def _run_starts(sorted_values: np.ndarray) -> np.ndarray:
    """(K,) bool: True where a run of equal values of a sorted (K,) array starts."""
    run = np.ones(len(sorted_values), dtype=bool)
    run[1:] = sorted_values[1:] != sorted_values[:-1]
    return run


def _group(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Group equal rows of (P, 3) int64 ``keys``: ``(inverse (P,), first (G,), order (P,), run (P,) bool)``
    where ``keys[order]`` has equal rows contiguous and ``run`` marks where each group starts in it."""
    h = _hash3(keys)
    order = np.argsort(h)
    hs = h[order]
    run = _run_starts(hs)
    inverse = np.empty(len(keys), dtype=np.int64)
    inverse[order] = np.cumsum(run) - 1
    first = order[run]
    ks = keys[order]
    if not (ks[1:] == ks[:-1]).all(axis=1)[~run[1:]].all():  # a hash collision: sort the rows exactly
        _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        inverse = inverse.reshape(-1).astype(np.int64)
        order = np.argsort(inverse, kind="stable")
        run = _run_starts(inverse[order])
    return inverse, first.astype(np.int64), order, run


def group_rows(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Group equal rows of a (P, 3) int64 array.

    Returns ``(inverse (P,) int64 group of each row, first (G,) int64 index of a row of each group)``.
    Rows are hashed to one int64 and sorted once; a hash collision (checked) falls back to a row sort.
    """
    keys = np.ascontiguousarray(keys, dtype=np.int64)
    if len(keys) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    inverse, first, _, _ = _group(keys)
    return inverse, first


def _member(values: np.ndarray, sorted_set: np.ndarray) -> np.ndarray:
    """(K,) bool: which of the (K,) int64 ``values`` are in the sorted (S,) int64 ``sorted_set``.

    Only the values sharing their 20 lowest bits with a member are looked up (few, when the set is small)."""
    out = np.zeros(len(values), dtype=bool)
    if len(sorted_set) == 0:
        return out
    bucket = np.zeros(1 << 20, dtype=bool)
    bucket[sorted_set & 0xFFFFF] = True
    maybe = np.flatnonzero(bucket[values & 0xFFFFF])
    pos = np.minimum(np.searchsorted(sorted_set, values[maybe]), len(sorted_set) - 1)
    out[maybe] = sorted_set[pos] == values[maybe]
    return out


def _repeated_rows(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The groups of equal rows of (P, 3) int64 ``keys`` that have two rows or more.

    Returns ``(idx (M,) int64, starts (G,) int64)``: the rows of each group contiguous in ``idx``, groups
    starting at ``starts``. The hashes are sorted once (``np.sort``, no argsort); only the rows whose hash
    occurs twice or more are then grouped exactly (:func:`_group`, collisions checked).
    """
    h = _hash3(keys)
    s = np.sort(h)
    rep = s[1:][s[1:] == s[:-1]]
    del s
    if len(rep) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    cand = np.flatnonzero(_member(h, np.unique(rep)))
    _, _, order, run = _group(keys[cand])
    starts = np.flatnonzero(run)
    size = np.diff(np.append(starts, len(run)))
    many = size >= 2
    idx = cand[order[np.repeat(many, size)]]
    new_starts = np.zeros(int(many.sum()), dtype=np.int64)
    np.cumsum(size[many][:-1], out=new_starts[1:])
    return idx, new_starts


def weld_labels(points: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Cluster points closer than about ``tol``.

    Points are grouped by the cells of a lattice of spacing ``tol`` whose walls lie halfway between
    multiples of ``tol`` (exact duplicates share a cell); the points within ``tol / 64`` of a cell wall
    are also grouped by three more lattices shifted by ``tol / 4``, ``tol / 2`` and ``3 tol / 4``, and all
    groups are joined transitively. (Grid points mostly have coordinates on the world lattice, multiples
    of ``cell_size = tol / WELD_REL``: halfway walls keep them away from walls, so few points need the
    shifted lattices.) Two points closer than ``tol / 64`` always merge: if a cell wall of the first
    lattice separates them, both are near it, and of the three shifted lattices at most two are
    separated by the two other axes. Plain rounding, instead, splits a pair that straddles a rounding
    boundary however close its points are. Points share a cell only when closer than ``tol`` in every
    coordinate; farther points merge only through a chain of such pairs. Only cells holding two points
    or more are grouped (:func:`_repeated_rows`), so the cost is one hash and one sort when few merge.

    Returns ``(labels (P,) int64 cluster of each point, reps (G,) int64 index of one point per cluster)``:
    each cluster is represented by its lowest point index, and clusters are numbered in that order.
    """
    p = np.asarray(points, dtype=np.float64)
    n = len(p)
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    q = p / tol + 0.5
    cells = np.floor(q)
    frac = q - cells
    risky = np.flatnonzero(np.any((frac < 1.0 / 64) | (frac > 63.0 / 64), axis=1))
    del frac
    groups = [_repeated_rows(cells.astype(np.int64))]
    del cells
    if len(risky):
        qr = q[risky]
        for s in (1, 2, 3):
            idx, starts = _repeated_rows(np.floor(qr + s / 4.0).astype(np.int64))
            groups.append((risky[idx], starts))
    lattices = [(idx, starts, np.repeat(np.arange(len(starts)), np.diff(np.append(starts, len(idx)))))
                for idx, starts in groups if len(idx)]
    lab = np.arange(n, dtype=np.int64)
    changed = bool(lattices)
    while changed:  # join the groups of all lattices: every point takes the least label of its cells
        changed = False
        for idx, starts, gid in lattices:
            new = np.minimum.reduceat(lab[idx], starts)[gid]
            if not np.array_equal(new, lab[idx]):
                lab[idx] = new
                changed = True
    # every label is the least index of its cluster: the clusters' own points are its representatives
    is_rep = lab == np.arange(n)
    new_id = np.cumsum(is_rep) - 1
    return new_id[lab], np.flatnonzero(is_rep)


def weld_mesh(mesh: Mesh, tol: float) -> Mesh:
    """``mesh`` with points closer than about ``tol`` merged (:func:`weld_labels`), repeated corners
    and faces left with fewer than three corners removed. Face order and face data are kept."""
    if mesh.n_points == 0:
        return mesh.copy()
    labels, reps = weld_labels(mesh.points, tol)
    out = Mesh(mesh.points[reps], mesh.face_offsets.copy(), labels[mesh.face_points], mesh.symbol.copy(),
               list(mesh.symbols), mesh.facade.copy(), {k: v.copy() for k, v in mesh.attrs.items()})
    return out.drop_repeated_corners()


# ---------------------------------------------------------------------------------------------- box queries
class PointHash:
    """A uniform hash grid over points for box queries.

    points : (N, 3) float64; h : cell size of the hash (metres).
    """

    def __init__(self, points: np.ndarray, h: float) -> None:
        self.points = np.asarray(points, dtype=np.float64)
        self.h = float(h)
        hv = _hash3(np.floor(self.points / self.h).astype(np.int64))
        self.order = np.argsort(hv, kind="stable")
        self.sorted = hv[self.order]

    def pairs(self, lo: np.ndarray, hi: np.ndarray, max_pairs: int = 1 << 22) -> Iterator[tuple[np.ndarray,
                                                                                                 np.ndarray]]:
        """Yield ``(box (K,) int64, point (K,) int64)`` chunks of the pairs with ``lo <= point <= hi``.

        lo, hi : (M, 3) float64 box corners. Each chunk holds at most about ``max_pairs`` candidate pairs;
        a pair may (rarely, on a hash collision) be yielded twice.
        """
        lo = np.asarray(lo, dtype=np.float64).reshape(-1, 3)
        hi = np.asarray(hi, dtype=np.float64).reshape(-1, 3)
        if len(lo) == 0 or len(self.points) == 0:
            return
        k0 = np.floor(lo / self.h).astype(np.int64)
        ext = np.maximum(np.floor(hi / self.h).astype(np.int64) - k0 + 1, 0)
        ncell = ext.prod(axis=1)
        csum = np.cumsum(ncell)
        b0 = 0
        while b0 < len(lo):
            base = csum[b0 - 1] if b0 else 0
            b1 = max(int(np.searchsorted(csum, base + max_pairs, side="right")), b0 + 1)
            yield from self._pairs_of(np.arange(b0, b1), k0, ext, ncell, lo, hi, max_pairs)
            b0 = b1

    def _pairs_of(self, boxes, k0, ext, ncell, lo, hi, max_pairs):
        nc = ncell[boxes]
        b = np.repeat(boxes, nc)
        local = np.arange(int(nc.sum()), dtype=np.int64) - np.repeat(np.cumsum(nc) - nc, nc)
        ey, ez = ext[b, 1], ext[b, 2]
        cell = k0[b] + np.stack([local // (ey * ez), (local // ez) % ey, local % ez], axis=1)
        hv = _hash3(cell)
        left = np.searchsorted(self.sorted, hv, side="left")
        cnt = np.searchsorted(self.sorted, hv, side="right") - left
        keep = cnt > 0
        b, left, cnt = b[keep], left[keep], cnt[keep]
        ccum = np.cumsum(cnt)
        c0 = 0
        while c0 < len(cnt):
            base = ccum[c0 - 1] if c0 else 0
            c1 = max(int(np.searchsorted(ccum, base + max_pairs, side="right")), c0 + 1)
            cc = cnt[c0:c1]
            pb = np.repeat(b[c0:c1], cc)
            off = np.arange(int(cc.sum()), dtype=np.int64) - np.repeat(np.cumsum(cc) - cc, cc)
            pi = self.order[np.repeat(left[c0:c1], cc) + off]
            p = self.points[pi]
            ok = np.all((p >= lo[pb]) & (p <= hi[pb]), axis=1)
            yield pb[ok], pi[ok]
            c0 = c1


def hash_cell(lo: np.ndarray, hi: np.ndarray, n_points: int, base: float) -> float:
    """A hash cell size for querying boxes (M, 3) ``lo``/``hi`` against ``n_points`` points: ``base``
    doubled until the cells the boxes cover number at most about four times the points plus 27 per box.

    A box covers at least 8 cells however large they are, so the per-box allowance must exceed 8: with
    less, many small boxes over few points (M > N) would double the cell until one cell held every point
    and each box were tested against all of them (M × N pairs)."""
    h = float(base)
    if len(lo) == 0:
        return h
    size = np.maximum(np.asarray(hi) - np.asarray(lo), 0.0)
    budget = 4.0 * n_points + 27.0 * len(lo)
    for _ in range(60):
        cells = np.prod(np.floor(size / h) + 2.0, axis=1).sum()
        if cells <= budget:
            break
        h *= 2.0
    return h


# ---------------------------------------------------------------------------------------------- estimate
def cut_families(normals: np.ndarray) -> np.ndarray:
    """(F, 3) bool: which lattice families (planes x = k c, y = k c, z = k c) cut each face.

    normals : (F, 3) float64 unit face normals. Every non-vertical face is cut along X and Y (its
    projection on the ground becomes c × c cells). A vertical face (``|nz| < VERTICAL_NZ``) is cut along
    Z and along the one horizontal axis that runs more nearly along it (X when ``|ny| >= |nx|``): on an
    axis-aligned wall that is the thesis' rule, and on an oblique wall the other family would only add a
    second set of vertical lines between the first (the "double splits" the thesis avoids on roofs).
    """
    n = np.asarray(normals, dtype=np.float64)
    vertical = np.abs(n[:, 2]) < VERTICAL_NZ
    along_x = np.abs(n[:, 1]) >= np.abs(n[:, 0])
    return np.stack([~vertical | along_x, ~vertical | ~along_x, vertical], axis=1)


def _estimate_terms(mesh: Mesh) -> tuple[float, float, float]:
    """``(area term, edge term, corner term)`` so that points ≈ a / c² + b / c + k (see estimate_points)."""
    n = mesh.normals()
    fam = cut_families(n)
    # lattice nodes per unit area: the product of the densities of the two families that cut the face
    dens = np.where(fam[:, 2], np.where(fam[:, 0], np.abs(n[:, 1]), np.abs(n[:, 0])), np.abs(n[:, 2]))
    d = np.abs(mesh.points[mesh.face_points[mesh.next_corner()]] - mesh.points[mesh.face_points])
    cross = (d * fam[mesh.corner_face()]).sum(axis=1)
    return float((mesh.areas() * dens).sum()), float(cross.sum()) / 2.0, 0.5 * len(mesh.face_points)


def estimate_points(mesh: Mesh, cell_size: float) -> int:
    """A cheap estimate of the number of grid points ``subdivide_grid`` makes from ``mesh``.

    Each face contributes the lattice nodes of its area (the two families that cut it, see
    :func:`cut_families`: ``area * |nz| / c**2`` for a roof, ``area * max(|nx|, |ny|) / c**2`` for a wall)
    and the crossings of its edges with those lattice planes, half each since an edge is shared by two
    faces, plus half a point per corner. Returns an int (the mesh is not cut).
    """
    if mesh.n_faces == 0:
        return 0
    qa, qb, qc = _estimate_terms(mesh)
    c = float(cell_size)
    return int(np.ceil(qa / (c * c) + qb / c + qc))


def fitting_cell_size(mesh: Mesh, max_points: int) -> float:
    """The smallest cell size (three significant digits, rounded up) whose :func:`estimate_points` is at
    most ``max_points``; ``inf`` when the faces' corners alone exceed it."""
    if mesh.n_faces == 0:
        return 0.0
    qa, qb, qc = _estimate_terms(mesh)
    room = max_points - qc - 1.0
    if room <= 0:
        return float("inf")
    # qa u^2 + qb u = room with u = 1 / c
    u = room / qb if qa <= 0 else (-qb + np.sqrt(qb * qb + 4.0 * qa * room)) / (2.0 * qa)
    c = 1.0 / u
    step = 10.0 ** (np.floor(np.log10(c)) - 2)
    c = float(np.ceil(c / step) * step)
    while estimate_points(mesh, c) > max_points:
        c = float(np.ceil(c * 1.01 / step) * step)
    return c


# ---------------------------------------------------------------------------------------------- cutting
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
    corner = np.repeat(mesh.face_offsets[faces], sizes) + (np.arange(int(sizes.sum())) -
                                                           np.repeat(np.cumsum(sizes) - sizes, sizes))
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
    poff = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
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
        poff = np.concatenate([[0], np.cumsum(cnt)]).astype(np.int64)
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
    offsets = np.concatenate([[0], np.cumsum(cnt)]).astype(np.int64)
    gather = np.repeat(starts, cnt) + (np.arange(int(offsets[-1])) - np.repeat(offsets[:-1], cnt))
    return offsets, remap[oid[gather]], of[good][order], new_points, failed


def _convex_faces(mesh: Mesh) -> Mesh:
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
        offsets = np.concatenate([[0], np.cumsum(cnt)]).astype(np.int64)
        fp = fp[np.repeat(starts, cnt) + (np.arange(int(offsets[-1])) - np.repeat(offsets[:-1], cnt))]
    split = Mesh(np.concatenate([mesh.points, new_points]), offsets, fp, mesh.symbol[par], list(mesh.symbols),
                 mesh.facade[par], {k: v[par] for k, v in mesh.attrs.items()})
    keep = np.ones(mesh.n_faces, dtype=bool)
    keep[concave] = False
    return merge([mesh.subset(keep), split.compact()])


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
    offsets = np.zeros(int(mask.sum()) + 1, dtype=np.int64)
    np.cumsum(sizes[mask], out=offsets[1:])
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
    offsets = np.zeros(len(sizes) + 1, dtype=np.int64)
    np.cumsum(sizes, out=offsets[1:])
    src = np.concatenate([p.attrs["src"] for p in parts])
    return Mesh(cur.points, offsets, np.concatenate([p.face_points for p in parts]), mesh.symbol[src],
                list(mesh.symbols), mesh.facade[src], {k: v[src] for k, v in mesh.attrs.items()})


def _edge_codes(mesh: Mesh) -> np.ndarray:
    """(C,) int64 code ``min * P + max`` of the undirected edge from each corner to the next."""
    fp = mesh.face_points
    nxt = fp[mesh.next_corner()]
    return np.minimum(fp, nxt) * np.int64(mesh.n_points) + np.maximum(fp, nxt)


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
    new = _run_starts(s)
    edges = s[new]
    once = new.copy()
    once[:-1] &= new[1:]
    lone = np.flatnonzero(_member(code, s[once]))  # corners whose edge no other face has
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
    ph = PointHash(mesh.points[cand], hash_cell(lo, hi, len(cand), cell))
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
    run = _run_starts(he)
    prev = np.where(run, ea[he], np.roll(hp, 1))
    last = np.append(run[1:], True)
    ends = np.concatenate([np.stack([prev, hp], axis=1), np.stack([hp[last], eb[he[last]]], axis=1)])
    added = np.sort(np.minimum(ends[:, 0], ends[:, 1]) * n + np.maximum(ends[:, 0], ends[:, 1]))
    gone = np.unique(np.minimum(ea[he], eb[he]) * n + np.maximum(ea[he], eb[he]))
    edges = np.union1d(edges[~_member(edges, gone)], added)
    # the new corner list: the hits go in after their corner (np.insert keeps their order)
    out = np.insert(fp, corner + 1, hp)
    face = np.searchsorted(mesh.face_offsets, corner, side="right") - 1
    offsets = mesh.face_offsets + np.searchsorted(face, np.arange(mesh.n_faces + 1), side="left")
    return Mesh(mesh.points, offsets, out, mesh.symbol, list(mesh.symbols), mesh.facade, dict(mesh.attrs)), edges


GRID_SCHEMA = NodeSchema(
    "subdivide_grid", "grid", "Subdivide Grid",
    "Cut the building surface by a world lattice into uniform cells welded across facades: the grid "
    "points that carry the simulation's layers (thesis 5.3.1).",
    (
        Param("input", "strs", ("*",), "Symbols of the faces to grid ('*' = every face)"),
        Param("cell_size", "float", 0.1, "Spacing of the world lattice that cuts the surface", min=0.001,
              unit="m"),
        Param("max_points", "int", 5_000_000, "Refuse grids estimated to have more points than this", min=1),
    ),
)


@register(GRID_SCHEMA)
def subdivide_grid(mesh: Mesh, params) -> GridModel:
    """Cut the faces of ``mesh`` whose symbol is in ``params.input`` by the world lattice of spacing
    ``params.cell_size`` and weld them into a :class:`GridModel`.

    Faces are cut along X, then Y, then Z, each by the families :func:`cut_families` gives it (thesis
    5.3.1 with Z up: Z cuts vertical faces only). Non-convex faces are split into convex pieces first.
    Points within ``WELD_REL * cell_size`` are one point (across facades too), and points of one face
    lying on another face's edge are inserted into it, so the grid mesh is conforming.
    ``GridModel.mesh`` keeps the cells (per-face symbol, facade and attrs of their source face, plus
    ``attrs["source_face"]``, the index of the source face in ``mesh``).

    Raises BudgetError when :func:`estimate_points` exceeds ``params.max_points`` (nothing is allocated),
    GeometryError when no face is selected, ParameterError for a non-positive cell size.
    """
    if hasattr(mesh, "mesh") and not isinstance(mesh, Mesh):  # a ProceduralModel: grid its facade mesh
        mesh = mesh.mesh
    cell = float(params.cell_size)
    if not np.isfinite(cell) or cell <= 0:
        raise ParameterError(f"subdivide_grid: cell_size = {params.cell_size!r}: expected a positive length")
    sel = mesh.select(params.input)
    if not sel.any():
        raise GeometryError(f"subdivide_grid: input {list(params.input)!r} selects no face "
                            f"(symbols: {', '.join(s for s in mesh.symbols if s) or 'none'})")
    src = mesh.copy()
    src.attrs["source_face"] = np.arange(mesh.n_faces, dtype=np.int64)
    src = src.subset(sel)
    src = src.subset(src.areas() > (1e-9 * cell) ** 2)
    if src.n_faces == 0:
        raise GeometryError(f"subdivide_grid: the faces selected by {list(params.input)!r} have no area")
    est = estimate_points(src, cell)
    if est > params.max_points:
        fit = fitting_cell_size(src, int(params.max_points))
        raise BudgetError(f"subdivide_grid: about {est:,} grid points at cell_size {cell:g} m exceed max_points "
                          f"{int(params.max_points):,}; a cell_size of {fit:g} m or more would fit "
                          f"(about {estimate_points(src, fit):,} points)")
    tol = cell * WELD_REL
    m = _lattice_cells(weld_mesh(_convex_faces(weld_mesh(src, tol)), tol), cell)
    m, edges = _repair_t_junctions(weld_mesh(m, tol), tol, cell)
    return _grid_model(GridModel, m, edges, cell)
