"""NoInsert (thesis 4.3, 5.3.2): an inserted detail model is not placed where its surface is ruined.

The points tested are the instance's own: its asset's points transformed into place (a window's frame,
a beam's box), falling back to the four corners of its slot in asset space when the asset's mesh is not
known. Mode ``any`` drops the instance as soon as one of them is destroyed (support beams), mode ``all``
only when every one is (windows, doors). No point is displaced.
"""

from __future__ import annotations

import numpy as np

from ..schema import NodeSchema, Param, register
from .context import UNIT_CORNERS, AgingContext
from .select import select_instances

SCHEMA = NodeSchema(
    "no_insert", "aging", "No insert",
    "Do not place inserted models (windows, doors, beams) whose points are destroyed: any point (beams) "
    "or all points (windows, doors) (thesis type C geometry).",
    (
        Param("input", "strs", ("window", "door"), "Symbols or asset names of the inserted instances to "
              "test; \"*\" selects every instance"),
        Param("mode", "enum", "all", "Drop an instance when any of its points is destroyed, or only when all "
              "are", choices=("any", "all")),
        Param("threshold", "float", 1.0, "Composite at which a point counts as destroyed", min=0.0, max=1.0),
    ),
)


def instance_points(ctx: AgingContext, inst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points of instances ``inst`` (K,) int64: ``(points (Q, 3) float64, owner (Q,) int64 index
    into inst)``, grouped per instance."""
    ins = ctx.model.inserts
    out_p, out_o = [], []
    for a in np.unique(ins.asset[inst]):  # loop over distinct assets
        sel = np.flatnonzero(ins.asset[inst] == a)
        name = ins.names[a] if 0 <= a < len(ins.names) else ""
        asset = ctx.model.assets.get(name)
        local = asset.points if asset is not None and asset.n_points else np.c_[UNIT_CORNERS, np.zeros(4)]
        hom = np.c_[local, np.ones(len(local))]
        world = np.einsum("ikl,pl->ipk", ins.transform[inst[sel]], hom)[..., :3]
        out_p.append(world.reshape(-1, 3))
        out_o.append(np.repeat(sel, len(local)))
    if not out_p:
        return np.zeros((0, 3)), np.zeros(0, np.int64)
    owner = np.concatenate(out_o)
    order = np.argsort(owner, kind="stable")
    return np.concatenate(out_p)[order], owner[order]


@register(SCHEMA)
def no_insert(ctx: AgingContext, params) -> None:
    """Drop the selected instances whose points are destroyed (in place on ``ctx``)."""
    ins = ctx.model.inserts
    chosen = np.flatnonzero(select_instances(ins, ctx.mesh.symbols, params.input))
    on = ctx.kept[chosen]
    stats = {"type": "no_insert", "instances": int(on.sum()), "dropped": 0}
    ctx.stats.setdefault("nodes", []).append(stats)
    if not on.any():
        return

    def points_of():
        pts, owner = instance_points(ctx, chosen)
        return owner, np.bincount(owner, minlength=len(chosen)), ctx.grid_index(pts)

    # the instances' own points never move: their grid points are kept in the plan
    owner, n_pts, grid = ctx.plan.memo((ctx.node_index, "no_insert"), (chosen,), points_of)
    destroyed = ctx.composite_of(grid) >= params.threshold
    n_bad = np.bincount(owner, weights=destroyed.astype(np.float64), minlength=len(chosen))
    drop = (n_bad > 0) if params.mode == "any" else (n_bad >= n_pts) & (n_pts > 0)
    stats["dropped"] = ctx.drop_instances(chosen[drop & on])
