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
shallower side (0 at the selection border), so each layer can have its own material, and the symbol, facade
and other attrs of the face on one side of its edge (the same side in every frame).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..budget import max_memory_param
from ..errors import Problem, ProblemList
from ..geom.csr import next_in_row, owners, take_rows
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
        max_memory_param("resolutions whose aged model is"),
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
    face ``nf`` and of the face across ``ng`` (C, 3) (0 at the border) and its end points ``pa``, ``pb``.

    The new points of a frame are one per corner (the face's corner set back to its level, a hole's corners to the
    hole's depth) and one per point of the selection's border (on the original surface), ``border`` (B, 3) with
    ``origin`` (C + B,) the grid point each shows. An edge has one side wall face, whichever side is deeper: ``edge``
    (E,) the half-edge it is made for (each border half-edge, one of each pair of twins), ``other`` (E,) its twin (-1
    on the border, or where the edge has more than two faces: the twin's wall is one of its own then); ``wall``
    (E, 4) its corners as indices into the new points: the face across's corners (or the border's points) at a and
    b, then the half-edge's own face's corners at b and a — the same polygon as the twin's wall would be (its
    corners two on), so it faces the deeper side either way. So a side wall shares its points with the faces it
    joins, and which points the faces and walls use is the same in every frame. ``ties``: per list of levels, which
    half-edges' walls have an area when both their sides lie at one of them (:func:`_tie_apart`); ``last``: the
    last frame's answer of :func:`_frame_walls`."""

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
    border: np.ndarray
    origin: np.ndarray
    edge: np.ndarray
    other: np.ndarray
    wall: np.ndarray
    ties: dict = field(default_factory=dict)
    last: dict = field(default_factory=dict)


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
    # the side wall of half-edge h (a -> b): the twin (b -> a) starts at the other face's corner at b and ends at
    # its corner at a; on the border, one point per surface point
    c = len(wid)
    edge = twin < 0
    on_border = np.zeros(u, bool)
    on_border[a[edge]] = True
    on_border[b[edge]] = True
    border_pt = np.flatnonzero(on_border)
    at_border = np.cumsum(on_border) - 1 + c  # index among the new points of each border point
    t = np.maximum(twin, 0)
    every = np.arange(c, dtype=np.int64)
    wall = np.stack([np.where(edge, at_border[a], nxt[t]), np.where(edge, at_border[b], t), nxt, every], axis=1)
    mutual = ~edge & (twin[t] == every)  # twins of each other: one wall for the two
    made = edge | ~mutual | (every < twin)
    other = np.where(mutual, twin, -1)[made]
    return _Layers(pts, grid, wid, owner, sizes, normal, a, b, g, normal[owner], ng, pts[a], pts[b], pts[border_pt],
                   np.concatenate([grid[wid], grid[border_pt]]), np.flatnonzero(made), other, wall[made])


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
    corner, offsets = ctx.corners(faces)
    pos = take_rows(m.points, m.face_points[corner])
    s = ctx.plan.memo((ctx.node_index, "peeling"), (offsets, pos), lambda: _layers(ctx, offsets, pos))
    comp = ctx.composite_of(s.grid, s.pts)
    face_c = np.add.reduceat(comp[s.wid], offsets[:-1]) / s.sizes
    layer = np.searchsorted(hi, face_c, side="right")  # first layer whose max exceeds the composite
    hole = layer >= n_layers
    hole_level = max(float(params.thickness), float(ldepth[-1]))
    moved, wall, wall_layer, n_wall = _frame_walls(s, pos, layer, hole, ldepth, hole_level)
    if hole.any():  # recorded where they were, before their corners move
        ctx.remove_faces(faces[hole])
    # new geometry: every face at its level (a hole's corners at the hole's depth: its walls end there), the
    # selection's border on the surface; each new point shows the grid point of the surface point it was set back
    # from, and the new points are one where they coincide (welded when the mesh is realized)
    c = len(pos)
    base = ctx.append_points(c + len(s.border), s.origin)
    new = m.points[base:]
    new[:c] = moved
    new[c:] = s.border
    ctx.welds.append((base, len(new)))
    m.face_points[corner] = base + np.arange(c, dtype=np.int64)
    m.attrs["layer"][faces[~hole]] = layer[~hole]
    # every edge gets its wall face on the points of the faces it joins, so the working mesh has the same faces and
    # corners every frame; the walls not needed are dead
    n_before = m.n_faces
    _append_walls(ctx, faces[s.owner[s.edge]], base + s.wall.reshape(-1), wall_layer)
    ctx.alive[n_before + np.flatnonzero(~wall)] = False
    counts = np.bincount(layer[~hole], minlength=n_layers)
    stats.update(holes=int(hole.sum()), walls=n_wall, layers={n: int(c) for n, c in zip(names, counts)})


def _frame_walls(s: _Layers, pos: np.ndarray, layer: np.ndarray, hole: np.ndarray, ldepth: np.ndarray,
                 hole_level: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """``(moved (C, 3) the corners set back to their faces' levels, wall (E,) bool the edges with a side wall, their
    layers (E,), the number of walls)`` of the faces' ``layer`` (S,) (``hole`` where all are gone), for ``pos``
    the corners of the faces ``s`` was made of. A function of the layers only: the last answer is kept with ``s``
    (neighbouring frames mostly show the same layers)."""
    key = (tuple(float(v) for v in ldepth), float(hole_level))
    last = s.last.get("walls")
    if last is not None and last[0] == key and np.array_equal(last[1], layer) and np.array_equal(last[2], hole):
        return last[3]
    n_layers = len(ldepth)
    owner, g = s.owner, s.g
    level = np.where(hole, hole_level, ldepth[np.minimum(layer, n_layers - 1)])
    has = g >= 0
    g0 = np.maximum(g, 0)
    lf = level[owner]
    lg = np.where(has, level[g0], 0.0)
    both_holes = hole[owner] & np.where(has, hole[g0], False)
    owns = (lf > lg + _EPS) | (has & (np.abs(lf - lg) <= _EPS) & (owner > g))
    # only the half-edges that may own a wall are measured (the same values, on a fraction of the half-edges); where
    # both sides lie at the same level (most of them) the answer is the plan's, measured once per level
    may = owns & ~both_holes
    tie = may & (lf == lg)
    cand = np.flatnonzero(may & ~tie)
    at_tie = np.flatnonzero(tie)
    levels = np.append(ldepth, hole_level)
    index = np.where(hole, n_layers, np.minimum(layer, n_layers - 1))  # each face's entry of levels
    w = np.concatenate([at_tie[_tie_apart(s, levels)[at_tie, index[owner[at_tie]]]],
                        cand[_apart(s, cand, lg[cand, None], lf[cand, None])]])
    half = np.zeros(len(g), bool)  # the half-edges whose face is the deeper side of a wall
    half[w] = True
    half_layer = np.where(has, np.minimum(layer[g0], n_layers - 1), 0)  # a wall takes its shallower side's layer
    twin_owns = np.zeros(len(s.edge), bool)
    paired = np.flatnonzero(s.other >= 0)
    twin_owns[paired] = half[s.other[paired]]
    wall = half[s.edge] | twin_owns
    wall_layer = np.where(twin_owns, half_layer[np.maximum(s.other, 0)], half_layer[s.edge])
    moved = pos - s.nf * lf[:, None]
    out = (moved, wall, wall_layer, len(w))
    for a in out[:3]:
        a.flags.writeable = False
    s.last["walls"] = (key, layer.copy(), hole.copy(), out)
    return out


def _apart(s: _Layers, h: np.ndarray, lg: np.ndarray, lf: np.ndarray) -> np.ndarray:
    """(H,) bool: the side wall of half-edges ``h`` has an area (one of its ends longer than 1e-7 m), the face
    across (or the border) at level ``lg`` and the half-edge's face at ``lf`` ((H, 1) or scalars)."""
    nf, ng = take_rows(s.nf, h), take_rows(s.ng, h)
    pa, pb = take_rows(s.pa, h), take_rows(s.pb, h)
    da, db = (pa - ng * lg) - (pa - nf * lf), (pb - ng * lg) - (pb - nf * lf)
    return (np.einsum("ij,ij->i", da, da) > 1e-14) | (np.einsum("ij,ij->i", db, db) > 1e-14)


def _tie_apart(s: _Layers, levels: np.ndarray) -> np.ndarray:
    """(C, len(levels)) bool :func:`_apart` of every half-edge with both sides at each of ``levels`` (the same
    arithmetic, so the same answers), kept with the layers per list of levels."""
    key = tuple(float(v) for v in levels)
    got = s.ties.get(key)
    if got is None:
        every = np.arange(len(s.wid), dtype=np.int64)
        got = np.stack([_apart(s, every, v, v) for v in levels], axis=1)
        got.flags.writeable = False
        s.ties[key] = got
    return got


def _append_walls(ctx: AgingContext, parent: np.ndarray, face_points: np.ndarray, layer: np.ndarray) -> None:
    """``ctx.append_faces`` of one quad per edge (``parent`` (W,) the face each copies, ``face_points`` (4W,),
    ``layer`` (W,)), with the arrays that do not depend on the state kept in the plan."""
    ctx.append_faces(np.zeros((0, 3)), np.full(len(parent), 4, np.int64), face_points, parent, layer,
                     key=(ctx.node_index, "peeling walls"))
