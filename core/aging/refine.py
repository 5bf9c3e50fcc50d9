"""Resolution for aging: cut selected faces of the working mesh by a world lattice before aging them.

The thesis notes that walls "require subdividing to add enough resolution first" for deepening; the
same holds for peeling, whose unit is a face. Faces are cut by the planes ``x = k r``, ``y = k r`` and
(vertical faces only) ``z = k r`` — the families the grid uses — with the project's one cutting
primitive, so neighbouring faces get identical cut points and weld again. Concave faces are left whole.
The pieces replace their face in the working mesh (the face is marked dead, not fallen); each piece
gets a stable ``uid`` from its parent's and its rank, so debris stays put from frame to frame.
"""

from __future__ import annotations

import numpy as np

from ..geom.csr import next_in_row, row_gather
from ..grid import cut_families, cut_lattice_axis
from ..mesh import Mesh
from .context import AgingContext

_RANK_BITS = 20


def _concave(mesh: Mesh, faces: np.ndarray) -> np.ndarray:
    """(S,) bool faces with a reflex corner (seen against their normal)."""
    corner, offsets = row_gather(mesh.face_offsets, faces)
    p = mesh.points[mesh.face_points[corner]]
    nxt = next_in_row(offsets)
    q, r = p[nxt], p[nxt[nxt]]
    sizes = np.diff(offsets)
    n = np.add.reduceat(np.cross(p, q), offsets[:-1], axis=0)
    turn = np.einsum("ij,ij->i", np.cross(q - p, r - q), np.repeat(n, sizes, axis=0))
    scale = np.repeat(np.linalg.norm(n, axis=1), sizes) + 1e-30
    return np.logical_or.reduceat(turn < -1e-9 * scale, offsets[:-1]) & (sizes > 3)


def refine(ctx: AgingContext, faces: np.ndarray, resolution: float, node_index: int) -> np.ndarray:
    """Replace the convex faces among ``faces`` (int indices of the working mesh) by their lattice pieces
    of side ``resolution`` (m); returns the face indices to age in their place (pieces and uncut faces).

    The pieces are a function of the faces' corners and ids: they are kept in the plan and reused while
    those are the same (every frame, unless an earlier node changed the faces)."""
    faces = np.asarray(faces, np.int64)
    if resolution <= 0 or len(faces) == 0:
        return faces
    m = ctx.mesh
    corner, offsets = row_gather(m.face_offsets, faces)
    pos = m.points[m.face_points[corner]]
    uid = m.attrs["uid"][faces]
    cut = ctx.plan.memo((node_index, "refine"), (faces, offsets, pos, uid, float(resolution)),
                        lambda: _pieces(ctx, faces, resolution, node_index))
    if cut is None:
        return faces
    convex, points, sizes, face_points, parent, piece_uid, grid = cut
    base = m.n_points
    n_before = m.n_faces
    ctx.append_faces(points, sizes, face_points + base, parent, m.attrs["layer"][parent], grid)
    m.attrs["uid"][n_before:] = piece_uid
    ctx.alive[convex] = False
    cut_now = np.zeros(m.n_faces, bool)
    cut_now[convex] = True
    keep_whole = faces[~cut_now[faces]]  # faces is sorted and unique (a selection), so is this
    return np.concatenate([keep_whole, np.arange(n_before, m.n_faces, dtype=np.int64)])


def _pieces(ctx: AgingContext, faces: np.ndarray, resolution: float, node_index: int) -> tuple | None:
    """``(convex faces, piece points, sizes, face points (into the piece points), parent, uid, grid points)``
    of the lattice pieces of ``faces``, or None when no face is convex."""
    m = ctx.mesh
    convex = faces[~_concave(m, faces)]
    if len(convex) == 0:
        return None
    mask = np.zeros(m.n_faces, bool)
    mask[convex] = True
    work = m.subset(mask)
    work.attrs = {"_parent": convex.copy()}
    fam = cut_families(work.normals())
    work.attrs["_fam"] = (fam * np.array([1, 2, 4])).sum(axis=1)
    for axis in range(3):
        work = cut_lattice_axis(work, (work.attrs["_fam"] & (1 << axis)) > 0, axis, resolution)
    work = _reorder(work, np.argsort(work.attrs["_parent"], kind="stable")).compact()
    parent = work.attrs["_parent"]
    first = np.searchsorted(parent, parent, side="left")
    rank = np.arange(len(parent), dtype=np.int64) - first
    uid = ((np.int64(node_index) + 1) << np.int64(44)) + (m.attrs["uid"][parent] << np.int64(_RANK_BITS)) + rank
    return (convex, work.points, work.face_sizes(), work.face_points, parent, uid, ctx.grid_index(work.points))


def _reorder(mesh: Mesh, order: np.ndarray) -> Mesh:
    corner, offsets = row_gather(mesh.face_offsets, order)
    return Mesh(mesh.points, offsets, mesh.face_points[corner], mesh.symbol[order], list(mesh.symbols),
                mesh.facade[order], {k: v[order] for k, v in mesh.attrs.items()})
