"""Peeling (thesis 4.3, 5.3.2): a surface made of layers (plaster, brick, brick …) shows, per face, the
layer whose composite range holds the face's composite; inner layers lie deeper, joined to their
neighbours by side walls; when every layer is gone the face opens a hole.

Layers are a user list, outer to inner, of tables ``{name, min, max, depth}``:

- ``min``/``max``: the composite range in which the layer is the visible one. The visible layer of a
  face is the first whose ``max`` exceeds the face composite (the mean composite of its points); a
  composite at or above the last ``max`` means every layer is gone: a hole. Ranges must be in order
  and must not overlap; in a gap the next inner layer shows.
- ``depth`` (m): how far behind the original surface the layer's surface lies (0 for the outermost).

Side walls join each face to its neighbours across every edge where their surfaces do not meet:
from the shallower side's edge down to the deeper side's edge (a hole's edge lies at ``thickness``, or
at the innermost layer's depth when that is deeper). The selection's border counts as depth 0. Every
output face carries ``attrs["layer"]``: the visible layer's index; a side wall gets the layer of its
shallower side (0 at the selection border), so each layer can have its own material.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..errors import Problem, ProblemList
from ..geom.csr import next_in_row, owners, row_gather, take_rows
from ..geom.polygon import normals as polygon_normals
from ..schema import NodeSchema, Param, register, validator
from .context import AgingContext, weld_positions
from .refine import refine
from .select import select_faces

DEFAULT_LAYERS = (
    {"name": "plaster", "min": 0.0, "max": 0.3, "depth": 0.0},
    {"name": "brick", "min": 0.3, "max": 0.7, "depth": 0.03},
    {"name": "brick2", "min": 0.7, "max": 1.0, "depth": 0.12},
)

SCHEMA = NodeSchema(
    "peeling", "aging", "Peeling",
    "Show per face the layer whose composite range holds the face composite; inner layers are set back "
    "by their depth with side walls, and all layers gone open a hole (thesis type B geometry: walls).",
    (
        Param("input", "strs", ("wall",), "Symbols of the faces to peel; \"*\" selects every face"),
        Param("layers", "tables", DEFAULT_LAYERS, "Layers from outer to inner: tables {name, min, max, depth} "
              "(composite range in which the layer shows, and its depth behind the surface in metres)"),
        Param("thickness", "float", 0.3, "Depth the side walls of a hole reach (at least the innermost "
              "layer's depth)", min=0.0, max=100.0, unit="m"),
        Param("resolution", "float", 0.0, "Cut the selected faces into cells of this size first, so large "
              "faces age in detail (0 = automatic: faces longer than two grid cells are cut at that size)",
              min=0.0, max=100.0, unit="m"),
    ),
)

_EPS = 1e-9


def parse_layers(layers, where: str = "peeling") -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """Check a layer list; returns ``(names, min (L,), max (L,), depth (L,) float64)``.

    Raises ProblemList naming every bad entry (``layers[i].key``)."""
    problems: list[Problem] = []
    if not isinstance(layers, list | tuple) or not layers:
        raise ProblemList([Problem(where, "layers", layers, "a non-empty list of {name, min, max, depth} tables")])
    names, lo, hi, depth = [], [], [], []
    for i, t in enumerate(layers):
        key = f"layers[{i}]"
        if not isinstance(t, Mapping):
            problems.append(Problem(where, key, t, "a table {name, min, max, depth}"))
            continue
        for k in set(t) - {"name", "min", "max", "depth"}:
            problems.append(Problem(where, f"{key}.{k}", t[k], "only the keys name, min, max, depth"))
        name = t.get("name", f"layer{i}")
        if not isinstance(name, str):
            problems.append(Problem(where, f"{key}.name", name, "a string"))
        vals = {}
        for k, default in (("min", None), ("max", None), ("depth", 0.0)):
            v = t.get(k, default)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                problems.append(Problem(where, f"{key}.{k}", v, "a finite number"))
                v = None
            elif k == "depth" and v < 0:
                problems.append(Problem(where, f"{key}.{k}", v, "a depth >= 0 (metres behind the surface)"))
            vals[k] = v
        if vals["min"] is not None and vals["max"] is not None and not vals["min"] < vals["max"]:
            problems.append(Problem(where, f"{key}.max", vals["max"], f"a number above min ({vals['min']:g})"))
        if lo and vals["min"] is not None and hi[-1] is not None and vals["min"] < hi[-1] - _EPS:
            problems.append(Problem(where, f"{key}.min", vals["min"],
                                    f"at least the previous layer's max ({hi[-1]:g}): layers go outer to inner"))
        if depth and vals["depth"] is not None and depth[-1] is not None and vals["depth"] < depth[-1]:
            problems.append(Problem(where, f"{key}.depth", vals["depth"],
                                    f"at least the previous layer's depth ({depth[-1]:g}): inner layers lie deeper"))
        names.append(name)
        lo.append(vals["min"])
        hi.append(vals["max"])
        depth.append(vals["depth"])
    if problems:
        raise ProblemList(problems)
    return names, np.array(lo, float), np.array(hi, float), np.array(depth, float)


@dataclass
class _Layers:
    """The state-independent part of peeling a face set (kept in the plan): the welded surface ``pts``
    (U, 3) with its grid points ``grid`` (U,), each corner's welded point ``wid`` (C,), face ``owner``
    (C,), corner counts ``sizes`` (S,), face normals ``normal`` (S, 3), and per half-edge (a -> b, one per
    corner) the face across it ``g`` (C,) (-1 at the selection's border); per half-edge the normals of its
    face ``nf`` and of the face across ``ng`` (C, 3) (0 at the border) and its end points ``pa``, ``pb``."""

    pts: np.ndarray
    grid: np.ndarray
    wid: np.ndarray
    owner: np.ndarray
    sizes: np.ndarray
    normal: np.ndarray
    a: np.ndarray
    b: np.ndarray
    g: np.ndarray
    nf: np.ndarray
    ng: np.ndarray
    pa: np.ndarray
    pb: np.ndarray


def _layers(ctx: AgingContext, offsets: np.ndarray, pos: np.ndarray) -> _Layers:
    sizes = np.diff(offsets)
    pts, wid = weld_positions(pos)
    grid = ctx.grid_index(pts)
    normal = polygon_normals(pts, wid, offsets)
    owner = owners(sizes)
    # side walls over half-edges (a -> b) of the selected faces; the twin is the half-edge (b -> a)
    nxt = next_in_row(offsets)
    a, b = wid, wid[nxt]
    u = len(pts)
    hkey = a * u + b
    order = np.argsort(hkey, kind="stable")
    skey = hkey[order]
    rkey = b * u + a
    at = np.minimum(np.searchsorted(skey, rkey), len(skey) - 1)
    twin = np.where(skey[at] == rkey, order[at], -1)
    g = np.where(twin >= 0, owner[np.maximum(twin, 0)], -1)
    ng = np.where((g >= 0)[:, None], normal[np.maximum(g, 0)], 0.0)
    return _Layers(pts, grid, wid, owner, sizes, normal, a, b, g, normal[owner], ng, pts[a], pts[b])


@validator(SCHEMA)
def check(params) -> None:
    """Load-time check of the layer list: presets report every bad entry with the file and key."""
    parse_layers(params.layers)


@register(SCHEMA)
def peeling(ctx: AgingContext, params) -> None:
    """Apply peeling to the faces selected by ``params.input`` (in place on ``ctx``)."""
    names, _lo, hi, ldepth = parse_layers(params.layers)
    m = ctx.mesh
    slot = m.attrs["slot"].astype(bool)
    faces = refine(ctx, np.flatnonzero(select_faces(m, params.input) & ctx.alive & ~slot), params.resolution,
                   ctx.node_index)
    m = ctx.mesh
    n_layers = len(names)
    stats = {"type": "peeling", "faces": int(len(faces)), "holes": 0, "walls": 0,
             "layers": {n: 0 for n in names}}
    ctx.stats.setdefault("nodes", []).append(stats)
    if len(faces) == 0:
        return
    corner, offsets = row_gather(m.face_offsets, faces)
    pos = take_rows(m.points, m.face_points[corner])
    s = ctx.plan.memo((ctx.node_index, "peeling"), (offsets, pos), lambda: _layers(ctx, offsets, pos))
    wid, owner, a, b, g = s.wid, s.owner, s.a, s.b, s.g
    comp = ctx.composite_of(s.grid, s.pts)
    face_c = np.add.reduceat(comp[wid], offsets[:-1]) / s.sizes
    layer = np.searchsorted(hi, face_c, side="right")  # first layer whose max exceeds the composite
    hole = layer >= n_layers
    hole_level = max(float(params.thickness), float(ldepth[-1]))
    level = np.where(hole, hole_level, ldepth[np.minimum(layer, n_layers - 1)])
    has = g >= 0
    g0 = np.maximum(g, 0)
    lf = level[owner]
    lg = np.where(has, level[g0], 0.0)
    both_holes = hole[owner] & np.where(has, hole[g0], False)
    owns = (lf > lg + _EPS) | (has & (np.abs(lf - lg) <= _EPS) & (owner > g))
    # only the half-edges that may own a wall are measured (the same values, on a fraction of the half-edges)
    cand = np.flatnonzero(owns & ~both_holes)
    nf, ng = take_rows(s.nf, cand), take_rows(s.ng, cand)
    pa, pb = take_rows(s.pa, cand), take_rows(s.pb, cand)
    lgc, lfc = lg[cand, None], lf[cand, None]
    up_a, up_b = pa - ng * lgc, pb - ng * lgc
    low_a, low_b = pa - nf * lfc, pb - nf * lfc
    da, db = up_a - low_a, up_b - low_b
    apart = (np.einsum("ij,ij->i", da, da) > 1e-14) | (np.einsum("ij,ij->i", db, db) > 1e-14)  # |d| > 1e-7
    w = cand[apart]
    wall = np.zeros(len(g), bool)
    wall[w] = True
    wall_layer = np.where(has, np.minimum(layer[g0], n_layers - 1), 0)
    # new geometry: alive faces at their layer's depth, then the walls, welded together
    alive_c = np.flatnonzero(~hole[owner])
    if len(alive_c) == len(owner):  # no hole: every corner (the gathers would copy the arrays as they are)
        face_pos = pos - s.nf * lf[:, None]
    else:
        face_pos = take_rows(pos, alive_c) - take_rows(s.nf, alive_c) * lf[alive_c, None]
    quad = np.stack([up_a[apart], up_b[apart], low_b[apart], low_a[apart]], axis=1).reshape(-1, 3)  # the side walls
    all_pos = np.concatenate([face_pos, quad])
    # each new point shows the grid point of the surface point it was set back from; the new points are one
    # where they coincide (welded when the mesh is realized)
    ga, gb = s.grid[a[w]], s.grid[b[w]]
    origin = np.concatenate([s.grid[wid[alive_c]], np.stack([ga, gb, gb, ga], axis=1).reshape(-1)])
    base = ctx.append_points(all_pos, origin)
    ctx.welds.append((base, len(all_pos)))
    new_idx = np.arange(len(all_pos), dtype=np.int64)
    m.face_points[corner[alive_c]] = base + new_idx[:len(face_pos)]
    alive_faces = faces[~hole]
    m.attrs["layer"][alive_faces] = layer[~hole]
    # every half-edge gets its wall face, so the working mesh has the same faces every frame; the walls not
    # needed are dead (and degenerate: all four corners on one point of the surface)
    n_wall = len(w)
    wall_fp = np.full((len(wall), 4), m.face_points[corner[0]], np.int64)
    wall_fp[w] = (base + new_idx[len(face_pos):]).reshape(-1, 4)
    n_before = m.n_faces
    _append_walls(ctx, faces[owner], wall_fp.reshape(-1), wall_layer)
    ctx.alive[n_before + np.flatnonzero(~wall)] = False
    if hole.any():
        ctx.remove_faces(faces[hole])
    counts = np.bincount(layer[~hole], minlength=n_layers)
    stats.update(holes=int(hole.sum()), walls=n_wall, layers={n: int(c) for n, c in zip(names, counts)})


def _append_walls(ctx: AgingContext, parent: np.ndarray, face_points: np.ndarray, layer: np.ndarray) -> None:
    """``ctx.append_faces`` of one quad per half-edge (``parent`` (W,) the face each copies, ``face_points`` (4W,),
    ``layer`` (W,)), with the arrays that do not depend on the state (offsets, symbol, facade, the attrs but
    ``layer``) kept in the plan: the same arrays as append_faces makes."""
    m = ctx.mesh
    if len(parent) == 0:
        return
    keys = tuple(k for k in m.attrs if k != "layer")

    def compute() -> dict:
        out = {"offsets": np.concatenate([m.face_offsets,
                                          m.face_offsets[-1] + np.cumsum(np.full(len(parent), 4, np.int64))]),
               "symbol": np.concatenate([m.symbol, m.symbol[parent]]),
               "facade": np.concatenate([m.facade, m.facade[parent]])}
        for k in keys:
            new = m.attrs[k][parent].copy()
            if k == "slot":
                new[:] = 0
            out[k] = np.concatenate([m.attrs[k], new])
        return out

    inputs = (parent, m.face_offsets, m.symbol, m.facade, keys) + tuple(m.attrs[k] for k in keys)
    kept = ctx.plan.memo((ctx.node_index, "peeling walls"), inputs, compute)
    m.face_points = np.concatenate([m.face_points, np.asarray(face_points, np.int64)])
    m.face_offsets, m.symbol, m.facade = kept["offsets"], kept["symbol"], kept["facade"]
    for k in list(m.attrs):
        m.attrs[k] = (np.concatenate([m.attrs[k], np.asarray(layer, m.attrs[k].dtype)]) if k == "layer"
                      else kept[k])
    ctx.alive = np.concatenate([ctx.alive, np.ones(len(parent), bool)])
