"""CGA's ``comp(v)``: the corners of the selected faces as small square faces, placement scopes for chimneys,
finials, corner stones or lamps (``insert`` fills them).

Each distinct corner (corners of several selected faces at one point are one vertex) becomes a square of the
given size centred on it, lying across the vertex normal (the normalized mean of the normals of the selected
faces meeting there) and facing that way; its frame is the facade frame of that normal (x horizontal, y up the
slope), so an inserted asset stands on it upright when the normal points up (``facing = "up"`` makes every
square level). Kinds, from the edges of the faces
that face upward (:func:`core.grammar.edges.edge_classes`): ``eave`` — an end of an eave (a roof corner at the
eaves), ``ridge`` — an end of a ridge, ``peak`` — a vertex no neighbour along an edge is higher than (ridge ends,
a pyramid's apex, a gable's top, every corner of a flat roof); ``all`` every vertex. A vertex takes the first
non-empty symbol of eave, ridge, peak, all. Squares belong to no solid (part −1) and get a facade id each.
"""

from __future__ import annotations

import numpy as np

from ..schema import NodeSchema, Param, register
from .common import UP, face_arrays, input_param, next_facade, replace, select, with_mesh
from .edges import edge_classes

KINDS = ("eave", "ridge", "peak", "all")

COMPONENT_VERTICES = NodeSchema(
    "component_vertices", "component", "Component Split of Vertices",
    "Make a small square face on each corner of the selected faces by its kind (CGA comp(v)): eave corners, ridge "
    "ends, peaks or all, e.g. for finials and chimneys. The faces themselves stay.",
    (
        input_param("roof", "faces"),
        Param("eave", "str", "", "Symbol of the squares at the ends of eaves (roof corners; '' makes none)"),
        Param("ridge", "str", "", "Symbol of the squares at the ends of ridges"),
        Param("peak", "str", "", "Symbol of the squares at vertices no neighbour is higher than (apex, ridge ends)"),
        Param("all", "str", "", "Symbol of the squares at every other vertex"),
        Param("size", "float", 0.3, "Side of the squares", min=0.001, max=100.0, unit="m"),
        Param("facing", "enum", "normal", "Which way the squares face: the vertex normal (CGA's vertex scope) or "
              "straight up (level squares, for chimneys and finials standing upright)", choices=("normal", "up")),
    ),
)

_LEVEL = 1e-6


def vertex_components(mesh, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The vertices of the faces ``faces`` (S,) int64 of ``mesh``: ``(position (V, 3) float64, normal (V, 3)
    float64 unit, kinds (V, 4) bool)`` — whether each vertex is an eave end, a ridge end, a peak (``all`` is
    always true), in the order of :data:`KINDS`."""
    sub = mesh.subset(np.isin(np.arange(mesh.n_faces), faces))
    scale = 1e-9 * max(1.0, float(np.abs(mesh.points).max())) if mesh.n_points else 1e-9
    sub = sub.weld(scale)
    used = np.unique(sub.face_points)
    pos = sub.points[used]
    remap = np.full(sub.n_points, -1, np.int64)
    remap[used] = np.arange(len(used))
    corner_v = remap[sub.face_points]
    nsum = np.zeros((len(used), 3))
    np.add.at(nsum, corner_v, sub.normals()[sub.corner_face()])
    ln = np.linalg.norm(nsum, axis=1)
    normal = np.where(ln[:, None] > 1e-12, nsum / np.maximum(ln, 1e-300)[:, None], UP)
    # peaks: no edge neighbour higher
    nxt = corner_v[sub.next_corner()]
    z = pos[:, 2]
    tol = scale * 10
    higher = np.zeros(len(used), bool)
    np.logical_or.at(higher, corner_v, z[nxt] > z[corner_v] + tol)
    np.logical_or.at(higher, nxt, z[corner_v] > z[nxt] + tol)
    kinds = np.zeros((len(used), len(KINDS)), bool)
    kinds[:, 2] = ~higher
    kinds[:, 3] = True
    up = sub.normals()[:, 2] > _LEVEL
    if up.any():
        p, q, _, ekind = edge_classes(sub, np.flatnonzero(up))
        for k in (0, 1):  # eave and ridge ends (edge kinds 0 and 1 of core.grammar.edges.CLASSES)
            ends = np.concatenate([p[ekind == k], q[ekind == k]])
            if len(ends):  # vertices × edge ends: a roof's tens of corners
                kinds[:, k] = (np.abs(pos[:, None, :] - ends[None, :, :]).max(axis=2) <= tol).any(axis=1)
    return pos, normal, kinds


@register(COMPONENT_VERTICES)
def component_vertices(model, params, ctx):
    """Append one square face per vertex of the selected faces whose kind has a symbol (vectorized)."""
    mesh = model.mesh
    names = [getattr(params, k) for k in KINDS]
    out = mesh.copy()
    for n in names:
        if n:
            out.symbol_id(n)
    faces = np.flatnonzero(select(mesh, params.input))
    if len(faces) == 0 or not any(names):
        return with_mesh(model, out)
    pos, nrm, kinds = vertex_components(mesh, faces)
    kinds &= np.array([bool(n) for n in names])[None, :]  # the kinds that make squares
    keep = kinds.any(axis=1)
    kind = np.argmax(kinds, axis=1)  # the first named kind of each vertex
    pos, nrm, kind = pos[keep], nrm[keep], kind[keep]
    if params.facing == "up":
        nrm = np.broadcast_to(UP, pos.shape).copy()
    v = len(pos)
    x = np.cross(UP, nrm)
    lx = np.linalg.norm(x, axis=1)
    flat = lx < 1e-9
    x[~flat] /= lx[~flat, None]
    x[flat] = np.where((nrm[flat, 2] >= 0)[:, None], [1.0, 0.0, 0.0], [-1.0, 0.0, 0.0])
    y = np.cross(nrm, x)
    h = 0.5 * params.size
    a, b = h * x, h * y
    pts = np.stack([pos - a - b, pos + a - b, pos + a + b, pos - a + b], axis=1).reshape(-1, 3)
    squares = face_arrays(pts, np.full(v, 4, np.int64), np.arange(4 * v, dtype=np.int64), "", -1,
                          next_facade(mesh) + np.arange(v, dtype=np.int64))
    ids = np.array([squares.symbol_id(n) if n else 0 for n in names], np.int32)
    squares.symbol = ids[kind]
    return replace(with_mesh(model, out), None, squares)
