"""The aged frame on a topology that stays the same from frame to frame, for display (a "shell").

Aging changes which faces a frame shows — faces fall, tiles are dropped, peeling's side walls come and
go, debris piles up — so the aged mesh of every frame has a topology of its own, and a viewer that
rewrites a mesh's topology per frame pays far more than one that moves points. A shell holds every
face the pipeline can show: the working mesh's faces (model faces, refined pieces, every potential side
wall) on one point per working point they use, every instance on points of its own, and a number of
debris boxes. A frame then sets the points, the per-face ``hidden`` flags and ``layer``; the faces not
hidden are the aged mesh and its debris, face for face, in the same order, with the same corners (the
shell does not merge coinciding points of different working points, so a corner may differ from the aged
mesh's merged point by rounding, within ``context.WELD_TOL``).

Faces share a shell point where they use the same working point: the aging nodes put the faces they age
on points that stay the same from frame to frame (deepening's welded surface; peeling's faces with their
side walls on the corners of the faces they join), so a real building's shell has about one point per
corner of its peeled faces, not four per face of every potential side wall.

The topology is kept in the plan and identified by :attr:`AgedShell.key`: while the pipeline's faces and the
working points they use do not depend on the state (the usual case), every frame has the same key. Debris
boxes are a capacity: a frame with more chunks than the requested number of boxes gets the next power of two.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geom.csr import row_gather
from ..mesh import Mesh
from .context import AgingContext
from .debris import _BOX_FACES

MIN_BOXES = 512


@dataclass
class AgedShell:
    """One frame of the aged model on a fixed topology.

    mesh : Mesh with every face the pipeline can show (points at this frame's positions); per-face attrs
        of the aged mesh (``instance``, ``layer``, ``part`` …, no working ids)
    hidden : (F,) bool faces this frame does not show
    grid_index : (P,) int64 grid point whose state each point shows
    key : hashable; shells with equal keys have equal faces and corners (only points and attrs differ)
    boxes : number of debris boxes the shell holds (the last ``6 * boxes`` faces)

    The face arrays of ``mesh`` (offsets, corners, symbol, facade and the attrs but ``layer``) are shared by
    every frame of the same key and read-only.
    """

    mesh: Mesh
    hidden: np.ndarray
    grid_index: np.ndarray
    key: tuple
    boxes: int


@dataclass
class ShellFaces:
    """The state-independent part of a shell without its debris boxes (kept in the plan).

    serial : int, unique per topology; base_faces (S,) working faces shown (the non-slot ones),
    base_points (U,) int64 the working points their corners use (increasing), one shell point each;
    mesh : points unset (empty), faces, symbol, facade and attrs of the base faces then every instance
    (block order); inst_grid (Q,) int64 grid point of every instance point; n_base_points = U;
    inst_first, inst_faces (I,) int64 first face and face count of every instance (-1, 0 when not placed).
    """

    serial: int
    base_faces: np.ndarray
    base_points: np.ndarray
    mesh: Mesh
    inst_grid: np.ndarray
    n_base_points: int
    inst_first: np.ndarray
    inst_faces: np.ndarray


def shell_faces(ctx: AgingContext, faced: list[dict]) -> ShellFaces:
    """The shell's faces for the working mesh of ``ctx`` after the aging nodes ran (kept in the plan while
    the working mesh has the same faces). ``faced``: per asset block, its per-face arrays (apply)."""
    m = ctx.mesh
    keys = [k for k in m.attrs if k not in ("uid", "layer")]
    # the blocks' per-face arrays are functions of these too (the working mesh's values at the slots)
    inputs = (m.face_offsets, m.face_points, m.symbol, m.facade, tuple(m.symbols), tuple(keys), "layer" in m.attrs,
              *[m.attrs[k] for k in keys])

    def compute() -> ShellFaces:
        slot = m.attrs["slot"].astype(bool) if "slot" in m.attrs else np.zeros(m.n_faces, bool)
        bf = np.flatnonzero(~slot)
        corner, offsets = row_gather(m.face_offsets, bf)
        used = np.zeros(m.n_points, bool)
        fp = m.face_points[corner]
        used[fp] = True
        base_points = np.flatnonzero(used)
        c = len(corner)
        offs, fps = [offsets], [(np.cumsum(used) - 1)[fp]]
        n_pts = len(base_points)
        sym, fac = [m.symbol[bf]], [m.facade[bf]]
        names = keys + ["layer", "instance"]
        attrs = {k: [m.attrs[k][bf]] for k in keys}
        attrs["layer"] = [m.attrs["layer"][bf] if "layer" in m.attrs else np.full(len(bf), -1, np.int64)]
        attrs["instance"] = [np.full(len(bf), -1, np.int64)]
        n_corners, n_faces = c, len(bf)
        grids = []
        n_inst = ctx.model.inserts.n
        inst_first, inst_faces = np.full(n_inst, -1, np.int64), np.zeros(n_inst, np.int64)
        for blk, f in zip(ctx.plan.asset_blocks(), faced):
            asset = blk.mesh
            n = len(blk.inst)
            inst_first[blk.inst] = n_faces + np.arange(n) * asset.n_faces
            inst_faces[blk.inst] = asset.n_faces
            n_faces += n * asset.n_faces
            fps.append((asset.face_points[None, :] + (n_pts + np.arange(n) * asset.n_points)[:, None]).reshape(-1))
            offs.append(n_corners + (asset.face_offsets[1:][None, :]
                                     + (np.arange(n) * len(asset.face_points))[:, None]).reshape(-1))
            n_pts += n * asset.n_points
            n_corners += n * len(asset.face_points)
            sym.append(f["symbol"])
            fac.append(f["facade"])
            for k in names:
                attrs[k].append(f["attrs"][k] if k in f["attrs"] else
                                np.full(len(f["symbol"]), -1, attrs[k][0].dtype))
            grids.append(blk.grid.reshape(-1))
        mesh = Mesh(np.zeros((0, 3)), np.concatenate(offs), np.concatenate(fps), np.concatenate(sym),
                    list(m.symbols), np.concatenate(fac), {k: np.concatenate(v) for k, v in attrs.items()})
        inst_grid = np.concatenate(grids) if grids else np.zeros(0, np.int64)
        return ShellFaces(ctx.plan.next_serial(), bf, base_points, mesh, inst_grid.astype(np.int64),
                          len(base_points), inst_first, inst_faces)

    return ctx.plan.memo(("shell",), inputs, compute)


def shell_frame(ctx: AgingContext, top: ShellFaces, placed: list[np.ndarray],
                faced: list[dict], boxes: int = 0) -> tuple[Mesh, np.ndarray, np.ndarray]:
    """This frame on ``top``: ``(mesh with points and layer set, visible (F,) bool, grid index (P,) int64)``
    — the base faces and the instances, debris not yet added. The points and grid index are views of
    arrays with room for ``boxes`` debris boxes after them, which :func:`with_debris` fills in place (no copy
    of the frame's 10⁵–10⁶ points) when the frame's chunks fit."""
    m = ctx.mesh
    fp = top.base_points
    n_inst = sum(len(w.reshape(-1, 3)) for w in placed)
    n_surf = len(fp) + n_inst
    room = n_surf + 8 * max(int(boxes), 0)
    points = np.empty((room, 3), np.float64)
    grid = np.empty(room, np.int64)
    item = np.dtype((np.void, 24))
    np.take(np.ascontiguousarray(m.points, np.float64).view(item).reshape(-1), fp,
            out=points.view(item).reshape(-1)[:len(fp)], mode="clip")  # valid indices: clip = no buffered copy
    np.take(ctx._point_grid(m.n_points), fp, out=grid[:len(fp)], mode="clip")
    at = len(fp)
    for w in placed:
        w = w.reshape(-1, 3)
        points[at:at + len(w)] = w
        at += len(w)
    grid[len(fp):n_surf] = top.inst_grid
    visible = [ctx.alive[top.base_faces]]
    layer = [m.attrs["layer"][top.base_faces] if "layer" in m.attrs else np.full(len(top.base_faces), -1)]
    for blk, f in zip(ctx.plan.asset_blocks(), faced):
        visible.append(np.repeat(ctx.kept[blk.inst], blk.mesh.n_faces))
        layer.append(f["attrs"]["layer"] if "layer" in f["attrs"] else np.full(len(f["symbol"]), -1))
    base = top.mesh
    attrs = dict(base.attrs)
    attrs["layer"] = _join(layer).astype(base.attrs["layer"].dtype, copy=False)
    mesh = Mesh(points[:n_surf], base.face_offsets, base.face_points, base.symbol, base.symbols, base.facade, attrs)
    return mesh, _join(visible), grid[:n_surf]


def _join(parts: list[np.ndarray]) -> np.ndarray:
    """``np.concatenate(parts)`` of freshly gathered arrays, without the copy when only the first one has rows (a
    building without instances: the copy of its 10⁵–10⁶ points was a quarter of a frame's shell)."""
    if parts and all(len(p) == 0 for p in parts[1:]) and all(p.dtype == parts[0].dtype for p in parts):
        return parts[0]
    return np.concatenate(parts)


def with_debris(ctx: AgingContext, top: ShellFaces, mesh: Mesh, visible: np.ndarray, grid: np.ndarray,
                debris: Mesh, debris_grid: np.ndarray, boxes: int) -> AgedShell:
    """The shell of ``mesh`` (from :func:`shell_frame`) with ``boxes`` debris boxes (more when the frame's
    chunks need them: the next power of two), the first ones holding ``debris``'s chunks."""
    t = debris.n_faces // 6
    boxes = max(int(boxes), 0)
    if t > boxes:
        boxes = max(MIN_BOXES, 1 << (t - 1).bit_length())
    full = _boxed(ctx, top, boxes)
    pad = 8 * (boxes - t)
    n_surf = len(mesh.points)
    room = mesh.points.base
    if (room is not None and grid.base is not None and room.shape == (n_surf + 8 * boxes, 3)
            and grid.base.shape == (n_surf + 8 * boxes,)):  # shell_frame left room for the boxes: fill it
        points, grid_index = room, grid.base
        points[n_surf:n_surf + 8 * t] = debris.points.reshape(-1, 3)
        points[n_surf + 8 * t:] = 0.0
        grid_index[n_surf:n_surf + 8 * t] = np.asarray(debris_grid, np.int64)
        grid_index[n_surf + 8 * t:] = 0
    else:
        points = np.concatenate([mesh.points, debris.points.reshape(-1, 3), np.zeros((pad, 3))])
        grid_index = np.concatenate([grid, np.asarray(debris_grid, np.int64), np.zeros(pad, np.int64)])
    hidden = ~np.concatenate([visible, np.repeat(np.arange(boxes) < t, 6)])
    attrs = dict(full.attrs)
    attrs["layer"] = np.concatenate([mesh.attrs["layer"], np.full(6 * boxes, -1, mesh.attrs["layer"].dtype)])
    symbol = full.symbol
    if t:  # the chunks show the material of the part they fell from (their symbol and layer)
        first = len(full.symbol) - 6 * boxes
        table = {name: i for i, name in enumerate(full.symbols)}
        remap = np.array([table.get(name, table["debris"]) for name in debris.symbols], np.int32)
        symbol = full.symbol.copy()
        symbol[first:first + 6 * t] = remap[debris.symbol]
        if "layer" in debris.attrs:
            attrs["layer"][first:first + 6 * t] = debris.attrs["layer"]
    out = Mesh(points, full.face_offsets, full.face_points, symbol, full.symbols, full.facade, attrs)
    return AgedShell(out, hidden, grid_index, ("shell", id(ctx.plan), top.serial, boxes), boxes)


def _boxed(ctx: AgingContext, top: ShellFaces, boxes: int) -> Mesh:
    """``top``'s faces followed by ``boxes`` debris boxes (6 quads of 8 points each; kept in the plan)."""

    def compute() -> Mesh:
        base = top.mesh
        n_pts = top.n_base_points + len(top.inst_grid)
        symbols = list(base.symbols)
        if "debris" not in symbols:
            symbols.append("debris")
        d = symbols.index("debris")
        nf = 6 * boxes
        fp = (_BOX_FACES.reshape(1, -1) + n_pts + 8 * np.arange(boxes)[:, None]).reshape(-1)
        offsets = base.face_offsets[-1] + 4 * np.arange(1, nf + 1, dtype=np.int64)
        attrs = {}
        for k, v in base.attrs.items():
            fill = -1 if np.issubdtype(v.dtype, np.integer) else 0
            attrs[k] = np.concatenate([v, np.full(nf, fill, v.dtype)])
        return Mesh(np.zeros((0, 3)), np.concatenate([base.face_offsets, offsets]),
                    np.concatenate([base.face_points, fp.astype(np.int64)]),
                    np.concatenate([base.symbol, np.full(nf, d, np.int32)]).astype(np.int32), symbols,
                    np.concatenate([base.facade, np.full(nf, -1, np.int64)]), attrs)

    return ctx.plan.memo(("shell boxes",), (top.serial, boxes), compute)
