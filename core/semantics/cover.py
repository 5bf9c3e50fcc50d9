"""What share of each grid point's cell a model face, or a disc, covers.

A grid point stands for a piece of surface: a share of every grid face around it (:mod:`core.simulation.surface`
splits each face's area evenly among its corners). That piece is made of *quarters*, one per corner of the
grid mesh: the polygon of the corner, the midpoints of its two edges and the face's centre. Weighing what a
face covers by the area of the quarters it overlaps, rather than by whether the point itself lies in it,
makes a strip narrower than a cell count by its width at any phase of the lattice; the quarters only cover
the surface itself, so a point on the surface's boundary (an eave, a free wall top) is fully covered by the
face it lies on.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from ..geom.csr import owners
from ..geom.spatial import BoxHash, hash_cell
from ..grid import GridModel

_MAX_PAIRS = 1 << 15  # face × quarter candidate pairs handled at once (each holds 4 corners in the face frame): a few
# MB of temporaries, which the allocator reuses from chunk to chunk (larger chunks were fresh memory each time)
SBOX_REL = 1e-3
"""Tolerance of the sbox test, relative to cell_size (grid points lie on their faces up to rounding)."""
_CACHE: dict[int, tuple] = {}  # id(grid) -> (weak reference to the grid, its Quarters): the last grid only
CELLS_PER_LOOKUP = 16
"""Quarters per hash cell the face boxes' lookups are sized for: a face box is flat and mostly empty, and a cell
looked up costs about as much as testing a dozen candidates, so face_cover's hash cells are larger than one per
quarter."""
PARALLEL = 0.7
"""|cos| between a grid face's normal and a model face's above which the grid face is measured by its area
projected on the model face (below it, a quarter counts by its centre)."""


@dataclass
class Quarters:
    """The quarters of a grid mesh (module docstring), one per corner, kept as indices (their corners are gathered
    in chunks, :meth:`verts_of`: a (Q, 4, 3) array of every quarter was ~90 MB of fresh memory at 2×10⁵ points).

    point : (Q,) int64 grid point of each quarter (its corner); area : (Q,) float64 its share of the face's area
    (``face area / corners``); after, before : (Q,) int64 the grid mesh points of the next and previous corner of
    its face; face : (Q,) int64 its grid face; points : (P, 3) float64 the grid mesh's points; face_centre,
    face_normal : (F, 3) float64 per grid face; total : (N,) float64 the quarters' area per point (the point's own
    area, as :func:`core.simulation.surface.point_areas` has it); centre : (Q, 3) float64 the mean of each
    quarter's corners; extent : (3,) float64 the largest distance of a corner from its quarter's centre along
    each axis.
    """

    point: np.ndarray
    area: np.ndarray
    after: np.ndarray
    before: np.ndarray
    face: np.ndarray
    points: np.ndarray
    face_centre: np.ndarray
    face_normal: np.ndarray
    total: np.ndarray
    centre: np.ndarray
    extent: np.ndarray

    def verts_of(self, k: np.ndarray) -> np.ndarray:
        """(K, 4, 3) float64 corners of quarters ``k`` (K,) int: the point, its edge's midpoint towards the next
        corner, the face's centre, the midpoint towards the previous corner."""
        p = self.points[self.point[k]]
        return np.stack([p, 0.5 * (p + self.points[self.after[k]]), self.face_centre[self.face[k]],
                         0.5 * (p + self.points[self.before[k]])], axis=1)

    @property
    def verts(self) -> np.ndarray:
        """(Q, 4, 3) float64 corners of every quarter (:meth:`verts_of`; for small grids and checks)."""
        return self.verts_of(np.arange(len(self.point)))

    @property
    def normal(self) -> np.ndarray:
        """(Q, 3) float64 unit normal of each quarter's face."""
        return self.face_normal[self.face]


def quarters(grid: GridModel) -> Quarters:
    """The :class:`Quarters` of ``grid.mesh`` (computed once per grid: the last few are kept)."""
    hit = _CACHE.get(id(grid))
    if hit is not None and hit[0]() is grid:
        return hit[1]
    mesh = grid.mesh
    fp = mesh.face_points.astype(np.int64)
    sizes = mesh.face_sizes()
    face = owners(sizes)
    nxt = mesh.next_corner()
    prv = np.empty_like(nxt)
    prv[nxt] = np.arange(len(nxt))
    pts = np.asarray(mesh.points, np.float64)
    centre = np.zeros((mesh.n_faces, 3))
    for k in range(3):
        centre[:, k] = np.bincount(face, weights=pts[fp, k], minlength=mesh.n_faces)
    centre /= np.maximum(sizes, 1)[:, None]
    area = (mesh.areas() / np.maximum(sizes, 1))[face]
    keep = np.flatnonzero((fp < grid.n) & (area > 0))
    total = np.bincount(fp[keep], weights=area[keep], minlength=grid.n)[:grid.n]
    q = Quarters(fp[keep], area[keep], fp[nxt[keep]], fp[prv[keep]], face[keep], pts, centre, mesh.normals(),
                 total, np.zeros((len(keep), 3)), np.zeros(3))
    for a in range(0, len(keep), _MAX_PAIRS):  # centres and extent in chunks (no (Q, 4, 3) array)
        k = np.arange(a, min(a + _MAX_PAIRS, len(keep)))
        v = q.verts_of(k)
        mid = v.mean(axis=1)
        q.centre[k] = mid
        np.maximum(q.extent, np.abs(v - mid[:, None, :]).max(axis=(0, 1)), out=q.extent)
    _CACHE.clear()  # one grid's quarters at a time (~65 bytes a quarter, four quarters a grid point)
    _CACHE[id(grid)] = (weakref.ref(grid), q)
    return q


def forget(grid: GridModel | None = None) -> None:
    """Drop the kept quarters of ``grid`` (of any grid when None): they are needed while frame 0 is made."""
    if grid is None:
        _CACHE.clear()
        return
    hit = _CACHE.get(id(grid))
    if hit is not None and hit[0]() is grid:
        del _CACHE[id(grid)]


def face_cover(grid: GridModel, origin: np.ndarray, axes: np.ndarray, bounds: np.ndarray, reach: float,
               off_plane: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The share of each grid point's cell that some face's rectangle covers, and that its grown box reaches.

    origin (S, 3), axes (S, 3, 3), bounds (S, 2, 2) float64: the faces' frames and rectangles
    (:func:`core.semantics.nodes.face_boxes`); ``reach``: metres the box grows around the rectangle in its
    plane, ``off_plane`` (default ``reach``) off it. A quarter in a face's plane (within ``SBOX_REL ·
    cell_size``) is covered by the share of its extent in the face frame that overlaps the rectangle. The
    grown box reaches a parallel quarter within ``off_plane`` of the plane by the same overlap with the grown
    rectangle, any other quarter (a reveal, the next wall) by the share of its extent inside the box, on each
    of the three axes. Overlapping faces count once (shares are clipped at 1).

    Returns ``(points (K,) int64 sorted, share (K,) float64, reached (K,) float64)`` for the points some grown
    box touches, ``0 <= share <= reached <= 1``.
    """
    q = quarters(grid)
    if len(origin) == 0 or len(q.point) == 0:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    c = float(reach)
    off = float(c if off_plane is None else off_plane)
    tol = SBOX_REL * float(grid.cell_size)
    gx = bounds[:, 0] + np.array([-c, c])
    gy = bounds[:, 1] + np.array([-c, c])
    sel = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    gn = np.array([-c, c])[sel[:, 2]][None, :, None]
    corners = (origin[:, None, :] + gx[:, sel[:, 0], None] * axes[:, None, 0]
               + gy[:, sel[:, 1], None] * axes[:, None, 1] + gn * axes[:, None, 2])
    lo, hi = corners.min(axis=1) - q.extent - tol, corners.max(axis=1) + q.extent + tol
    centre = q.centre
    share = np.zeros(len(q.point))
    reached = np.zeros(len(q.point))
    hq = _centre_hash(q, hash_cell(lo, hi, len(centre) // CELLS_PER_LOOKUP, max(c, float(grid.cell_size))))
    r = float(np.linalg.norm(q.extent)) + 2.0 * tol  # a quarter's corners lie within r of its centre
    wholes: list[np.ndarray] = []
    for f, k in hq.pairs(lo, hi, _MAX_PAIRS):
        # the box test above is on world axes (a sloped or turned face's box holds much else): keep the pairs whose
        # quarter can reach the grown rectangle in the face's own frame (every other pair gives 0 and 0)
        cl = np.einsum("pij,pj->pi", axes[f], centre[k] - origin[f])
        b = bounds[f]
        near = ((cl[:, 0] + r >= b[:, 0, 0] - c) & (cl[:, 0] - r <= b[:, 0, 1] + c)
                & (cl[:, 1] + r >= b[:, 1, 0] - c) & (cl[:, 1] - r <= b[:, 1, 1] + c)
                & (np.abs(cl[:, 2]) - r <= max(c, off)))
        f, k, cl = f[near], k[near], cl[near]
        cos = np.abs(np.einsum("pj,pj->p", q.face_normal[q.face[k]], axes[f][:, 2]))
        # a quarter lying in the face's plane well inside its rectangle is covered and reached whole (the measure
        # below gives exactly 1 and 1 there): most pairs, taken without their corners. Its corners lie within
        # r of its centre, off the plane by at most r times the sine between the two normals
        b = bounds[f]
        whole = ((cos > PARALLEL) & (np.abs(cl[:, 2]) + r * np.sqrt(np.maximum(1.0 - cos * cos, 0.0)) <= 0.5 * tol)
                 & (cl[:, 0] - r >= b[:, 0, 0]) & (cl[:, 0] + r <= b[:, 0, 1])
                 & (cl[:, 1] - r >= b[:, 1, 0]) & (cl[:, 1] + r <= b[:, 1, 1]))
        wholes.append(k[whole])
        part = ~whole
        f, k, cos = f[part], k[part], cos[part]
        d = np.einsum("pij,pvj->pvi", axes[f], q.verts_of(k) - origin[f][:, None, :])  # (P, 4, 3) in the face frame
        s, g = _pair_cover(d, bounds[f], cos > PARALLEL, c, off, tol)
        share += np.bincount(k, weights=s, minlength=len(share))
        _max_into(reached, k, g)
    # shares are not negative: a quarter some face covers whole ends at 1 whatever else is added, in any order
    whole = np.concatenate(wholes) if wholes else np.zeros(0, np.int64)
    share[whole] = 1.0
    reached[whole] = 1.0
    np.minimum(share, 1.0, out=share)
    np.maximum(reached, share, out=reached)
    return per_point(grid, q, share, reached)


def _centre_hash(q: Quarters, h: float) -> BoxHash:
    """The BoxHash of the quarters' centres for cell ``h``, kept with the quarters (materials ask for the same)."""
    kept = q.__dict__.setdefault("_hashes", {})
    if h not in kept:
        kept.clear()
        kept[h] = BoxHash(q.centre, h)
    return kept[h]


def _max_into(out: np.ndarray, index: np.ndarray, value: np.ndarray) -> None:
    """``out[index] = max(out[index], value)`` for repeated ``index`` (K,) int64: one sort and a segment maximum
    (``np.maximum.at`` is slow on numpy 1.x)."""
    if len(index) == 0:
        return
    order = np.argsort(index, kind="stable")
    idx = index[order]
    start = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
    top = np.maximum.reduceat(value[order], start)
    out[idx[start]] = np.maximum(out[idx[start]], top)


def _span_share(a0: np.ndarray, a1: np.ndarray, lo: np.ndarray | float, hi: np.ndarray | float, tol: float
                ) -> np.ndarray:
    """(P,) share of each interval ``[a0, a1]`` inside ``[lo, hi]`` (an interval of no length: 1 inside, else 0)."""
    ext = a1 - a0
    span = np.minimum(a1, hi + tol) - np.maximum(a0, lo - tol)
    return np.where(ext > tol, np.clip(span / np.maximum(ext, tol), 0.0, 1.0),
                    ((a0 >= lo - tol) & (a1 <= hi + tol)).astype(np.float64))


def _pair_cover(d: np.ndarray, b: np.ndarray, par: np.ndarray, c: float, off: float, tol: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """``(share, reached)`` (P,) of quarter × face pairs: ``d`` (P, 4, 3) the quarter's corners in the face
    frame, ``b`` (P, 2, 2) the face rectangle, ``par`` (P,) bool the quarter's face parallel to it."""
    lo = np.minimum(np.minimum(d[:, 0], d[:, 1]), np.minimum(d[:, 2], d[:, 3]))  # (P, 3): four corners
    hi = np.maximum(np.maximum(d[:, 0], d[:, 1]), np.maximum(d[:, 2], d[:, 3]))
    flat = np.maximum((hi[:, 0] - lo[:, 0]) * (hi[:, 1] - lo[:, 1]), 1e-300)

    def overlap(grow: float) -> np.ndarray:  # area share of the quarter's extent inside the grown rectangle
        ou = np.minimum(hi[:, 0], b[:, 0, 1] + grow) - np.maximum(lo[:, 0], b[:, 0, 0] - grow)
        ov = np.minimum(hi[:, 1], b[:, 1, 1] + grow) - np.maximum(lo[:, 1], b[:, 1, 0] - grow)
        return np.clip(np.maximum(ou, 0.0) * np.maximum(ov, 0.0) / flat, 0.0, 1.0)

    in_plane = par & (np.maximum(-lo[:, 2], hi[:, 2]) <= tol)  # the largest |distance| off the plane
    share = np.where(in_plane, overlap(0.0), 0.0)
    near = np.abs(d[:, :, 2].mean(axis=1)) <= off + tol
    across = (_span_share(lo[:, 0], hi[:, 0], b[:, 0, 0] - c, b[:, 0, 1] + c, tol)
              * _span_share(lo[:, 1], hi[:, 1], b[:, 1, 0] - c, b[:, 1, 1] + c, tol)
              * _span_share(lo[:, 2], hi[:, 2], -off, off, tol))
    return share, np.where(par, np.where(near, overlap(c), 0.0), across)


def per_point(grid: GridModel, q: Quarters, *shares: np.ndarray) -> tuple[np.ndarray, ...]:
    """``(points (K,) int64, share (K,) float64 …)``: quarter shares (Q,) averaged over each point's cell by
    area, for the points with some share above 0."""
    total = np.where(q.total > 0, q.total, 1.0)
    out = [np.bincount(q.point, weights=s * q.area, minlength=grid.n)[:grid.n] / total for s in shares]
    any_ = np.zeros(grid.n, bool)
    for o in out:
        any_ |= o > 1e-12
    pts = np.flatnonzero(any_)
    return (pts, *[np.minimum(o[pts], 1.0) for o in out])


SAMPLES = 4
"""Least samples along each side of a quarter when a disc's share of it is measured (more for discs smaller
than a quarter: at least four samples across the disc's radius)."""
MAX_SAMPLES = 32


def disc_share(grid: GridModel, centres: np.ndarray, radius: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The share of each grid point's cell that lies within ``radius`` of one of ``centres`` (K, 3).

    Each quarter near a centre is sampled on an ``n × n`` bilinear pattern (``n`` from :data:`SAMPLES` up to
    :data:`MAX_SAMPLES`, so that samples lie at most a quarter of the smallest radius apart); ``radius`` is
    one float or (K,) floats; overlapping discs give a quarter the larger of their shares. Returns
    ``(points (M,) int64 sorted, share (M,) float64 in (0, 1])``.
    """
    centres = np.asarray(centres, np.float64).reshape(-1, 3)
    r = np.broadcast_to(np.asarray(radius, np.float64), (len(centres),))
    q = quarters(grid)
    if len(centres) == 0 or len(q.point) == 0:
        return np.zeros(0, np.int64), np.zeros(0)
    lo, hi = centres - r[:, None] - q.extent, centres + r[:, None] + q.extent
    side = 2.0 * float(q.extent.max())
    n = int(np.clip(np.ceil(4.0 * side / max(float(r.min()), 1e-9)), SAMPLES, MAX_SAMPLES))
    t = (np.arange(n) + 0.5) / n
    a, b = np.meshgrid(t, t, indexing="ij")
    a, b = a.ravel(), b.ravel()
    wts = np.stack([(1 - a) * (1 - b), a * (1 - b), a * b, (1 - a) * b], axis=1)  # (n², 4) bilinear weights
    inside = np.zeros(len(q.point))
    hq = BoxHash(q.centre, hash_cell(lo, hi, len(q.point), float(max(r.max(), grid.cell_size))))
    for s, k in hq.pairs(lo, hi, max(_MAX_PAIRS // (n * n), 64)):
        pts = np.einsum("mv,pvj->pmj", wts, q.verts_of(k))  # (P, n², 3) samples of each quarter
        diff = pts - centres[s][:, None, :]
        hit = np.einsum("pmj,pmj->pm", diff, diff) <= (r[s] ** 2)[:, None]
        _max_into(inside, k, hit.mean(axis=1))
    return per_point(grid, q, inside)
