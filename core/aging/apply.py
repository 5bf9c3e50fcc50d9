"""Apply Aging (thesis 4.3, 5.3.3 figure 5.79): one frame's state → the aged procedural model.

The aging nodes run in pipeline order on a working copy of the model (see ``context``); then the model
is realized with the instances still placed — deformed where their slot moved — and the debris nodes
drop their chunks onto the finished surface. Faces and instances no node selects pass through
unchanged. The result is a function of (model, grid, state, nodes, seed) only; an :class:`AgingPlan`
kept across frames makes it faster, never different.
"""

from __future__ import annotations

import numpy as np

from ..errors import GeometryError
from ..geom.csr import row_gather, take_rows
from ..geom.spatial import NearestHash
from ..grammar.model import ProceduralModel
from ..grid import GridModel
from ..mesh import Mesh, merge
from ..schema import REGISTRY, Node, enabled_nodes
from ..simulation.state import State
from .budget import check_aging_budget
from .context import AgingContext
from .plan import AgingPlan
from .raycast import drop_heights
from .shell import AgedShell, shell_faces, shell_frame, with_debris


class AgedModel:
    """The aged procedural model of one frame.

    mesh : Mesh, the full realized aged mesh; per-face ``attrs["instance"]`` (int64, -1 on facade faces)
        and ``attrs["layer"]`` (int64 peeling layer index, -1 where no peeling applies)
    kept : (I,) bool instances still placed
    debris : Mesh of rubble chunks (symbol "debris", ``attrs["record"]`` the piece they fell from)
    stats : dict — ``faces_removed``, ``instances_dropped``, ``collapsed_area`` (m²), ``debris_chunks``
        and ``nodes`` (one dict per aging node run)
    grid_index : (P,) int64 grid point whose state each point of ``mesh`` shows: the nearest grid point of
        where the point was before aging moved it (for carrying layers over to the aged mesh)
    debris_grid_index : (P_d,) int64 the same for the debris points: the grid point of the first corner of
        the piece each chunk fell from
    shell : AgedShell or None — the frame on a topology shared by every frame (when asked for)

    ``mesh`` and ``grid_index`` may be given as a function returning both, called on first use (a viewer
    that shows the shell never builds them).
    """

    def __init__(self, mesh, kept: np.ndarray, debris: Mesh, stats: dict | None = None,
                 grid_index: np.ndarray | None = None, debris_grid_index: np.ndarray | None = None,
                 shell: AgedShell | None = None) -> None:
        self._mesh = mesh
        self._grid_index = grid_index
        self.kept = kept
        self.debris = debris
        self.stats = {} if stats is None else stats
        self.debris_grid_index = debris_grid_index
        self.shell = shell

    def _build(self) -> None:
        if callable(self._mesh):
            self._mesh, self._grid_index = self._mesh()

    @property
    def mesh(self) -> Mesh:
        """The aged mesh (built on first use when made lazily)."""
        self._build()
        return self._mesh

    @mesh.setter
    def mesh(self, value: Mesh) -> None:
        self._mesh = value

    @property
    def grid_index(self) -> np.ndarray | None:
        """(P,) int64 grid point each point of :attr:`mesh` shows."""
        self._build()
        return self._grid_index

    @grid_index.setter
    def grid_index(self, value: np.ndarray | None) -> None:
        self._grid_index = value


def aging_nodes(nodes: list[Node]) -> list[Node]:
    """The enabled nodes of stage "aging", in order."""
    return [node for node, _ in enabled_nodes(nodes, "aging")]


def age_model(model: ProceduralModel, grid: GridModel, state: State | np.ndarray, nodes: list[Node],
              frame: int = 0, seed: int = 0, lookup: NearestHash | None = None,
              plan: AgingPlan | None = None, shell: int | None = None) -> AgedModel:
    """Age ``model`` by one frame's ``state`` with the aging nodes among ``nodes``.

    Parameters
    ----------
    model : the procedural model (not modified)
    grid : its grid model; state : State over the grid (or its (N,) composite layer)
    nodes : pipeline nodes; only enabled nodes of stage "aging" run, in order
    frame, seed : the frame number (reported in stats) and the scene seed (debris)
    lookup : optional prebuilt NearestHash of the grid points (reuse it across frames)
    plan : optional AgingPlan of this model and grid, kept across frames (one is made when None); the
        result is the same with or without it, only faster when it was used for earlier frames
    shell : when given, also return the frame on a fixed topology (``AgedModel.shell``) with at least this
        many debris boxes; ``mesh`` is then built only when asked for
    """
    composite = np.asarray(state.composite if isinstance(state, State) else state)
    if composite.shape != (grid.n,):
        raise GeometryError(f"the state has {composite.shape[0] if composite.ndim else 0} points but the grid "
                            f"has {grid.n}: age with the grid the state was simulated on")
    check_aging_budget(model, grid, nodes, plan)  # the aged model's bytes, before anything is allocated
    if plan is None:
        plan = AgingPlan(model, grid, lookup)
    elif plan.model is not model or plan.grid is not grid:
        raise GeometryError("the aging plan was made for another model or grid: make one with "
                            "AgingPlan(model, grid) for the model and grid being aged")
    from .debris import debris_chunks, empty_debris  # here: node modules register in panel order (__init__)

    ctx = AgingContext.start(model, grid, composite, lookup, seed=seed, frame=frame, plan=plan)
    for i, node in enumerate(aging_nodes(nodes)):
        ctx.node_index = i
        REGISTRY[node.type].run(ctx, node.params)
    placed = _placed(ctx)
    faced = [_block_faces(ctx, bi, blk) for bi, blk in enumerate(plan.asset_blocks())]
    if shell is not None:
        top = shell_faces(ctx, faced)
        surface, visible, surface_grid = shell_frame(ctx, top, placed, faced, shell)
        compact = None
    else:
        compact = _realize(ctx, placed, faced)
        surface, visible = compact[0], None
    pieces, origins = [], []
    collapsed = None
    if ctx.debris_requests and model.inserts.n:  # state-independent: made on the first frame, not the first fall
        plan.instance_bins()
        plan.instance_rows()
    if ctx.debris_requests:
        drop, lowest = _lazy_dropper(ctx, surface, visible, placed, None if shell is None else top)
        ground: list[float] = []

        def drop_on(starts: np.ndarray, _ground: float) -> np.ndarray:  # the ground made on the first chunk
            if not ground:
                z = lowest()
                lo = float(min(z, model.mesh.points[:, 2].min())) if model.mesh.n_points else z
                ground.append(0.0 if not np.isfinite(lo) else lo)  # the ground: the model's lowest point
            return drop(starts, ground[0])

        for params, upto in ctx.debris_requests:
            fallen = ctx.collapsed_mesh(upto)
            area = fallen.areas() if fallen.n_faces else np.zeros(0)
            if upto == len(ctx.collapsed):
                collapsed, collapsed_area = fallen, area
            chunks, piece = debris_chunks(fallen, None, np.nan, params, seed, drop_on, area)
            pieces.append(chunks)
            origins.append(fallen.attrs["grid"][piece])
    debris = merge(pieces) if pieces else empty_debris()
    debris_grid = np.repeat(np.concatenate(origins), 8) if origins else np.zeros(0, np.int64)
    if collapsed is None:
        collapsed = ctx.collapsed_mesh()
        collapsed_area = collapsed.areas() if collapsed.n_faces else np.zeros(0)
    stats = {
        "frame": int(frame),
        "faces_removed": ctx.faces_fallen,
        "instances_dropped": int((~ctx.kept).sum()),
        "collapsed_area": float(collapsed_area.sum()) if collapsed.n_faces else 0.0,
        "debris_chunks": debris.n_faces // 6,
        "nodes": ctx.stats.get("nodes", []),
    }
    out_shell = None
    if shell is not None:
        out_shell = with_debris(ctx, top, surface, visible, surface_grid, debris, debris_grid, shell)
    built = compact if compact is not None else (lambda: _realize(ctx, placed, faced))
    if compact is not None:
        return AgedModel(built[0], ctx.kept.copy(), debris, stats, built[1], debris_grid, out_shell)
    return AgedModel(built, ctx.kept.copy(), debris, stats, None, debris_grid, out_shell)


def realize_aged(ctx: AgingContext) -> Mesh:
    """The working mesh's live faces plus the placed instances, each deformed bilinearly by the
    displacement of its slot corners (``ctx.corner_disp``)."""
    faced = [_block_faces(ctx, bi, blk) for bi, blk in enumerate(ctx.plan.asset_blocks())]
    return _realize(ctx, _placed(ctx), faced)[0]


def _placed(ctx: AgingContext) -> list[np.ndarray]:
    """Per asset block of the plan, (n, p, 3) float64 every instance's points deformed bilinearly by the
    displacement of its slot corners (the plan's undeformed points where it has none)."""
    out = []
    for blk in ctx.plan.asset_blocks():
        disp = ctx.corner_disp[blk.inst]
        if not disp.any():
            out.append(blk.world)
            continue
        out.append(blk.world + np.matmul(blk.weights, disp))  # + 0.0 where a slot did not move: unchanged
    return out


def _realize(ctx: AgingContext, placed: list[np.ndarray], faced: list[dict]) -> tuple[Mesh, np.ndarray]:
    """:func:`realize_aged` and the grid point (P,) int64 each of its points shows.

    Faces as :meth:`ProceduralModel.realize` orders them (the live non-slot faces, then the kept instances
    asset by asset, each instance's faces in its asset's order)."""
    m, point_grid = ctx.welded()
    faces = ~m.attrs["slot"].astype(bool) & ctx.alive
    used = np.zeros(m.n_points, bool)
    used[m.face_points[np.repeat(faces, m.face_sizes())]] = True
    base = m.subset(faces)
    base.attrs.pop("uid", None)  # working ids (int64, beyond 32 bits for refined faces); debris has "record"
    n_pts, n_corners = base.n_points, len(base.face_points)
    pts, fps, offs = [base.points], [base.face_points], [base.face_offsets]
    sym, fac = [base.symbol], [base.facade]
    attrs = {key: [v] for key, v in base.attrs.items()}
    attrs["instance"] = [np.full(base.n_faces, -1, np.int64)]
    grids = [point_grid[used]]  # subset keeps the used points in order
    for blk, world, f in zip(ctx.plan.asset_blocks(), placed, faced):
        on = ctx.kept[blk.inst]
        rows = np.flatnonzero(on)
        k = len(rows)
        if k == 0:
            continue
        fmask = np.repeat(on, blk.mesh.n_faces)
        asset = blk.mesh
        pts.append(world[rows].reshape(-1, 3))
        fps.append((asset.face_points[None, :] + (n_pts + np.arange(k) * asset.n_points)[:, None]).reshape(-1))
        offs.append(n_corners + (asset.face_offsets[1:][None, :] + (np.arange(k) * len(asset.face_points))[:, None])
                    .reshape(-1))
        n_pts += k * asset.n_points
        n_corners += k * len(asset.face_points)
        sym.append(f["symbol"][fmask])
        fac.append(f["facade"][fmask])
        for key in attrs:
            attrs[key].append(f["attrs"][key][fmask])
        grids.append(blk.grid[rows].reshape(-1))
    out = Mesh(np.concatenate(pts), np.concatenate(offs), np.concatenate(fps),
               np.concatenate(sym), list(m.symbols), np.concatenate(fac),
               {key: np.concatenate(v) for key, v in attrs.items()})
    return out, np.concatenate(grids).astype(np.int64, copy=False)


def _block_faces(ctx: AgingContext, bi: int, blk) -> dict:
    """Per-face symbol, facade and attrs (the working mesh's at each slot, ``slot`` 0, ``instance``) of every
    instance of block ``blk``, in block order; kept in the plan while the slots' values stay the same."""
    m = ctx.mesh
    ins = ctx.model.inserts
    slots = ins.slot[blk.inst]
    keys = tuple(k for k in m.attrs if k != "uid")
    inputs = (ins.symbol[blk.inst], m.facade[slots], keys) + tuple(m.attrs[k][slots] for k in keys)

    def compute() -> dict:
        nf = blk.mesh.n_faces
        attrs = {k: np.repeat(m.attrs[k][slots], nf) for k in keys}
        if "slot" in attrs:
            attrs["slot"][:] = 0
        attrs["instance"] = np.repeat(blk.inst.astype(np.int64), nf)
        return {"symbol": np.repeat(ins.symbol[blk.inst], nf).astype(np.int32),
                "facade": np.repeat(m.facade[slots], nf), "attrs": attrs}

    return ctx.plan.memo(("realize", bi), inputs, compute)


_PAD = 1e-9  # m: bounds grown by this hold every point drop_heights counts as inside a triangle


def _under_any(lo: np.ndarray, hi: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """(n,) bool boxes ``lo``/``hi`` (n, 3) that hold one of ``starts`` (R, 3) in XY and reach below it."""
    out = np.zeros(len(lo), bool)
    step = max(1, (1 << 20) // max(len(starts), 1))
    for i in range(0, len(lo), step):  # blocks of boxes, every start at once
        a, b = lo[i:i + step, None, :] - _PAD, hi[i:i + step, None, :] + _PAD
        p = starts[None, :, :]
        hit = ((p[..., 0] >= a[..., 0]) & (p[..., 0] <= b[..., 0]) & (p[..., 1] >= a[..., 1])
               & (p[..., 1] <= b[..., 1]) & (a[..., 2] < p[..., 2]))
        out[i:i + step] = hit.any(axis=1)
    return out


def _dropper(ctx: AgingContext, mesh: Mesh, visible: np.ndarray | None, placed: list[np.ndarray], top=None):
    """``(drop, lowest)``: :func:`_lazy_dropper`'s ``drop`` and the lowest z it gives."""
    drop, lowest = _lazy_dropper(ctx, mesh, visible, placed, top)
    return drop, lowest()


def _lazy_dropper(ctx: AgingContext, mesh: Mesh, visible: np.ndarray | None, placed: list[np.ndarray], top=None):
    """``(drop, lowest)``: ``drop(starts, ground_z)`` onto the (``visible``) faces of ``mesh`` — the realized
    aged mesh, or the shell ``top`` of this frame — and ``lowest()``, the lowest z of the realized aged mesh's
    points (inf when it has none). Both do their work on first use (a frame where nothing fell needs neither).

    ``drop`` casts only against the faces a start may land on, with the same answer as casting onto all of
    them (raycast.drop_heights, which meets each face through its own corners):

    - instances whose undeformed bounds, grown by the largest shift of their slot corners, hold the start
      in XY and reach below it (a tile deforms within the hull of its corners' shifts), and whose bounds
      as placed this frame do too;
    - the other faces whose bounds overlap the starts' and whose XY bounds have an area (every triangle of
      a vertical face has none, and drop_heights skips those).
    """
    inst_face = mesh.attrs["instance"]
    n_inst = ctx.model.inserts.n
    made: dict = {}

    def surface() -> dict:
        if made:
            return made
        if top is not None:
            n_base = len(top.base_faces)
        else:
            is_inst = inst_face >= 0
            n_base = int(np.argmax(is_inst)) if is_inst.any() else mesh.n_faces  # base faces come first
        base = np.arange(n_base) if visible is None else np.flatnonzero(visible[:n_base])
        corner, offsets = row_gather(mesh.face_offsets, base)
        p = take_rows(mesh.points, mesh.face_points[corner])
        zs = [p[:, 2]] + [w[ctx.kept[blk.inst], :, 2].reshape(-1) for blk, w in zip(ctx.plan.asset_blocks(),
                                                                                     placed)]
        zs = np.concatenate(zs)
        made["lowest"] = float(zs.min()) if len(zs) else np.inf
        lo = hi = np.zeros((0, 3))
        if len(base):
            lo = np.minimum.reduceat(p, offsets[:-1], axis=0)
            hi = np.maximum.reduceat(p, offsets[:-1], axis=0)
            w = hi[:, :2] - lo[:, :2]
            flat = w[:, 0] * w[:, 1] <= 0.49e-14
            base, lo, hi = base[~flat], lo[~flat], hi[~flat]
        made.update(base=base, lo=lo, hi=hi)
        return made

    def drop(starts: np.ndarray, ground_z: float) -> np.ndarray:
        if len(starts) == 0:
            return np.full(0, float(ground_z))
        got = surface()
        faces = [got["base"][_under_any(got["lo"], got["hi"], starts)]]
        if n_inst:
            cd = ctx.corner_disp
            shift = np.sqrt((cd ** 2).sum(axis=2).max(axis=1))  # (I,) bound of any point's shift
            ray, inst = ctx.plan.instance_bins().below(starts, shift * (1 + 1e-9) + 1e-9)
            on = ctx.kept[inst]
            ray, inst = ray[on], inst[on]
            if len(inst):  # the instances' bounds as placed this frame
                cand, back = np.unique(inst, return_inverse=True)
                block, row = ctx.plan.instance_rows()
                c_lo, c_hi = np.empty((len(cand), 3)), np.empty((len(cand), 3))
                for bi in np.unique(block[cand]):  # loop over the few asset blocks
                    sel = np.flatnonzero(block[cand] == bi)
                    w = placed[bi][row[cand[sel]]]
                    c_lo[sel], c_hi[sel] = w.min(axis=1), w.max(axis=1)
                p = starts[ray]
                lo_i, hi_i = c_lo[back] - _PAD, c_hi[back] + _PAD
                ok = np.all((p[:, :2] >= lo_i[:, :2]) & (p[:, :2] <= hi_i[:, :2]), axis=1) & (lo_i[:, 2] < p[:, 2])
                hit = np.unique(inst[ok])
                if top is not None:  # the shell: each instance's faces are one run
                    nf = top.inst_faces[hit]
                    first = np.repeat(top.inst_first[hit] - np.cumsum(nf) + nf, nf)
                    faces.append(first + np.arange(int(nf.sum()), dtype=np.int64))
                else:
                    near = np.zeros(n_inst, bool)
                    near[hit] = True
                    faces.append(np.flatnonzero(near[np.maximum(inst_face, 0)] & (inst_face >= 0)))
        faces = np.concatenate(faces)
        c, off = row_gather(mesh.face_offsets, faces)
        part = Mesh(take_rows(mesh.points, mesh.face_points[c]), off, np.arange(len(c), dtype=np.int64),
                    np.zeros(len(faces), np.int32), [""], np.full(len(faces), -1, np.int64))
        return drop_heights(part, starts, ground_z)

    return drop, lambda: surface()["lowest"]
