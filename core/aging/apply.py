"""Apply Aging (thesis 4.3, 5.3.3 figure 5.79): one frame's state → the aged procedural model.

The aging nodes run in pipeline order on a working copy of the model (see ``context``); then the model
is realized with the instances still placed — deformed where their slot moved — and the debris nodes
drop their chunks onto the finished surface. Faces and instances no node selects pass through
unchanged. The result is a function of (model, grid, state, nodes, seed) only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import GeometryError
from ..grammar.model import ProceduralModel
from ..grid import GridModel
from ..mesh import Mesh, merge
from ..schema import REGISTRY, Node, get_node_type
from ..simulation.state import State
from .context import AgingContext
from .transfer import PointHash


@dataclass
class AgedModel:
    """The aged procedural model of one frame.

    mesh : Mesh, the full realized aged mesh; per-face ``attrs["instance"]`` (int64, -1 on facade faces)
        and ``attrs["layer"]`` (int64 peeling layer index, -1 where no peeling applies)
    kept : (I,) bool instances still placed
    debris : Mesh of rubble chunks (symbol "debris", ``attrs["record"]`` the piece they fell from)
    stats : dict — ``faces_removed``, ``instances_dropped``, ``collapsed_area`` (m²), ``debris_chunks``
        and ``nodes`` (one dict per aging node run)
    """

    mesh: Mesh
    kept: np.ndarray
    debris: Mesh
    stats: dict = field(default_factory=dict)


def aging_nodes(nodes: list[Node]) -> list[Node]:
    """The enabled nodes of stage "aging", in order."""
    out = []
    for node in nodes:
        if not node.enabled:
            continue
        nt = REGISTRY.get(node.type) or get_node_type(node.type)
        if nt.schema.stage == "aging":
            out.append(node)
    return out


def age_model(model: ProceduralModel, grid: GridModel, state: State | np.ndarray, nodes: list[Node],
              frame: int = 0, seed: int = 0, lookup: PointHash | None = None) -> AgedModel:
    """Age ``model`` by one frame's ``state`` with the aging nodes among ``nodes``.

    Parameters
    ----------
    model : the procedural model (not modified)
    grid : its grid model; state : State over the grid (or its (N,) composite layer)
    nodes : pipeline nodes; only enabled nodes of stage "aging" run, in order
    frame, seed : the frame number (reported in stats) and the scene seed (debris)
    lookup : optional prebuilt PointHash of the grid points (reuse it across frames)
    """
    composite = np.asarray(state.composite if isinstance(state, State) else state)
    if composite.shape != (grid.n,):
        raise GeometryError(f"the state has {composite.shape[0] if composite.ndim else 0} points but the grid "
                            f"has {grid.n}: age with the grid the state was simulated on")
    from .debris import empty_debris, make_debris  # here: node modules register in panel order (__init__)

    ctx = AgingContext.start(model, grid, composite, lookup, seed=seed, frame=frame)
    for i, node in enumerate(aging_nodes(nodes)):
        ctx.node_index = i
        REGISTRY[node.type].run(ctx, node.params)
    mesh = realize_aged(ctx)
    pieces = []
    if ctx.debris_requests:
        zs = [m.points[:, 2].min() for m in (mesh, model.mesh) if m.n_points]
        lo = float(min(zs)) if zs else 0.0  # the ground: the model's lowest point
        for params, upto in ctx.debris_requests:
            pieces.append(make_debris(ctx.collapsed_mesh(upto), mesh, lo, params, seed))
    debris = merge(pieces) if pieces else empty_debris()
    collapsed = ctx.collapsed_mesh()
    stats = {
        "frame": int(frame),
        "faces_removed": ctx.faces_fallen,
        "instances_dropped": int((~ctx.kept).sum()),
        "collapsed_area": float(collapsed.areas().sum()) if collapsed.n_faces else 0.0,
        "debris_chunks": debris.n_faces // 6,
        "nodes": ctx.stats.get("nodes", []),
    }
    return AgedModel(mesh, ctx.kept.copy(), debris, stats)


def realize_aged(ctx: AgingContext) -> Mesh:
    """The working mesh's live faces plus the placed instances, each deformed bilinearly by the
    displacement of its slot corners (``ctx.corner_disp``)."""
    model = ctx.model
    out = ProceduralModel(ctx.mesh, model.inserts, model.assets).realize(keep=ctx.kept, face_keep=ctx.alive)
    moved = np.flatnonzero(np.any(ctx.corner_disp != 0.0, axis=(1, 2)) & ctx.kept)
    if len(moved) == 0 or out.n_faces == 0:
        return out
    inst_face = out.attrs["instance"]
    pinst = np.full(out.n_points, -1, np.int64)
    pinst[out.face_points] = np.repeat(inst_face, out.face_sizes())
    has = np.zeros(model.inserts.n, bool)
    has[moved] = True
    pts = np.flatnonzero((pinst >= 0) & has[np.maximum(pinst, 0)])
    if len(pts) == 0:
        return out
    i = pinst[pts]
    tr = model.inserts.transform[i]
    o, ex, ey = tr[:, :3, 3], tr[:, :3, 0], tr[:, :3, 1]
    r = out.points[pts] - o
    g11, g12, g22 = (ex * ex).sum(1), (ex * ey).sum(1), (ey * ey).sum(1)
    b1, b2 = (ex * r).sum(1), (ey * r).sum(1)
    det = g11 * g22 - g12 * g12
    ok = np.abs(det) > 1e-18
    safe = np.where(ok, det, 1.0)
    uu = np.where(ok, (g22 * b1 - g12 * b2) / safe, 0.5).clip(0.0, 1.0)
    vv = np.where(ok, (g11 * b2 - g12 * b1) / safe, 0.5).clip(0.0, 1.0)
    # bilinear weights of the unit corners in UNIT_CORNERS order: (0,0), (1,0), (1,1), (0,1)
    w = np.stack([(1 - uu) * (1 - vv), uu * (1 - vv), uu * vv, (1 - uu) * vv], axis=1)
    out.points = out.points.copy()
    out.points[pts] += np.einsum("pk,pkj->pj", w, ctx.corner_disp[i])
    return out
