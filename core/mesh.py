"""The core polygon mesh: float64 points, CSR faces, per-face symbol, facade id and attributes.

Everything here is vectorized over faces or corners; the only Python loops run over distinct face
sizes or over concave faces (rare, triangulated by ear clipping).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .geom import polygon
from .geom.csr import next_in_row, owners
from .geom.select import symbol_mask
from .geom.triangulate import concave_faces, triangulate
from .geom.weld import weld_rounded

UP = np.array([0.0, 0.0, 1.0])


@dataclass
class Mesh:
    """A polygon mesh.

    Attributes
    ----------
    points : (P, 3) float64
    face_offsets : (F + 1,) int64, CSR row pointer into ``face_points``
    face_points : (C,) int64, corner → point index, counter-clockwise seen from outside
    symbol : (F,) int32, index into ``symbols``
    symbols : list[str], the symbol table
    facade : (F,) int64, facade id (unique per facade after a component split; -1 unassigned)
    attrs : dict name → (F,) array, extra per-face data (``part``, ``floor`` …)
    """

    points: np.ndarray
    face_offsets: np.ndarray
    face_points: np.ndarray
    symbol: np.ndarray
    symbols: list[str]
    facade: np.ndarray
    attrs: dict[str, np.ndarray] = field(default_factory=dict)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_faces(cls, points: np.ndarray, faces: Sequence[Sequence[int]], symbol: str = "",
                   facade: int = -1) -> Mesh:
        """Build from a point array (P, 3) and a list of faces (lists of point indices)."""
        sizes = np.array([len(f) for f in faces], dtype=np.int64)
        offsets = np.zeros(len(faces) + 1, dtype=np.int64)
        np.cumsum(sizes, out=offsets[1:])
        fp = np.fromiter((i for f in faces for i in f), dtype=np.int64, count=int(offsets[-1]))
        n = len(faces)
        return cls(np.asarray(points, dtype=np.float64).reshape(-1, 3), offsets, fp,
                   np.zeros(n, np.int32), [symbol], np.full(n, facade, np.int64), {})

    @classmethod
    def empty(cls) -> Mesh:
        """A mesh with no points and no faces."""
        return cls(np.zeros((0, 3)), np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int32),
                   [""], np.zeros(0, np.int64), {})

    def copy(self) -> Mesh:
        """A deep copy."""
        return Mesh(self.points.copy(), self.face_offsets.copy(), self.face_points.copy(), self.symbol.copy(),
                    list(self.symbols), self.facade.copy(), {k: v.copy() for k, v in self.attrs.items()})

    # ------------------------------------------------------------------ sizes
    @property
    def n_faces(self) -> int:
        """Number of faces F."""
        return len(self.face_offsets) - 1

    @property
    def n_points(self) -> int:
        """Number of points P."""
        return len(self.points)

    def face_sizes(self) -> np.ndarray:
        """(F,) int64 corner count of each face."""
        return np.diff(self.face_offsets)

    def corner_face(self) -> np.ndarray:
        """(C,) int64 face index of each corner."""
        return owners(self.face_sizes())

    def next_corner(self) -> np.ndarray:
        """(C,) int64 index of the next corner of the same face (cyclic)."""
        return next_in_row(self.face_offsets)

    # ------------------------------------------------------------------ symbols
    def symbol_id(self, name: str, create: bool = True) -> int:
        """Index of ``name`` in the symbol table, added when missing and ``create``; -1 otherwise."""
        try:
            return self.symbols.index(name)
        except ValueError:
            if not create:
                return -1
            self.symbols.append(name)
            return len(self.symbols) - 1

    def select(self, names: str | Iterable[str]) -> np.ndarray:
        """(F,) bool mask of faces whose symbol is one of ``names`` ("*" selects every face)."""
        return symbol_mask(self.symbol, self.symbols, names)

    def face_symbols(self) -> np.ndarray:
        """(F,) object array of symbol names."""
        return np.array(self.symbols, dtype=object)[self.symbol]

    def symbol_counts(self) -> dict[str, int]:
        """Faces per symbol name (symbols with no face left out)."""
        counts = np.bincount(self.symbol, minlength=len(self.symbols))
        return {s: int(c) for s, c in zip(self.symbols, counts) if c}

    # ------------------------------------------------------------------ geometry
    def vector_areas(self) -> np.ndarray:
        """(F, 3) float64 Newell vector areas ×2 (direction = normal, length = twice the area)."""
        return polygon.vector_areas(self.points, self.face_points, self.face_offsets)

    def normals(self) -> np.ndarray:
        """(F, 3) float64 unit normals by Newell's method (zero for degenerate faces)."""
        return polygon.unit(self.vector_areas())

    def areas(self) -> np.ndarray:
        """(F,) float64 polygon areas (planar faces; Newell's vector area)."""
        return 0.5 * polygon.lengths(self.vector_areas())

    def centroids(self) -> np.ndarray:
        """(F, 3) float64 area centroids (vertex mean for degenerate faces)."""
        if self.n_faces == 0:
            return np.zeros((0, 3))
        sizes = self.face_sizes()
        p = self.points[self.face_points]
        mean = np.add.reduceat(p, self.face_offsets[:-1], axis=0) / sizes[:, None]
        # fan triangles around the vertex mean: robust for convex and star-shaped faces
        q = self.points[self.face_points[self.next_corner()]]
        m = np.repeat(mean, sizes, axis=0)
        nrm = np.repeat(self.normals(), sizes, axis=0)
        w = 0.5 * np.einsum("ij,ij->i", np.cross(p - m, q - m), nrm)
        c = (m + p + q) / 3.0
        wsum = np.add.reduceat(w, self.face_offsets[:-1])
        csum = np.add.reduceat(c * w[:, None], self.face_offsets[:-1], axis=0)
        ok = np.abs(wsum) > 1e-15
        out = mean.copy()
        out[ok] = csum[ok] / wsum[ok, None]
        return out

    def frames(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-face facade frame: ``(x, y, n)`` each (F, 3) float64 unit vectors.

        ``n`` is the outward normal; ``x`` runs horizontally along the face (``up × n``, so that
        looking at the face from outside x points right); ``y = n × x`` runs up the slope. Horizontal
        faces use world X as ``x`` (world −X for downward faces, keeping the frame right-handed).
        """
        n = self.normals()
        x = np.cross(UP, n)
        ln = np.linalg.norm(x, axis=1)
        flat = ln < 1e-9
        x[~flat] /= ln[~flat, None]
        x[flat] = np.where((n[flat, 2] >= 0)[:, None], [1.0, 0.0, 0.0], [-1.0, 0.0, 0.0])
        y = np.cross(n, x)
        return x, y, n

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds ``(lo, hi)``, each (3,) float64, over the points used by faces."""
        if len(self.face_points) == 0:
            return np.zeros(3), np.zeros(3)
        used = self.points[np.unique(self.face_points)]
        return used.min(axis=0), used.max(axis=0)

    # ------------------------------------------------------------------ topology
    def triangulate(self) -> tuple[np.ndarray, np.ndarray]:
        """Triangles ``(tris (T, 3) int64 point indices, tri_face (T,) int64 source face)``, grouped by face.

        ``n - 2`` per face of ``n`` corners, oriented like the face; never raises
        (:func:`core.geom.triangulate.triangulate`: convex faces fanned vectorized, the others ear-clipped).
        """
        return triangulate(self.points, self.face_offsets, self.face_points)

    def _concave_faces(self) -> np.ndarray:
        """(F,) bool: faces with a reflex corner (turn against the face normal); triangles never are."""
        return concave_faces(self.points, self.face_offsets, self.face_points)

    def edges(self) -> np.ndarray:
        """(E, 2) int64 unique undirected edges (sorted pairs) over all faces."""
        a = self.face_points
        b = self.face_points[self.next_corner()]
        e = np.sort(np.stack([a, b], axis=1), axis=1)
        e = e[e[:, 0] != e[:, 1]]
        return np.unique(e, axis=0) if len(e) else e.reshape(0, 2)

    def weld(self, tol: float = 1e-6) -> Mesh:
        """Merge points with equal rounded keys ``round(p / tol)`` (:func:`core.geom.weld.weld_rounded`), drop
        repeated corners and faces left with fewer than three corners. Returns a new mesh; face order is kept."""
        if self.n_points == 0:
            return self.copy()
        first, inverse = weld_rounded(self.points, tol)
        fp = inverse[self.face_points]
        out = Mesh(self.points[first], self.face_offsets, fp, self.symbol, list(self.symbols), self.facade,
                   dict(self.attrs))
        return out.drop_repeated_corners()

    def drop_repeated_corners(self) -> Mesh:
        """Remove corners equal to the next corner of the same face and faces left with < 3 corners."""
        fp = self.face_points
        nxt = self.next_corner()
        keep = fp != fp[nxt]
        face = self.corner_face()
        counts = np.bincount(face[keep], minlength=self.n_faces)
        good = counts >= 3
        keep &= good[face]
        offsets = np.zeros(int(good.sum()) + 1, dtype=np.int64)
        np.cumsum(counts[good], out=offsets[1:])
        out = Mesh(self.points, offsets, fp[keep], self.symbol[good], list(self.symbols), self.facade[good],
                   {k: v[good] for k, v in self.attrs.items()})
        return out.compact()

    def compact(self) -> Mesh:
        """Drop points no face uses (indices renumbered in order)."""
        used = np.zeros(self.n_points, dtype=bool)
        used[self.face_points] = True
        if used.all():
            return self
        remap = np.cumsum(used) - 1
        return Mesh(self.points[used], self.face_offsets, remap[self.face_points], self.symbol, list(self.symbols),
                    self.facade, dict(self.attrs))

    def subset(self, mask: np.ndarray) -> Mesh:
        """The faces where ``mask`` (F,) bool is true, with unused points removed."""
        mask = np.asarray(mask, dtype=bool)
        sizes = self.face_sizes()[mask]
        offsets = np.zeros(len(sizes) + 1, dtype=np.int64)
        np.cumsum(sizes, out=offsets[1:])
        fp = self.face_points[np.repeat(mask, self.face_sizes())]
        out = Mesh(self.points, offsets, fp, self.symbol[mask], list(self.symbols), self.facade[mask],
                   {k: v[mask] for k, v in self.attrs.items()})
        return out.compact()

    def flipped(self, mask: np.ndarray | None = None) -> Mesh:
        """A copy with the winding (and so the normal) of the faces in ``mask`` reversed (all when None)."""
        out = self.copy()
        sel = np.ones(self.n_faces, bool) if mask is None else np.asarray(mask, bool)
        for_face = np.repeat(sel, self.face_sizes())
        starts = np.repeat(self.face_offsets[:-1], self.face_sizes())
        ends = np.repeat(self.face_offsets[1:], self.face_sizes())
        c = np.arange(len(self.face_points))
        # keep the first corner, reverse the rest: corner k -> start + (size - k) % size
        k = c - starts
        size = ends - starts
        rev = starts + (size - k) % size
        out.face_points = np.where(for_face, self.face_points[rev], self.face_points)
        return out




def merge(meshes: Sequence[Mesh]) -> Mesh:
    """Concatenate meshes into one; symbol tables are unified by name, attributes missing on some
    meshes are filled with zeros (-1 for integer ids)."""
    meshes = [m for m in meshes if m is not None]
    if not meshes:
        return Mesh.empty()
    symbols: list[str] = []
    for m in meshes:
        for s in m.symbols:
            if s not in symbols:
                symbols.append(s)
    table = {s: i for i, s in enumerate(symbols)}
    pts, fp, offs, sym, fac = [], [], [np.zeros(1, np.int64)], [], []
    base_p = 0
    base_c = 0
    keys: dict[str, np.dtype] = {}
    for m in meshes:
        for k, v in m.attrs.items():
            keys.setdefault(k, v.dtype)
    attrs: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    for m in meshes:
        pts.append(m.points)
        fp.append(m.face_points + base_p)
        offs.append(m.face_offsets[1:] + base_c)
        remap = np.array([table[s] for s in m.symbols], dtype=np.int32)
        sym.append(remap[m.symbol] if m.n_faces else np.zeros(0, np.int32))
        fac.append(m.facade)
        for k, dt in keys.items():
            if k in m.attrs:
                attrs[k].append(m.attrs[k].astype(dt, copy=False))
            else:
                fill = -1 if np.issubdtype(dt, np.integer) else 0
                attrs[k].append(np.full(m.n_faces, fill, dtype=dt))
        base_p += m.n_points
        base_c += len(m.face_points)
    return Mesh(np.concatenate(pts), np.concatenate(offs), np.concatenate(fp), np.concatenate(sym), symbols,
                np.concatenate(fac), {k: np.concatenate(v) for k, v in attrs.items()})
