"""Deepening (thesis 4.3, 5.3.2): points sink along −normal by composite × depth, destroyed quads open
holes, and the points left around a hole sink into it while they draw back from its edge.

The selected surface is welded by position, so neighbouring faces move together. Inserted instances
whose slot lies on the surface follow it: each slot corner's displacement is stored and the instance is
deformed bilinearly between them when realized; an instance whose slot face fell is not placed.

No point moves farther than ``depth`` from where it was (sinking and anti-aliasing together), so the aged
surface stays within ``depth`` of the original one whatever the size of its faces.

Anti-aliasing. Thesis 5.3.2: the points that are left "tend to move away from the hole", which rounds the
lattice steps of a hole's outline. A live point next to a hole moves by ``mean(p − h)`` over its destroyed
neighbours ``h``: away from them, back from the hole's edge. Only live points with at least one destroyed
neighbour move, and never the points on the selection's open rim (they would slide off the building's
edge). Each iteration applies ``strength × mean(p − h)`` to the current positions (Jacobi).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..budget import max_memory_param
from ..geom.csr import next_in_row, owners, take_rows
from ..geom.polygon import vector_areas
from ..schema import NodeSchema, Param, register
from .context import UNIT_CORNERS, AgingContext, weld_positions
from .refine import refine
from .select import select_faces, select_instances

SCHEMA = NodeSchema(
    "deepening", "aging", "Deepening",
    "Sink the surface by composite × depth along −normal, open holes where every point of a face is "
    "destroyed and lean the surface into the holes (thesis type A geometry: roofs, tiles).",
    (
        Param("input", "strs", ("roof", "tile"), "Symbols of the faces and of the inserted instances "
              "(symbol or asset name) to deepen; \"*\" selects everything"),
        Param("depth", "float", 0.1, "How far a fully destroyed point sinks", min=0.0, max=100.0, unit="m"),
        Param("hole_threshold", "float", 1.0, "Composite at which a point counts as destroyed; a face whose "
              "points are all destroyed is removed", min=0.0, max=1.0),
        Param("antialias_strength", "float", 0.5, "Fraction of the mean vector from the destroyed neighbours that "
              "a point next to a hole moves by (away from the hole), per iteration", min=0.0, max=1.0),
        Param("antialias_iterations", "int", 1, "Anti-aliasing passes (0 = none)", min=0, max=100),
        Param("resolution", "float", 0.0, "Cut the selected faces into cells of this size first, so large "
              "faces age in detail (0 = automatic: faces longer than two grid cells are cut at that size)",
              min=0.0, max=100.0, unit="m"),
        max_memory_param("resolutions whose aged model is"),
    ),
)


@dataclass
class _Surface:
    """The state-independent part of deepening a face set (kept in the plan).

    pts (U, 3) welded points, wid (C,) welded point of each corner, grid (U,) their grid points,
    normal (U, 3) area-weighted point normals, src/dst (2E,) the surface's edges in both directions,
    follow (K,) instances whose slot is among the faces, near (K, 4) the corner each of their unit
    corners follows, border (U,) bool the points on the selection's open rim (they sink, never slide).
    """

    pts: np.ndarray
    wid: np.ndarray
    grid: np.ndarray
    normal: np.ndarray
    src: np.ndarray
    dst: np.ndarray
    follow: np.ndarray
    near: np.ndarray
    border: np.ndarray


def _surface(ctx: AgingContext, faces: np.ndarray, offsets: np.ndarray, pos: np.ndarray) -> _Surface:
    pts, wid = weld_positions(pos)
    u = len(pts)
    grid = ctx.grid_index(pts)
    # point normals: area-weighted (Newell vector) mean of the adjacent selected faces
    nxt = wid[next_in_row(offsets)]
    vec_area = vector_areas(pts, wid, offsets)  # 2 × area × unit normal
    owner = owners(np.diff(offsets))
    acc = np.stack([np.bincount(wid, weights=vec_area[owner, k], minlength=u) for k in range(3)], axis=1)
    acc = acc.astype(np.float64, copy=False)
    ln = np.linalg.norm(acc, axis=1, keepdims=True)
    normal = np.divide(acc, ln, out=np.zeros_like(acc), where=ln > 0)
    e, uses = np.unique(np.sort(np.stack([wid, nxt], axis=1), axis=1), axis=0, return_counts=True)
    border = np.zeros(u, bool)  # points on an edge of one face only: the open rim of the selection
    border[e[(uses == 1) & (e[:, 0] != e[:, 1])].reshape(-1)] = True
    e = e[e[:, 0] != e[:, 1]]
    src = np.concatenate([e[:, 0], e[:, 1]])
    dst = np.concatenate([e[:, 1], e[:, 0]])
    ins = ctx.model.inserts
    follow = np.flatnonzero(np.isin(ins.slot, faces)) if ins.n else np.zeros(0, np.int64)
    near = _slot_corners(ctx, follow, faces, offsets, pos)
    return _Surface(pts, wid, grid, normal, src, dst, follow, near, border)


@register(SCHEMA)
def deepening(ctx: AgingContext, params) -> None:
    """Apply deepening to the faces and instances selected by ``params.input`` (in place on ``ctx``)."""
    m = ctx.mesh
    ins = ctx.model.inserts
    inst_sel = select_instances(ins, m.symbols, params.input) & ctx.kept
    slot = m.attrs["slot"].astype(bool)
    sel = select_faces(m, params.input) & ctx.alive
    plain = np.flatnonzero(sel & ~slot)
    slots_sel = sel & slot
    slots = ctx.slot_faces(np.flatnonzero(inst_sel))
    slots_sel[slots[slots >= 0]] = True
    slots_sel &= ctx.alive
    faces = np.concatenate([refine(ctx, plain, params.resolution, ctx.node_index), np.flatnonzero(slots_sel)])
    m = ctx.mesh
    stats = {"faces": int(len(faces)), "removed": 0, "instances_removed": 0}
    ctx.stats.setdefault("nodes", []).append({"type": "deepening", **stats})
    if len(faces) == 0:
        return
    corner, offsets = ctx.corners(faces)
    pos = take_rows(m.points, m.face_points[corner])
    s = ctx.plan.memo((ctx.node_index, "deepening"), (faces, offsets, pos),
                      lambda: _surface(ctx, faces, offsets, pos))
    u = len(s.pts)
    comp = ctx.composite_of(s.grid, s.pts)
    moved = s.pts - s.normal * (comp * params.depth)[:, None]
    destroyed = comp >= params.hole_threshold
    # anti-aliasing over the surface's edges
    if params.antialias_iterations > 0 and params.antialias_strength > 0 and destroyed.any():
        src, dst = s.src, s.dst
        to_hole = destroyed[dst] & ~destroyed[src]  # a live point and a destroyed neighbour
        src, dst = src[to_hole], dst[to_hole]
        n_alive = np.bincount(src, minlength=u).astype(np.float64)  # destroyed neighbours of each live point
        movers = (n_alive > 0) & ~s.border
        for _ in range(params.antialias_iterations):  # a handful of Jacobi passes
            d = moved[src] - moved[dst]
            mean = np.stack([np.bincount(src, weights=d[:, k], minlength=u) for k in range(3)], axis=1)
            mean = mean.astype(np.float64, copy=False)  # bincount of nothing is int
            mean[movers] /= n_alive[movers, None]
            moved[movers] += params.antialias_strength * mean[movers]
    disp = moved - s.pts
    # no point moves farther than the depth: on coarse faces the mean neighbour vector is long, and an
    # unclamped pass would swing the surface out as a rigid sheet
    step = np.linalg.norm(disp, axis=1)
    over = step > params.depth
    if over.any():
        disp[over] *= (params.depth / step[over])[:, None]
        moved = s.pts + disp
        step = np.linalg.norm(disp, axis=1)
    # holes: faces whose points are all destroyed fall (recorded where they were) with their instances
    dead = np.logical_and.reduceat(destroyed[s.wid], offsets[:-1])
    if dead.any():
        stats["instances_removed"] = ctx.remove_faces(faces[dead])
        stats["removed"] = int(dead.sum())
    # write back: the selected faces now share the welded, moved points
    base = ctx.append_points(moved, s.grid)
    m.face_points[corner] = base + s.wid
    # instances still on the surface follow their slot corners
    on = ctx.kept[s.follow]
    if on.any():
        ctx.corner_disp[s.follow[on]] += disp[s.wid[s.near[on]]]
    stats["max_displacement"] = float(step.max())
    stats["destroyed_points"] = int(destroyed.sum())
    ctx.stats["nodes"][-1].update(stats)


def _slot_corners(ctx: AgingContext, inst: np.ndarray, faces: np.ndarray, offsets: np.ndarray,
                  pos: np.ndarray) -> np.ndarray:
    """(K, 4) int64 corner (index into the corners of ``faces``) whose displacement each of the four unit
    corners of instances ``inst`` (K,) takes: the slot corner nearest to it.

    pos : (C,) original position of each corner of ``faces``.
    """
    ins = ctx.model.inserts
    near = np.zeros((len(inst), 4), np.int64)
    if len(inst) == 0:
        return near
    where = np.full(ctx.mesh.n_faces, -1, np.int64)
    where[faces] = np.arange(len(faces))
    j = where[ins.slot[inst]]
    sizes = np.diff(offsets)[j]
    hom = np.c_[UNIT_CORNERS, np.zeros(4), np.ones(4)]
    uc = np.einsum("ikl,pl->ipk", ins.transform[inst], hom)[..., :3]  # (K, 4, 3)
    for n in np.unique(sizes):  # loop over distinct slot corner counts
        sel = np.flatnonzero(sizes == n)
        cidx = offsets[j[sel]][:, None] + np.arange(n)[None, :]  # (k, n)
        d2 = ((uc[sel][:, :, None, :] - pos[cidx][:, None, :, :]) ** 2).sum(axis=3)  # (k, 4, n)
        near[sel] = np.take_along_axis(cidx, d2.argmin(axis=2), axis=1)  # (k, 4)
    return near
