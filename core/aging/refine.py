"""Resolution for aging: cut selected faces of the working mesh by a world lattice before aging them.

The thesis notes that walls "require subdividing to add enough resolution first" for deepening; the
same holds for peeling, whose unit is a face. Faces are cut by the planes ``x = k r``, ``y = k r`` and
(vertical faces only) ``z = k r`` — the families the grid uses — with the project's one cutting
primitive, so neighbouring faces get identical cut points and weld again. Concave faces (an L-shaped
flat roof, a wall around a window) are first split into convex pieces by the grid's convex split.

A resolution of 0 means "automatic": the faces with an edge longer than :data:`AUTO_CELLS` grid cells
are cut at that size, the others stay whole, so no face of the aged surface is much larger than the
grid's cells and none can swing out as a rigid sheet.
The pieces replace their face in the working mesh (the face is marked dead, not fallen); each piece
gets a stable ``uid`` from its parent's and its rank, so debris stays put from frame to frame.
"""

from __future__ import annotations

import numpy as np

from ..geom.csr import next_in_row, row_gather, take_rows
from ..grid import cut_families, cut_lattice_axis, split_convex
from ..mesh import Mesh
from .context import AgingContext

_RANK_BITS = 20


AUTO_CELLS = 2.0
"""Side of the automatic refinement, in grid cells (resolution 0)."""


def effective_resolution(ctx: AgingContext, resolution: float) -> float:
    """``resolution`` (m), or :data:`AUTO_CELLS` × the grid's cell size when it is 0."""
    return float(resolution) if resolution > 0 else AUTO_CELLS * float(ctx.grid.cell_size)


def _longest_edges(mesh, faces: np.ndarray) -> np.ndarray:
    """(S,) float64 longest edge of each of ``faces``."""
    corner, offsets = row_gather(mesh.face_offsets, faces)
    p = mesh.points[mesh.face_points[corner]]
    edge = np.linalg.norm(p[next_in_row(offsets)] - p, axis=1)
    return np.maximum.reduceat(edge, offsets[:-1]) if len(edge) else np.zeros(len(faces))


def refine(ctx: AgingContext, faces: np.ndarray, resolution: float, node_index: int) -> np.ndarray:
    """Replace ``faces`` (int indices of the working mesh) by their lattice pieces of side ``resolution`` (m;
    0: automatic, only the faces longer than :data:`AUTO_CELLS` cells); returns the face indices to age in
    their place (faces kept whole first, then the pieces).

    The pieces are a function of the faces' corners and ids: they are kept in the plan and reused while
    those are the same (every frame, unless an earlier node changed the faces)."""
    faces = np.asarray(faces, np.int64)
    auto = resolution <= 0
    resolution = effective_resolution(ctx, resolution)
    if len(faces) == 0:
        return faces
    m = ctx.mesh
    whole = faces[_longest_edges(m, faces) <= resolution] if auto else faces[:0]
    faces = np.setdiff1d(faces, whole, assume_unique=True) if len(whole) else faces
    if len(faces) == 0:
        return whole
    corner, offsets = ctx.corners(faces, "refine corners")
    pos = take_rows(m.points, m.face_points[corner])
    uid = m.attrs["uid"][faces]
    cut = ctx.plan.memo((node_index, "refine"), (faces, offsets, pos, uid, float(resolution)),
                        lambda: _pieces(ctx, faces, resolution, node_index))
    if cut is None:
        return np.concatenate([whole, faces])
    cut_faces, points, sizes, face_points, parent, piece_uid, grid = cut
    base = m.n_points
    n_before = m.n_faces
    ctx.append_faces(points, sizes, face_points + base, parent, m.attrs["layer"][parent], grid,
                     key=(node_index, "refine faces"), attrs={"uid": piece_uid})
    ctx.alive[cut_faces] = False
    return np.concatenate([whole, np.arange(n_before, m.n_faces, dtype=np.int64)])


def _pieces(ctx: AgingContext, faces: np.ndarray, resolution: float, node_index: int) -> tuple | None:
    """``(faces, piece points, sizes, face points (into the piece points), parent, uid, grid points)`` of the
    lattice pieces of ``faces`` (each split into convex pieces first), or None when there is no face."""
    m = ctx.mesh
    if len(faces) == 0:
        return None
    mask = np.zeros(m.n_faces, bool)
    mask[faces] = True
    work = m.subset(mask)
    work.attrs = {"_parent": faces.copy()}
    work = split_convex(work)
    fam = cut_families(work.normals())
    work.attrs["_fam"] = (fam * np.array([1, 2, 4])).sum(axis=1)
    for axis in range(3):
        work = cut_lattice_axis(work, (work.attrs["_fam"] & (1 << axis)) > 0, axis, resolution)
    work = _reorder(work, np.argsort(work.attrs["_parent"], kind="stable")).compact()
    parent = work.attrs["_parent"]
    first = np.searchsorted(parent, parent, side="left")
    rank = np.arange(len(parent), dtype=np.int64) - first
    uid = ((np.int64(node_index) + 1) << np.int64(44)) + (m.attrs["uid"][parent] << np.int64(_RANK_BITS)) + rank
    return (faces, work.points, work.face_sizes(), work.face_points, parent, uid, ctx.grid_index(work.points))


def _reorder(mesh: Mesh, order: np.ndarray) -> Mesh:
    corner, offsets = row_gather(mesh.face_offsets, order)
    return Mesh(mesh.points, offsets, mesh.face_points[corner], mesh.symbol[order], list(mesh.symbols),
                mesh.facade[order], {k: v[order] for k, v in mesh.attrs.items()})
